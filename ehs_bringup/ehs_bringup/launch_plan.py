# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""``ehs_launch``'s command line and the plan of one run built from it.

:func:`parse_arguments` reads and checks the command line (argparse's message and exit code 2
for a bad option); :func:`build_plan` derives from it everything the launcher needs (the
scenario, the node parameters, the bag, the priorities, the live view, ...) as one immutable
:class:`LaunchPlan`. Nothing after the plan reads the arguments. Importing this module needs
no ROS.
"""

from __future__ import annotations

import argparse
import math
import os
import shlex
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

from ehs_bringup import live_view
from ehs_bringup.board_bringup import DRIVER_NODE, driver_parameters, run_key_file
from ehs_bringup.compose_options import INTRA_PROCESS_ENV, RECORD_FEED_ENV
from ehs_bringup.isolation import run_bag_name
from ehs_bringup.rt_priority import (
    DEFAULT_PRIORITY,
    board_priority,
    fifo_prefix,
    recorder_priority,
)
from ehs_controller.variants import VARIANTS
from ehs_runtime.contract import LOOP_PUBLISHER, NAMESPACE
from ehs_runtime.errors import ParameterError
from ehs_runtime.version import command_parser
from ehs_workbench.node_params import LOOP_NODES, node_parameters
from ehs_workbench.scenario import (
    Scenario,
    add_model_argument,
    add_overrides_argument,
    load_scenario,
    with_model,
    with_overrides,
)
from ehs_workbench.setup_loop import variant

__all__ = ['MAX_LATE', 'LaunchPlan', 'build_plan', 'parse_arguments', 'split_ros_args']

#: ``--max-late``'s default: a real-time run kept time when at most 0.5 % of its engaged
#: samples got their command late (the offline latency model: 0.5 % of samples lost with
#: 0.6 ms of delay cost 1.75x in Me, docs/realtime.md).
MAX_LATE = 0.005

NodeParams = Mapping[str, Mapping[str, Any]]


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """The launcher's own arguments and those after ``--ros-args`` (for every node)."""
    argv = list(argv)
    if '--ros-args' not in argv:
        return argv, []
    i = argv.index('--ros-args')
    return argv[:i], argv[i + 1 :]


def parse_arguments(
    argv: Sequence[str] | None, doc: str | None, epilog: str | None = None
) -> tuple[argparse.Namespace, list[str]]:
    """The checked options of ``argv`` (default ``sys.argv[1:]``) and the ``--ros-args`` for
    every node. ``doc``: the command's docstring (its first paragraph is the description);
    ``epilog``: the text after the options in ``--help`` (the exit codes)."""
    parser = command_parser('ehs_launch', doc, 'ehs_bringup')
    parser.epilog = epilog
    _add_run_options(parser)
    _add_actuator_options(parser)
    _add_ros_options(parser)
    _add_output_options(parser)
    live_view.add_arguments(parser)
    parser.add_argument(  # split off before parsing (split_ros_args); here for --help
        '--ros-args',
        nargs=argparse.REMAINDER,
        metavar='ARG',
        help='the rest of the command line goes to every node: -p NAME:=VALUE, '
        "--params-file FILE, -r FROM:=TO (a node's parameters: `<node> --help`)",
    )
    own, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(own)
    _check(parser, args)
    return args, ros_args


def _add_run_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        '--scenario',
        default='case1',
        help='a shipped scenario (ehs_offline --list) or a scenario YAML (default case1)',
    )
    parser.add_argument(
        '--controller', default='proposed', choices=tuple(VARIANTS), help='which controller'
    )
    parser.add_argument('--duration', type=float, help='override the scenario duration [s]')
    parser.add_argument(
        '--period', type=float, help='override the scenario period T [s] (e.g. 0.002: 500 Hz)'
    )
    add_model_argument(parser)
    add_overrides_argument(parser)
    parser.add_argument(
        '--compose',
        action='store_true',
        help='run the loop nodes (with --realtime: the control nodes) in one process '
        'sharing one executor',
    )
    parser.add_argument(
        '--realtime',
        action='store_true',
        help="run on the actuator's steady wall clock at the scenario's period (standby, "
        'engage, run, ramp to 0 V, stop)',
    )


