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

The command line first becomes one immutable :class:`~ehs_bringup.launch_plan.LaunchPlan`
(nothing starts on a bad option); this module starts the processes of the plan,
:mod:`~ehs_bringup.launch_run` follows the run and :mod:`~ehs_bringup.launch_report` prints
its metrics.

Exit code 0 only when every node exited cleanly; otherwise non-zero, naming the node.
A run that diverged (:func:`ehs_workbench.metrics.run_outcome` on its bag) exits
``EXIT_DIVERGED`` (6), its table saying ``diverged at t = … s``, whether it completed or its
lockstep graph stalled after the divergence (a node refuses to pass a non-finite value on); a
stall in a run that had not diverged is ``EXIT_STALLED`` (7), with the table of the run up to
there; Ctrl-C (SIGTERM) exits 130
(143) at any point, also after the scenario completed, and then prints no table (the bag is
closed: ``ehs_analyze`` reads it). The codes are listed in ``--help``.
"""

from __future__ import annotations

import os
import shutil
import signal
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from ehs_bringup import live_view
from ehs_bringup.board_bringup import (
    DRIVER_MODULE,
    DRIVER_NODE,
    emulator_command,
    start_emulator,
)
from ehs_bringup.compose_options import DRIVER_OPTION, RECORD_FEED_OPTION
from ehs_bringup.isolation import DOMAIN_ENV, DomainClaim, claim_domain
from ehs_bringup.launch_plan import LaunchPlan, build_plan, parse_arguments, run_command
from ehs_bringup.launch_report import report_run
from ehs_bringup.launch_run import (
    EXIT_ACTUATOR_FAULT,
    EXIT_DIVERGED,
    EXIT_HELP,
    EXIT_NODE_FAILED,
    EXIT_NOT_CONNECTED,
    EXIT_STALLED,
    StopRequest,
    connect_lockstep,
    follow_lockstep,
    log,
    run_realtime,
    start_time,
)
from ehs_bringup.processes import Child, ProcessGroup
from ehs_bringup.rt_priority import board_priority, recorder_priority
from ehs_runtime.contract import NAMESPACE
from ehs_runtime.dds_profile import use_default_profile
from ehs_runtime.errors import EhsError
from ehs_runtime.version import pipe_safe
from ehs_workbench.metrics import is_diverged
from ehs_workbench.node_params import LOOP_NODES, write_params_file
from ehs_workbench.report import diverged_text

__all__ = [
    'EXIT_ACTUATOR_FAULT',
    'EXIT_DIVERGED',
    'EXIT_NODE_FAILED',
    'EXIT_NOT_CONNECTED',
    'EXIT_STALLED',
    'launch_env',
    'main',
    'node_command',
]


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


@pipe_safe
def main(argv: Sequence[str] | None = None) -> int:
    args, ros_args = parse_arguments(argv, __doc__, EXIT_HELP)
    try:
        plan = build_plan(args, ros_args)
        plan = replace(plan, command=run_command(sys.argv[1:] if argv is None else argv))
        if plan.domain_id is not None:
            os.environ[DOMAIN_ENV] = str(plan.domain_id)  # claimed like any user's choice
        claim = claim_domain()  # before the children's environment and rclpy.init
    except EhsError as exc:
        print(f'ehs_launch: error: {exc}', file=sys.stderr)
        return 2
    missing = plan.missing_params_file()
    if missing is not None:
        print(f'ehs_launch: error: --params-file {missing}: no such file', file=sys.stderr)
        return 2
    if plan.realtime:
        cores, needed = len(os.sched_getaffinity(0)), cores_needed(plan)
        if cores < needed:
            log(
                f'warning: this real-time form needs {needed} cores (docs/realtime.md), this '
                f'process may use {cores}: expect late commands'
            )
    if plan.rt_warning:
        log(f'warning: {plan.rt_warning}')
    elif plan.loop_prefix:
        priority = plan.rt_priority
        log(
            f'actuator and control nodes at SCHED_FIFO priority {priority}, the '
            f'recorder at {recorder_priority(priority)}'
            + (f', the emulated board at {board_priority(priority)}' if plan.emulate else '')
        )
    log(f'ROS domain {claim.domain} ({"free" if claim.chosen else DOMAIN_ENV})')
    return _launch(plan, claim)


#: The cores a real-time form needs to keep time at 1 kHz (measured, docs/realtime.md): the
#: composed driver and control nodes (the direct loop) with the emulated board and the
#: recorder on two; the separate processes were 84 % late on two.
CORES_COMPOSED, CORES_SEPARATE = 2, 4


def cores_needed(plan: LaunchPlan) -> int:
    """The cores the run's real-time form needs (see :data:`CORES_COMPOSED`)."""
    return CORES_COMPOSED if plan.compose else CORES_SEPARATE


