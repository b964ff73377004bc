# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""``ehs_launch``: bring up the whole node graph for one scenario and controller.

What ``ros2 launch`` would do, in plain Python (the launch package is not available):

1. write one ``--params-file`` for the run (:mod:`ehs_workbench.node_params`: the same
   parameters the offline simulator uses);
2. start plant, estimator, planner and controller (and the recorder) as child processes
   in the ``/ehs`` namespace, each in its own process group, output prefixed ``[name]``;
   with ``--compose`` the loop nodes share one process and one executor instead;
3. wait until every loop subscription is matched, then trigger the plant (``sim/start``):
   time starts only then (docs/spec.md §6);
4. follow the run (progress on stderr), stop everything when the plant has finished the
   scenario, on Ctrl-C, or when a node dies (SIGINT, then SIGTERM, then SIGKILL);
5. print the run's metrics beside the paper's (``--json PATH`` writes the offline
   study's schema with ``wall_s`` and ``steps_per_s`` under ``meta``).

``--realtime`` runs the loop on the actuator's steady wall clock instead (docs/realtime.md):
the control nodes (and the recorder) start first, then the actuator (the simulated plant in
``mode: realtime``); once its sensors stream the controller answers them with 0 V (standby,
which feeds the actuator's watchdog), the launcher engages planner and controller at one
actuator stamp (the planner from the measured position, the funnel from there), the scenario
runs, the controller ramps to 0 V, and everything is stopped (the actuator's safe state is
0 V; the recorder closes the bag). Ctrl-C at any point stops the same way. ``--compose`` puts
the control nodes in one process beside the actuator.

Options a ROS user expects: ``--ros-args ...`` (the rest of the command line) goes to every
node, ``--params-file`` adds a parameters file after the run's own (so it overrides it),
``--namespace`` and ``--domain-id`` set the nodes' namespace and ROS domain.

Exit code 0 only when every node exited cleanly; otherwise non-zero, naming the node.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import signal
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ehs_bringup import live_view
from ehs_bringup.board_bringup import (
    DRIVER_MODULE,
    DRIVER_NODE,
    driver_parameters,
    emulator_command,
    start_emulator,
)
from ehs_bringup.container import (
    DRIVER_OPTION,
    INTRA_PROCESS_ENV,
    RECORD_FEED_ENV,
    RECORD_FEED_OPTION,
)
from ehs_bringup.isolation import DOMAIN_ENV, claim_domain, run_bag_name
from ehs_bringup.processes import Child, ProcessGroup
from ehs_bringup.rt_priority import (
    DEFAULT_PRIORITY,
    board_priority,
    fifo_prefix,
    recorder_priority,
)
from ehs_controller.variants import VARIANTS
from ehs_runtime.contract import LOOP_PUBLISHER, NAMESPACE
from ehs_runtime.dds_profile import use_default_profile
from ehs_runtime.engagement import EngagementSettings
from ehs_runtime.errors import EhsError, ParameterError
from ehs_runtime.version import command_parser
from ehs_workbench.node_params import LOOP_NODES, node_parameters, write_params_file
from ehs_workbench.report import format_study, study_meta
from ehs_workbench.scenario import Scenario, load_scenario
from ehs_workbench.setup_loop import variant

__all__ = ['launch_env', 'main', 'node_command']

#: Exit code when a node died or failed.
EXIT_NODE_FAILED = 3
#: Exit code when the graph did not connect in time.
EXIT_NOT_CONNECTED = 4
#: Exit code when the actuator latched a fault during a real-time run (it is at 0 V).
EXIT_ACTUATOR_FAULT = 5
#: The real-time actuator's sensors are checked over this many samples before engaging.
SENSOR_CHECK_SAMPLES = 50
#: Engage this long [s] of actuator time after the latest sample seen (the parameter set
#: reaches both nodes before that stamp).
ENGAGE_DELAY = 0.2
#: How long [s] a refused arming is asked again (the controller's commands may not flow yet).
ARM_PATIENCE = 3.0
#: How long [s] the launcher waits, after a real-time run, for the recorder to have it all.
RECORDER_CATCH_UP = 10.0
#: Engagement requests before giving up (each one twice as far ahead as the one before).
ENGAGE_ATTEMPTS = 4
#: The controller's ramp to 0 V at the end of a real-time run [s].
STOP_RAMP = EngagementSettings().stop_ramp


def _log(message: str) -> None:
    print(f'[ehs_launch] {message}', file=sys.stderr, flush=True)


def launch_env(base: dict[str, str] | None = None) -> dict[str, str]:
    """The children's environment: the caller's, with localhost-only discovery by default.

    A copy of the full environment is kept (the ROS wheels' bootstrapper sets
    LD_LIBRARY_PATH; a hand-made environment would lose it).
    """
    env = dict(os.environ if base is None else base)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('PYTHONUNBUFFERED', '1')
    env.setdefault('PYTHONFAULTHANDLER', '1')  # a crashing node leaves a stack trace
    return env


def node_command(
    module: str,
    params_file: Path,
    name: str | None = None,
    *,
    namespace: str = NAMESPACE,
    extra: Sequence[str] = (),
    prefix: Sequence[str] = (),
) -> list[str]:
    """``python -m <module> [prefix] --ros-args ...`` in ``namespace`` with the params file.

    ``extra`` (further ``--ros-args`` arguments: a user's params file, remaps, ``-p``) comes
    after the run's own params file, so it overrides it.
    """
    argv = [sys.executable, '-m', module, *prefix, '--ros-args', '-r', f'__ns:={namespace}']
    if name is not None:
        argv += ['-r', f'__node:={name}']
    argv += ['--params-file', str(params_file), *extra]
    return argv


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """The launcher's own arguments and those after ``--ros-args`` (for every node)."""
    argv = list(argv)
    if '--ros-args' not in argv:
        return argv, []
    i = argv.index('--ros-args')
    return argv[:i], argv[i + 1 :]


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = command_parser('ehs_launch', __doc__, 'ehs_bringup')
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
    live_view.add_arguments(parser)
    own, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(own)
    args.ros_args = ros_args
    if (args.hardware or args.emulate) and not args.realtime:
        parser.error('--hardware and --emulate need --realtime')
    if args.emulator_faults and not args.emulate:
        parser.error('--emulator-faults needs --emulate')
    if args.hardware and args.valve_limit is None:
        parser.error('--hardware needs --valve-limit V (a finite valve command limit)')
    if args.valve_limit is not None and not (
        math.isfinite(args.valve_limit) and args.valve_limit > 0.0
    ):
        parser.error(f'--valve-limit must be finite and > 0 V, got {args.valve_limit}')
    if not (args.rt_priority == 0 or 1 <= args.rt_priority <= 99):
        parser.error(f'--rt-priority must be 0 or in [1, 99], got {args.rt_priority}')
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        parser.error(f'--domain-id must be in [0, 232], got {args.domain_id}')
    if not args.namespace.startswith('/'):
        args.namespace = '/' + args.namespace
    return args


def _limit_controller(params: dict[str, dict[str, Any]]) -> None:
    """The controller's output limit no wider than the valve driver's."""
    ctrl = params['controller']
    ctrl['u_limit'] = min(ctrl['u_limit'], params[DRIVER_NODE]['valve_limit'])


def _node_extra(args: argparse.Namespace) -> list[str]:
    """The user's ``--ros-args`` for every node: params files, then the rest."""
    extra: list[str] = []
    for path in args.params_file:
        extra += ['--params-file', str(Path(path).resolve())]
    return extra + list(args.ros_args)


def _with_overrides(scenario: Scenario, duration: float | None, period: float | None) -> Scenario:
    from dataclasses import replace

    if duration is not None:
        scenario = replace(scenario, duration=duration)
    if period is not None:
        try:
            scenario = replace(scenario, period=period)
        except ValueError as exc:
            raise ParameterError(f'--period {period}: {exc}') from None
    return scenario


def main(argv: Sequence[str] | None = None) -> int:
    args = _parse(argv)
    try:
        scenario = _with_overrides(load_scenario(args.scenario), args.duration, args.period)
        variant(args.controller)
        params = node_parameters(
            scenario, args.controller, mode='realtime' if args.realtime else 'lockstep'
        )
        viewer = live_view.launch_parameters(args, LOOP_NODES['plant'])
        args.board = bool(args.hardware or args.emulate)
        if args.hardware:
            params[DRIVER_NODE] = driver_parameters(scenario, args.hardware, args.valve_limit)
            _limit_controller(params)
        if args.domain_id is not None:
            os.environ['ROS_DOMAIN_ID'] = str(args.domain_id)  # claimed like any user's choice
        claim = claim_domain()  # before the children's environment and rclpy.init
    except EhsError as exc:
        print(f'ehs_launch: error: {exc}', file=sys.stderr)
        return 2
    for path in args.params_file:
        if not Path(path).is_file():
            print(f'ehs_launch: error: --params-file {path}: no such file', file=sys.stderr)
            return 2
    args.bag_name = args.bag_name or run_bag_name(scenario.name, args.controller)
    priority = args.rt_priority if args.realtime else 0
    args.loop_prefix, warning = fifo_prefix(priority)
    args.recorder_prefix = fifo_prefix(recorder_priority(priority))[0]
    args.board_prefix = fifo_prefix(board_priority(priority))[0]
    if warning:
        _log(f'warning: {warning}')
    elif args.loop_prefix:
        _log(
            f'actuator and control nodes at SCHED_FIFO priority {args.rt_priority}, the '
            f'recorder at {recorder_priority(priority)}'
            + (f', the emulated board at {board_priority(priority)}' if args.emulate else '')
        )
    _log(f'ROS domain {claim.domain} ({"free" if claim.chosen else DOMAIN_ENV})')

    # Imported here: the ROS side (rclpy) is only needed once the arguments are valid.
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from ehs_bringup.monitor import Monitor

    run_dir = Path(tempfile.mkdtemp(prefix='ehs_launch_'))
    params_file = write_params_file(params, run_dir / 'params.yaml', namespace=args.namespace)
    env = launch_env()
    extra = _node_extra(args)
    group = ProcessGroup()
    stop_requested: dict[str, int | None] = {'signal': None}

    def on_signal(signum: int, _frame: Any) -> None:
        stop_requested['signal'] = signum

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    monitor: Monitor | None = None
    code = 0
    launched_at = time.time()
    recording = False
    try:
        if args.emulate:
            address = start_emulator(
                group,
                [
                    *args.board_prefix,
                    *emulator_command(args.scenario, scenario.period, args.emulator_faults),
                ],
                env,
                args.connect_timeout,
                alive=lambda: stop_requested['signal'] is None,
            )
            _log(f'emulated board listening on {address}')
            params[DRIVER_NODE] = driver_parameters(scenario, address, args.valve_limit)
            _limit_controller(params)
            write_params_file(params, params_file, namespace=args.namespace)
        recording = not args.no_record
        fed = _fed_topics(args) if recording else frozenset()
        for child in _control_children(args, params_file, env, extra, record_feed=bool(fed)):
            group.add(child)
        if viewer is not None and (args.foxglove_process or not recording):
            group.add(Child('live_view', live_view.live_view_command(viewer), env))
        if recording:
            recorder = _recorder_command(scenario, args, params_file, fed)
            if viewer is not None and not args.foxglove_process:  # served from what it records
                recorder = live_view.hosted_command(recorder, viewer)
            group.add(Child('recorder', [*args.recorder_prefix, *recorder], env))
        use_default_profile()  # the monitor's (every child's run_nodes sets its own)
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        monitor = Monitor(
            scenario,
            args.controller,
            expect_recorder=recording,
            collect=not recording,
            realtime=args.realtime,
            namespace=args.namespace,
            actuator=DRIVER_NODE if args.board else 'plant',
            composed=_composed_roles(args),
            fed=fed,
        )
        if args.realtime:
            code = _run_realtime(
                monitor,
                group,
                scenario,
                args,
                stop_requested,
                actuator=lambda: _start_actuator(group, args, params_file, env, extra),
            )
            return code
        _log(f'{scenario.name} / {args.controller}: waiting for the graph to connect')
        if not monitor.wait_connected(
            args.connect_timeout,
            alive=lambda: group.first_exited() is None and stop_requested['signal'] is None,
        ):
            dead = group.first_exited()
            if stop_requested['signal'] is not None:
                _log('stop requested before the start')
                code = 130
            elif dead is not None:
                _log(f'node {dead.name!r} exited with code {dead.poll()} before the start')
                code = EXIT_NODE_FAILED
            else:
                _log(f'graph not connected after {args.connect_timeout} s: {monitor.missing()}')
                code = EXIT_NOT_CONNECTED
            return code
        _log('graph connected: starting time')
        if not monitor.start_plant(10.0):
            _log('the plant did not accept sim/start')
            return EXIT_NOT_CONNECTED
        run_timeout = args.run_timeout or 60.0 + 10.0 * scenario.duration
        code = _follow(monitor, group, scenario, run_timeout, stop_requested)
    finally:
        # CPU per process, read before the children exit (bench/bench_realtime.py).
        cpu = {c.name: c.cpu_seconds() for c in group.children}
        cpu['launcher'] = time.process_time()
        codes = group.stop(log=_log)
        shutil.rmtree(run_dir, ignore_errors=True)
        for s, handler in previous.items():
            signal.signal(s, handler)
        failed = {n: c for n, c in codes.items() if c != 0}
        if failed and code == 0:
            code = EXIT_NODE_FAILED
        for name, c in failed.items():
            _log(f'node {name!r} exited with code {c}')
        if monitor is not None:
            if code == 0 and monitor.complete():
                _report(monitor, scenario, args, launched_at if recording else None, cpu)
            monitor.close()
        rclpy.try_shutdown()
        claim.release()
    return code


def _composed_roles(args: argparse.Namespace) -> frozenset[str]:
    """The loop roles in the composed process, whose topics go between them in-process
    (ehs_bringup.container); none without ``--compose`` or with ``EHS_INTRA_PROCESS=0``."""
    if os.environ.get(INTRA_PROCESS_ENV, '1') == '0':
        return frozenset()
    return _container_roles(args)


def _container_roles(args: argparse.Namespace) -> frozenset[str]:
    """The loop roles in the composed process (none without ``--compose``)."""
    if not args.compose:
        return frozenset()
    roles = {'estimator', 'planner', 'controller'}
    if not args.realtime or args.board:
        roles.add('actuator')
    return frozenset(roles)


def _fed_topics(args: argparse.Namespace) -> frozenset[str]:
    """The topics the recorder takes from the composed process's ``record_feed``: every
    loop topic a node of that process publishes (none without ``--compose`` or with
    ``EHS_RECORD_FEED=0``)."""
    if os.environ.get(RECORD_FEED_ENV, '1') == '0':
        return frozenset()
    roles = _container_roles(args)
    return frozenset(topic for topic, role in LOOP_PUBLISHER.items() if role in roles)


def _control_children(
    args: argparse.Namespace,
    params_file: Path,
    env: dict[str, str],
    extra: list[str],
    record_feed: bool = False,
) -> list[Child]:
    """The loop nodes' processes (lockstep: with the plant; real time: without the actuator)."""
    ns = args.namespace
    if args.compose:
        prefix = ['--control'] if args.realtime else []
        if args.realtime and args.board:
            prefix.append(DRIVER_OPTION)  # the driver beside the controllers
        if record_feed:
            prefix.append(RECORD_FEED_OPTION)
        argv = node_command(
            'ehs_bringup.container', params_file, namespace=ns, extra=extra, prefix=prefix
        )
        return [Child('control' if args.realtime else 'loop', [*args.loop_prefix, *argv], env)]
    nodes = {n: m for n, m in LOOP_NODES.items() if not (args.realtime and n == 'plant')}
    return [
        Child(
            name,
            [*args.loop_prefix, *node_command(module, params_file, namespace=ns, extra=extra)],
            env,
        )
        for name, module in nodes.items()
    ]


def _start_actuator(
    group: ProcessGroup,
    args: argparse.Namespace,
    params_file: Path,
    env: dict[str, str],
    extra: list[str],
) -> None:
    """The real-time actuator's process: the simulated plant in real-time mode, or the valve
    driver on the board (none with ``--compose``: the driver is in the control process)."""
    if args.board and args.compose:
        return
    name, module = (DRIVER_NODE, DRIVER_MODULE) if args.board else ('plant', LOOP_NODES['plant'])
    argv = node_command(module, params_file, namespace=args.namespace, extra=extra)
    group.add(Child(name, [*args.loop_prefix, *argv], env))


def _run_realtime(
    monitor: Any,
    group: ProcessGroup,
    scenario: Scenario,
    args: argparse.Namespace,
    stop_requested: dict[str, Any],
    actuator: Any,
) -> int:
    """The rig's sequence (docs/realtime.md): connect, check sensors, standby, engage, run,
    safe stop. Returns the exit code; the caller stops every process (actuator at 0 V)."""

    def alive() -> bool:
        return group.first_exited() is None and stop_requested['signal'] is None

    def failed(what: str) -> int:
        dead = group.first_exited()
        if stop_requested['signal'] is not None:
            _log(f'stop requested {what}')
            return 130 if stop_requested['signal'] == signal.SIGINT else 143
        if dead is not None:
            _log(f'node {dead.name!r} exited with code {dead.poll()} {what}')
            return EXIT_NODE_FAILED
        _log(f'timed out {what}: {monitor.missing()}')
        return EXIT_NOT_CONNECTED

    name = f'{scenario.name} / {args.controller}'
    _log(f'{name}: real time at {1.0 / scenario.period:g} Hz; starting the control nodes')
    if not monitor.wait_subscribed(args.connect_timeout, alive):
        return failed('while the control nodes started')
    what = 'valve driver on the board' if args.board else 'simulated plant, real-time mode'
    _log(f'control nodes up: starting the actuator ({what})')
    actuator()
    if not monitor.wait_connected(args.connect_timeout, alive):
        return failed('while connecting to the actuator')
    if not monitor.wait_sensors(SENSOR_CHECK_SAMPLES, args.connect_timeout, alive):
        return failed('while checking the sensors')
    from rclpy.parameter import Parameter

    # Arm (the driver), or make sure the self-arming simulated plant is armed: a pause of the
    # standby commands at start-up may have latched its watchdog, which only an explicit
    # arm clears once the commands stream again. Either arms only once the controller's
    # standby commands reach it (they start with the first estimates), so a refusal is
    # asked again for a while. From the engagement on, a latched fault stops the run.
    who = 'valve driver' if args.board else 'simulated plant'
    deadline = time.monotonic() + ARM_PATIENCE
    while True:
        armed, reply = monitor.arm(True, 10.0)
        if armed or time.monotonic() > deadline or not alive():
            break
        monitor.spin_once(0.1)
    if not armed:
        _log(f'the {who} refused to arm: {reply}')
        return EXIT_NODE_FAILED
    _log(f'{who}: {reply}')
    monitor.last_diagnostics.pop(DRIVER_NODE if args.board else 'plant', None)  # a cleared fault
    T = round(scenario.period * 1e9)
    delay = ENGAGE_DELAY
    for _attempt in range(ENGAGE_ATTEMPTS):
        # On the grid, ahead of the newest sample by enough for the request to arrive: a
        # node that has already seen the stamp refuses it, so both engage at this one. The
        # newest encoder sample is taken now (the monitor takes it at its wake-ups only).
        monitor.spin_once(0.0)
        stamp = monitor.latest_stamp() + round(delay * 1e9 / T) * T
        _log(f'sensors ok, controller in standby (0 V): engaging at actuator stamp {stamp} ns')
        if monitor.engage(stamp, 10.0):
            break
        _log(f'engagement refused: {monitor.refusals}')
        delay *= 2.0
    else:
        return EXIT_NOT_CONNECTED
    # The simulated plant's load from the engagement (the emulated board starts its own then).
    disturbance_pending = scenario.disturbance.enabled and not args.board
    end = stamp + round((scenario.duration + STOP_RAMP + 0.1) * 1e9)
    watch = _RunWatch(args.run_timeout or 60.0 + 10.0 * scenario.duration)
    while monitor.latest_stamp() < end:
        monitor.spin_once(0.05)
        now = time.monotonic()
        if not alive():
            return failed('during the run')
        actuator_name = DRIVER_NODE if args.board else 'plant'
        fault = monitor.last_diagnostics.get(actuator_name, {}).get('latched_fault', 'none')
        if fault != 'none':
            who = 'the valve driver' if args.board else 'the simulated plant'
            _log(f'{who} latched a fault: {fault} (valve at 0 V): stopping the run')
            return EXIT_ACTUATOR_FAULT
        if disturbance_pending and monitor.latest_stamp() >= stamp:
            disturbance_pending = False
            on = Parameter('disturbance.enabled', Parameter.Type.BOOL, True)
            if not monitor.set_parameters({'plant': [on]}, 5.0):
                _log('the plant refused disturbance.enabled')
                return EXIT_NODE_FAILED
        t = max(0.0, (monitor.latest_stamp() - stamp) * 1e-9)
        if watch.expired(now, t):
            return EXIT_NODE_FAILED
        if watch.progress_due(now):
            _log(f't = {t:6.3f} / {scenario.duration:.3f} s')
    monitor.wall_s = time.monotonic() - watch.start
    if not args.no_record and not monitor.wait_recorded(end, RECORDER_CATCH_UP):
        _log(f'the recorder has not recorded the run to its end after {RECORDER_CATCH_UP:g} s')
    if args.board:
        disarmed, reply = monitor.arm(False, 5.0)
        _log(f'scenario complete, command ramped to 0 V; valve driver: {reply}')
        if not disarmed:
            return EXIT_NODE_FAILED  # the driver still goes to 0 V on the stop below
    _log('scenario complete, command ramped to 0 V: stopping (actuator safe state 0 V)')
    return 0


class _RunWatch:
    """The wall-time guard of a run: its timeout, and one progress line a second."""

    def __init__(self, timeout: float) -> None:
        self.start = time.monotonic()
        self.timeout = timeout
        self._last_progress = self.start

    def expired(self, now: float, t: float) -> bool:
        """True (and logged) once the run has taken longer than its timeout."""
        if now - self.start <= self.timeout:
            return False
        _log(f'run timeout after {self.timeout:.0f} s at t = {t:.3f} s')
        return True

    def progress_due(self, now: float) -> bool:
        if now - self._last_progress < 1.0:
            return False
        self._last_progress = now
        return True


def _recorder_command(
    scenario: Scenario, args: argparse.Namespace, params: Path, fed: frozenset[str]
) -> list[str]:
    argv = [sys.executable, '-m', 'ehs_bringup.recorder_node', '--ros-args']
    if fed:
        argv += ['-p', f'feed_topics:=[{", ".join(sorted(fed))}]']
    argv += ['-r', f'__ns:={args.namespace}']
    argv += ['-p', f'bag_dir:={Path(args.bag_dir).resolve()}', '-p', f'bag_name:={args.bag_name}']
    argv += ['-p', f'scenario:={scenario.name}', '-p', f'controller:={args.controller}']
    argv += ['-p', f'scenario_file:={scenario.source}', '-p', f'params_file:={params}']
    return argv


def _follow(
    monitor: Any,
    group: ProcessGroup,
    scenario: Scenario,
    run_timeout: float,
    stop_requested: dict[str, Any],
) -> int:
    """Spin the monitor until the plant finishes, a node dies, Ctrl-C, or the timeout."""
    watch = _RunWatch(run_timeout)
    wall0 = watch.start
    plant_name = 'loop' if any(c.name == 'loop' for c in group.children) else 'plant'
    while True:
        monitor.spin_once(0.05)
        now = time.monotonic()
        if stop_requested['signal'] is not None:
            _log('stop requested: shutting down')
            return 130 if stop_requested['signal'] == signal.SIGINT else 143
        dead = group.first_exited()
        if dead is not None:
            if dead.name == plant_name and dead.poll() == 0:
                monitor.drain(2.0)
                monitor.wall_s = now - wall0
                rate = monitor.steps_per_s() or 0.0
                _log(
                    f'scenario complete: {monitor.samples()} samples in {now - wall0:.1f} s '
                    f'({rate:.0f} steps/s while running)'
                )
                return 0
            _log(f'node {dead.name!r} died with code {dead.poll()}: stopping the rest')
            return EXIT_NODE_FAILED
        if watch.expired(now, monitor.sim_time()):
            return EXIT_NODE_FAILED
        if watch.progress_due(now):
            rate = monitor.steps_per_s() or 0.0
            _log(f't = {monitor.sim_time():6.3f} / {scenario.duration:.3f} s ({rate:.0f} steps/s)')


def _report(
    monitor: Any,
    scenario: Scenario,
    args: argparse.Namespace,
    bag_since: float | None,
    cpu: dict[str, float | None] | None = None,
) -> None:
    """Print (and write) the run's metrics: from the recorded bag, or the monitor's data."""
    from ehs_workbench.offline import write_json

    bag = None
    if bag_since is not None:
        from ehs_workbench.analyze import run_result
        from ehs_workbench.bag.reader import load_run

        bag = Path(args.bag_dir).resolve() / args.bag_name  # named by this run, nobody else's
        if not bag.is_dir():
            _log(f'the bag of this run, {bag}, was not written')
            return
        _log(f'metrics from the recorded bag {bag}')
        try:
            result = run_result(load_run(bag))
        except EhsError as exc:  # e.g. a real-time run that never answered a sample
            _log(f'no metrics: {exc}')
            result = {'error': str(exc)}
        result['wall_s'] = monitor.wall_s
    else:
        result = monitor.metrics()
    extra: dict[str, Any] = {}
    if args.realtime:
        extra['realtime'] = True
        if bag_since is not None and bag is not None:
            from ehs_workbench.timing import bag_timing

            extra.update(bag_timing(bag, scenario.period_ns, args.namespace))
        else:
            extra.update(monitor.timing())
        plant = monitor.last_diagnostics.get('plant', {})
        for key in ('jitter_mean_s', 'jitter_max_s', 'overruns'):
            if key in plant:
                extra[f'plant_{key}'] = float(plant[key])
        extra['cpu_s'] = cpu or {}
        _log(
            'command timing at the actuator: late {late_fraction}, latency p50 '
            '{latency_p50_s} s, p99 {latency_p99_s} s, max {latency_max_s} s, '
            '{overruns} overruns'.format(**extra)
        )
    doc = {
        scenario.name: {args.controller: result},
        'meta': study_meta(
            [scenario],
            source='node_graph',
            compose=bool(args.compose),
            wall_s=monitor.wall_s,
            steps_per_s=monitor.steps_per_s(),
            **extra,
        ),
    }
    print(format_study(doc))
    if args.json:
        write_json(doc, args.json)
        _log(f'wrote {args.json}')


if __name__ == '__main__':
    sys.exit(main())