def _add_actuator_options(parser: argparse.ArgumentParser) -> None:
    actuator = parser.add_mutually_exclusive_group()
    actuator.add_argument(
        '--hardware',
        metavar='udp://HOST:PORT',
        help='with --realtime: the valve driver on the board at this address',
    )
    actuator.add_argument(
        '--emulate',
        action='store_true',
        help='with --realtime: the valve driver on an emulated board started with it',
    )
    parser.add_argument(
        '--emulator-faults',
        metavar='YAML',
        help='with --emulate: the emulated board injects the faults of this file '
        '(ehs_board_emulator --faults; docs/hardware.md section 2)',
    )
    parser.add_argument(
        '--emulator-record',
        metavar='PATH',
        help='with --emulate: the emulated board writes its per-sample record here at the end '
        '(.npz or .csv; ehs_board_emulator --record: when each frame left, how late the board '
        'woke, when the command answering it arrived)',
    )
    parser.add_argument(
        '--key-file',
        metavar='PATH',
        help="with --hardware: the rig's key file, the board's (mandatory; docs/hardware.md "
        'section 1.10; --emulate makes a fresh key for each run)',
    )
    parser.add_argument(
        '--valve-limit',
        type=float,
        metavar='V',
        help='with a board: the valve command limit [V] (mandatory with --hardware; '
        "--emulate: the scenario's, else ±10 V)",
    )
    parser.add_argument(
        '--rt-priority',
        type=int,
        default=DEFAULT_PRIORITY,
        metavar='N',
        help='with --realtime: SCHED_FIFO priority of the actuator, the control nodes and '
        f'the emulated board (1-99, 0: normal priority; default {DEFAULT_PRIORITY})',
    )


def _add_ros_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        '--params-file',
        action='append',
        default=[],
        metavar='PATH',
        help="a ROS parameters file for the nodes, applied after the run's own (repeatable)",
    )
    parser.add_argument(
        '--namespace', default=NAMESPACE, help=f'namespace of the nodes (default {NAMESPACE})'
    )
    parser.add_argument(
        '--domain-id', type=int, help='ROS_DOMAIN_ID of the nodes (default: the environment)'
    )


def _add_output_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--no-record', action='store_true', help='do not record a bag')
    parser.add_argument('--bag-dir', default='bags', help='folder of the recorded bags')
    parser.add_argument(
        '--bag-name',
        default='',
        help="this run's bag folder in --bag-dir (default <scenario>_<controller>_<time>_<id>)",
    )
    parser.add_argument('--json', metavar='PATH', help='write the run metrics as JSON')
    parser.add_argument(
        '--connect-timeout', type=float, default=30.0, help='wait this long for the graph [s]'
    )
    parser.add_argument(
        '--run-timeout',
        type=float,
        default=0.0,
        help='stop with an error after this wall time [s] (0: 60 s + 10x the scenario)',
    )
    parser.add_argument(
        '--max-late',
        type=float,
        default=MAX_LATE,
        help='real time: the run kept time when at most this fraction of the engaged samples '
        f'got their command late (default {MAX_LATE:g}); more is exit status 6',
    )
    parser.add_argument(
        '--stall-timeout',
        type=float,
        default=10.0,
        help='lockstep: end the run when no new sample has come for this wall time [s]',
    )