def _launch(plan: LaunchPlan, claim: DomainClaim) -> int:
    """Start the run's processes, follow the run, stop them all, report: the exit code.

    A real-time run's code, and the lockstep codes before time started, are those of the
    run; a finished lockstep run fails too when a node exits non-zero on the stop. A stop
    request (SIGINT/SIGTERM) at any point before the report makes the code 130/143; a
    completed run that diverged, or a real-time run that did not keep time or whose proposed
    controller left its funnel, is :data:`EXIT_DIVERGED`."""
    # Imported here: the ROS side (rclpy) is only needed once the arguments are valid.
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from ehs_bringup.monitor import Monitor

    session = _Session(plan)
    monitor: Monitor | None = None
    code = 0
    realtime_code: int | None = None
    launched_at = time.time()
    try:
        session.start_nodes()
        use_default_profile()  # the monitor's (every child's run_nodes sets its own)
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        monitor = Monitor(
            plan.scenario,
            plan.controller,
            expect_recorder=plan.record,
            collect=not plan.record,
            realtime=plan.realtime,
            namespace=plan.namespace,
            actuator=plan.actuator,
            composed=plan.composed_roles,
            fed=plan.fed_topics,
        )
        group, stop = session.group, session.stop
        if plan.realtime:
            # as is: the nodes' exit codes on the stop below do not change it
            code = realtime_code = run_realtime(monitor, group, plan, stop, session.start_actuator)
        else:
            code = connect_lockstep(monitor, group, plan, stop)
            if code != 0:
                return code
            if not start_time(monitor):
                return EXIT_NOT_CONNECTED
            code = follow_lockstep(monitor, group, plan, stop)
    finally:
        closed, cpu = session.close(code)
        code = closed if realtime_code is None else realtime_code
        if code == 0 and session.stop.requested:  # after the end: while draining, stopping
            log('stop requested after the scenario completed: no report')
            code = session.stop.exit_code()
        if monitor is not None:
            reported = code == 0 or (code == EXIT_STALLED and not session.stop.requested)
            if reported and monitor.complete():
                code = _report(monitor, plan, launched_at if plan.record else None, cpu, code)
            monitor.close()
        rclpy.try_shutdown()
        claim.release()
    return code


def _report(
    monitor: Any,
    plan: LaunchPlan,
    bag_since: float | None,
    cpu: dict[str, float | None],
    code: int,
) -> int:
    """Print the run's metrics (:func:`~ehs_bringup.launch_report.report_run`): ``code`` (0,
    or :data:`EXIT_STALLED` for the part before a stall), :data:`EXIT_DIVERGED` for a run
    that diverged, 130 for a Ctrl-C during the report."""
    try:
        report = report_run(monitor, plan, bag_since, cpu)
    except KeyboardInterrupt:  # the launcher's handlers are restored by now
        log('stop requested during the report')
        return 130
    if report is None:
        return code
    result, meta = report
    if is_diverged(result):
        log(f'the run {diverged_text(result.get("diverged_at"))}: exit code {EXIT_DIVERGED}')
        return EXIT_DIVERGED
    if plan.realtime and code == 0:
        if not meta.get('kept_time', False):
            log(f'the run did not keep time: exit code {EXIT_DIVERGED}')
            return EXIT_DIVERGED
        if result.get('outcome') == 'left_funnel':
            log(f'the proposed controller left its funnel: exit code {EXIT_DIVERGED}')
            return EXIT_DIVERGED
    return code