def _check(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """The checks across options (``parser.error``: the message, exit code 2)."""
    if (args.hardware or args.emulate) and not args.realtime:
        parser.error('--hardware and --emulate need --realtime')
    if args.emulator_faults and not args.emulate:
        parser.error('--emulator-faults needs --emulate')
    if args.emulator_record and not args.emulate:
        parser.error('--emulator-record needs --emulate')
    if args.key_file and not args.hardware:
        parser.error('--key-file needs --hardware (--emulate makes a fresh key for each run)')
    if args.hardware and args.valve_limit is None:
        parser.error('--hardware needs --valve-limit V (a finite valve command limit)')
    if args.valve_limit is not None and not (
        math.isfinite(args.valve_limit) and args.valve_limit > 0.0
    ):
        parser.error(f'--valve-limit must be finite and > 0 V, got {args.valve_limit}')
    if not (args.rt_priority == 0 or 1 <= args.rt_priority <= 99):
        parser.error(f'--rt-priority must be 0 or in [1, 99], got {args.rt_priority}')
    if not (math.isfinite(args.max_late) and 0.0 <= args.max_late <= 1.0):
        parser.error(f'--max-late must be a fraction in [0, 1], got {args.max_late}')
    if not (math.isfinite(args.stall_timeout) and args.stall_timeout > 1.0):
        parser.error(f'--stall-timeout must be finite and > 1 s, got {args.stall_timeout}')
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        parser.error(f'--domain-id must be in [0, 232], got {args.domain_id}')


@dataclass(frozen=True)
class LaunchPlan:
    """One run of ``ehs_launch``: everything derived from its command line."""

    scenario: Scenario
    #: ``--scenario`` as given (the emulated board loads the scenario from it itself).
    scenario_arg: str
    controller: str
    realtime: bool
    compose: bool
    #: The actuator is the valve driver on a board (``--hardware`` or ``--emulate``).
    board: bool
    emulate: bool
    emulator_faults: str | None
    emulator_record: str | None
    valve_limit: float | None
    #: ``--key-file``: the rig's key file with ``--hardware`` (None with ``--emulate``: the
    #: run's fresh key, ``board_bringup.run_key_file``).
    key_file: str | None
    #: ``{node: {parameter: value}}`` of the run's params file (with ``--hardware``: the
    #: driver's; with ``--emulate`` they come with the board's address, :meth:`node_params`).
    params: NodeParams
    #: The nodes' namespace (absolute).
    namespace: str
    domain_id: int | None
    #: ``--params-file`` as given.
    params_files: tuple[str, ...]
    #: ``--ros-args`` for every node: the user's params files (absolute), then the rest.
    node_extra: tuple[str, ...]
    record: bool
    bag_dir: Path
    bag_name: str
    json_path: str | None
    connect_timeout: float
    #: The run's wall-time limit [s] (``--run-timeout``, or 60 s + 10x the scenario).
    run_timeout: float
    #: Real time: the largest fraction of late samples of a run that kept time.
    max_late: float
    #: Lockstep: the run ends as stalled when no new sample has come for this long [s].
    stall_timeout: float
    #: The live view's node parameters (None without ``--foxglove``).
    viewer: Mapping[str, str | int | float] | None
    foxglove_process: bool
    #: SCHED_FIFO priority of the actuator and the control nodes (0: normal priority).
    rt_priority: int
    loop_prefix: tuple[str, ...]
    recorder_prefix: tuple[str, ...]
    board_prefix: tuple[str, ...]
    #: Why the loop runs at normal priority although a priority was asked (None: it does not).
    rt_warning: str | None
    #: The composed nodes' topics go between them in-process (``EHS_INTRA_PROCESS``).
    intra_process: bool
    #: The recorder takes the composed process's topics from ``record_feed``
    #: (``EHS_RECORD_FEED``).
    record_feed: bool
    #: The command line that repeats the run (:func:`run_command`; '' if not known).
    command: str = ''

    @property
    def actuator(self) -> str:
        """The actuator node's name: ``plant``, or ``valve_driver`` with a board."""
        return DRIVER_NODE if self.board else 'plant'

    @property
    def bag_path(self) -> Path:
        """This run's bag folder (named by this run, nobody else's)."""
        return self.bag_dir / self.bag_name

    @property
    def container_roles(self) -> frozenset[str]:
        """The loop roles in the composed process (none without ``--compose``)."""
        if not self.compose:
            return frozenset()
        roles = {'estimator', 'planner', 'controller'}
        if not self.realtime or self.board:
            roles.add('actuator')
        return frozenset(roles)

    @property
    def composed_roles(self) -> frozenset[str]:
        """The loop roles in the composed process whose topics go between them in-process
        (ehs_bringup.container); none without ``--compose`` or with ``EHS_INTRA_PROCESS=0``."""
        return self.container_roles if self.intra_process else frozenset()

    @property
    def fed_topics(self) -> frozenset[str]:
        """The topics the recorder takes from the composed process's ``record_feed``: every
        loop topic a node of that process publishes (none without a recorder, without
        ``--compose`` or with ``EHS_RECORD_FEED=0``)."""
        if not (self.record and self.record_feed):
            return frozenset()
        roles = self.container_roles
        return frozenset(topic for topic, role in LOOP_PUBLISHER.items() if role in roles)

    def missing_params_file(self) -> str | None:
        """The first ``--params-file`` that is not a file (None: all are)."""
        return next((path for path in self.params_files if not Path(path).is_file()), None)

    def node_params(self, board_address: str | None = None) -> dict[str, dict[str, Any]]:
        """A copy of :attr:`params`; with ``board_address`` (the emulated board's) also the
        valve driver's parameters for that board, the controller's limit no wider."""
        params = {node: dict(values) for node, values in self.params.items()}
        if board_address is not None:
            key_file = self.key_file or str(run_key_file())
            driver = driver_parameters(self.scenario, board_address, self.valve_limit, key_file)
            _add_driver(params, driver)
        return params


def _add_driver(params: dict[str, dict[str, Any]], driver: dict[str, Any]) -> None:
    """The driver's parameters, and the controller's output limit no wider than its."""
    params[DRIVER_NODE] = driver
    ctrl = params['controller']
    ctrl['u_limit'] = min(ctrl['u_limit'], driver['valve_limit'])


def _with_duration_period(
    scenario: Scenario, duration: float | None, period: float | None
) -> Scenario:
    if duration is not None:
        scenario = replace(scenario, duration=duration)
    if period is not None:
        try:
            scenario = replace(scenario, period=period)
        except ValueError as exc:
            raise ParameterError(f'--period {period}: {exc}') from None
    return scenario


def _node_extra(params_files: Sequence[str], ros_args: Sequence[str]) -> tuple[str, ...]:
    """The user's ``--ros-args`` for every node: params files, then the rest."""
    extra: list[str] = []
    for path in params_files:
        extra += ['--params-file', str(Path(path).resolve())]
    return (*extra, *ros_args)


def run_command(argv: Sequence[str]) -> str:
    """The shell command that runs ``ehs_launch`` with ``argv`` again (a bag's ``repeat``)."""
    return shlex.join(['ehs_launch', *argv])


def build_plan(args: argparse.Namespace, ros_args: Sequence[str] = ()) -> LaunchPlan:
    """The plan of the run ``args`` asks for. Raises :class:`~ehs_runtime.errors.EhsError`
    (a bad scenario, controller, live-view option or board address) before anything starts."""
    scenario = with_model(load_scenario(args.scenario), args.model)
    scenario = with_overrides(scenario, args.overrides)  # the nodes' gains: node_parameters
    scenario = _with_duration_period(scenario, args.duration, args.period)
    variant(args.controller)
    params = node_parameters(
        scenario, args.controller, mode='realtime' if args.realtime else 'lockstep'
    )
    viewer = live_view.launch_parameters(args, LOOP_NODES['plant'])
    if args.hardware:
        driver = driver_parameters(scenario, args.hardware, args.valve_limit, args.key_file)
        _add_driver(params, driver)
    priority = args.rt_priority if args.realtime else 0
    loop_prefix, warning = fifo_prefix(priority)
    namespace = args.namespace if args.namespace.startswith('/') else '/' + args.namespace
    return LaunchPlan(
        scenario=scenario,
        scenario_arg=args.scenario,
        controller=args.controller,
        realtime=args.realtime,
        compose=args.compose,
        board=bool(args.hardware or args.emulate),
        emulate=args.emulate,
        emulator_faults=args.emulator_faults,
        emulator_record=args.emulator_record,
        valve_limit=args.valve_limit,
        key_file=args.key_file,
        params=MappingProxyType(params),
        namespace=namespace,
        domain_id=args.domain_id,
        params_files=tuple(args.params_file),
        node_extra=_node_extra(args.params_file, ros_args),
        record=not args.no_record,
        bag_dir=Path(args.bag_dir).resolve(),
        bag_name=args.bag_name or run_bag_name(scenario.name, args.controller),
        json_path=args.json,
        connect_timeout=args.connect_timeout,
        run_timeout=args.run_timeout or 60.0 + 10.0 * scenario.duration,
        stall_timeout=args.stall_timeout,
        max_late=args.max_late,
        viewer=None if viewer is None else MappingProxyType(dict(viewer)),
        foxglove_process=bool(args.foxglove_process),
        rt_priority=priority,
        loop_prefix=tuple(loop_prefix),
        recorder_prefix=tuple(fifo_prefix(recorder_priority(priority))[0]),
        board_prefix=tuple(fifo_prefix(board_priority(priority))[0]),
        rt_warning=warning,
        intra_process=os.environ.get(INTRA_PROCESS_ENV, '1') != '0',
        record_feed=os.environ.get(RECORD_FEED_ENV, '1') != '0',
    )