class _Session:
    """The processes of one run and what they share: the run's folder and params file, the
    children's environment, the process group, the stop request (SIGINT/SIGTERM)."""

    def __init__(self, plan: LaunchPlan) -> None:
        self.plan = plan
        self.run_dir = Path(tempfile.mkdtemp(prefix='ehs_launch_'))
        self.params_file = write_params_file(
            plan.node_params(), self.run_dir / 'params.yaml', namespace=plan.namespace
        )
        self.env = launch_env()
        self.group = ProcessGroup()
        self.stop = StopRequest()
        self._previous = {
            s: signal.signal(s, self.stop.on_signal) for s in (signal.SIGINT, signal.SIGTERM)
        }

    def start_nodes(self) -> None:
        """The emulated board (first: the params file needs its address), the loop nodes
        (real time: without the actuator), the live view and the recorder."""
        plan = self.plan
        if plan.emulate:
            self._start_emulator()
        fed = plan.fed_topics
        for child in self._control_children(record_feed=bool(fed)):
            self.group.add(child)
        viewer = plan.viewer
        if viewer is not None and (plan.foxglove_process or not plan.record):
            self.group.add(Child('live_view', live_view.live_view_command(viewer), self.env))
        if plan.record:
            recorder = _recorder_command(plan, self.params_file, fed)
            if viewer is not None and not plan.foxglove_process:  # served from what it records
                recorder = live_view.hosted_command(recorder, viewer)
            self.group.add(Child('recorder', [*plan.recorder_prefix, *recorder], self.env))

    def _start_emulator(self) -> None:
        plan = self.plan
        address = start_emulator(
            self.group,
            [
                *plan.board_prefix,
                *emulator_command(
                    plan.scenario_arg,
                    plan.scenario.period,
                    plan.emulator_faults,
                    plan.emulator_record,
                ),
            ],
            self.env,
            plan.connect_timeout,
            alive=lambda: not self.stop.requested,
        )
        log(f'emulated board listening on {address}')
        write_params_file(plan.node_params(address), self.params_file, namespace=plan.namespace)

    def _node(self, name: str, module: str, prefix: Sequence[str] = ()) -> Child:
        plan = self.plan
        argv = node_command(
            module,
            self.params_file,
            namespace=plan.namespace,
            extra=plan.node_extra,
            prefix=prefix,
        )
        return Child(name, [*plan.loop_prefix, *argv], self.env)

    def _control_children(self, record_feed: bool = False) -> list[Child]:
        """The loop nodes' processes (lockstep: with the plant; real time: without the
        actuator)."""
        plan = self.plan
        if plan.compose:
            prefix = ['--control'] if plan.realtime else []
            if plan.realtime and plan.board:
                prefix.append(DRIVER_OPTION)  # the driver beside the controllers
            if record_feed:
                prefix.append(RECORD_FEED_OPTION)
            name = 'control' if plan.realtime else 'loop'
            return [self._node(name, 'ehs_bringup.container', prefix)]
        nodes = {n: m for n, m in LOOP_NODES.items() if not (plan.realtime and n == 'plant')}
        return [self._node(name, module) for name, module in nodes.items()]

    def start_actuator(self) -> None:
        """The real-time actuator's process: the simulated plant in real-time mode, or the
        valve driver on the board (none with ``--compose``: the driver is in the control
        process)."""
        plan = self.plan
        if plan.board and plan.compose:
            return
        module = DRIVER_MODULE if plan.board else LOOP_NODES['plant']
        self.group.add(self._node(DRIVER_NODE if plan.board else 'plant', module))

    def close(self, code: int) -> tuple[int, dict[str, float | None]]:
        """Stop every process, remove the run's folder, restore the signal handlers. Returns
        ``code`` (:data:`EXIT_NODE_FAILED` if it was 0 and a node exited non-zero) and the
        CPU time [s] per process (read before the children exit, bench/bench_realtime.py)."""
        cpu = {c.name: c.cpu_seconds() for c in self.group.children}
        cpu['launcher'] = time.process_time()
        codes = self.group.stop(log=log)
        shutil.rmtree(self.run_dir, ignore_errors=True)
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        failed = {n: c for n, c in codes.items() if c != 0}
        if failed and code == 0:
            code = EXIT_NODE_FAILED
        for name, c in failed.items():
            log(f'node {name!r} exited with code {c}')
        return code, cpu


def _recorder_command(plan: LaunchPlan, params: Path, fed: frozenset[str]) -> list[str]:
    argv = [sys.executable, '-m', 'ehs_bringup.recorder_node', '--ros-args']
    if fed:
        argv += ['-p', f'feed_topics:=[{", ".join(sorted(fed))}]']
    argv += ['-r', f'__ns:={plan.namespace}']
    argv += ['-p', f'bag_dir:={plan.bag_dir}', '-p', f'bag_name:={plan.bag_name}']
    argv += ['-p', f'scenario:={plan.scenario.name}', '-p', f'controller:={plan.controller}']
    argv += ['-p', f'scenario_file:={plan.scenario.source}', '-p', f'params_file:={params}']
    argv += ['-p', f'duration:={plan.scenario.duration!r}']
    if plan.command:
        argv += ['-p', f'repeat:={_yaml_string(plan.command)}']
    return argv


def _yaml_string(text: str) -> str:
    """``text`` as a YAML single-quoted string (a ``-p name:=value`` is parsed as YAML)."""
    return "'" + text.replace("'", "''") + "'"


if __name__ == '__main__':
    sys.exit(main())
