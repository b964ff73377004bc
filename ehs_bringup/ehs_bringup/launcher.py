# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""``ehs_launch``: bring up the whole node graph for one scenario and controller.

What ``ros2 launch`` would do, in plain Python (the launch package is not available):

1. write one ``--params-file`` for the run (:mod:`ehs_bringup.node_params`: the same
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

Exit code 0 only when every node exited cleanly; otherwise non-zero, naming the node.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ehs_bringup.isolation import DOMAIN_ENV, claim_domain, run_bag_name
from ehs_bringup.node_params import LOOP_NODES, node_parameters, write_params_file
from ehs_bringup.processes import Child, ProcessGroup
from ehs_bringup.report import format_study, study_meta
from ehs_bringup.scenario import Scenario, load_scenario
from ehs_bringup.setup_loop import variant
from ehs_bringup.version import add_version_argument
from ehs_controller.variants import VARIANTS
from ehs_plant.errors import EhsError
from ehs_plant.runtime.contract import NAMESPACE

__all__ = ['launch_env', 'main', 'node_command']

#: Exit code when a node died or failed.
EXIT_NODE_FAILED = 3
#: Exit code when the graph did not connect in time.
EXIT_NOT_CONNECTED = 4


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


def node_command(module: str, params_file: Path, name: str | None = None) -> list[str]:
    """``python -m <module> --ros-args ...`` in the /ehs namespace with the params file."""
    argv = [sys.executable, '-m', module, '--ros-args', '-r', f'__ns:={NAMESPACE}']
    if name is not None:
        argv += ['-r', f'__node:={name}']
    argv += ['--params-file', str(params_file)]
    return argv


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog='ehs_launch',
        description='Start plant, estimator, planner and controller (and the recorder) as '
        'separate processes over Fast DDS for one scenario, run it in lockstep, and print '
        'the paper metrics.',
    )
    add_version_argument(parser)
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
        '--compose',
        action='store_true',
        help='run the loop nodes in one process sharing one executor',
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
    return parser.parse_args(argv)


def _with_duration(scenario: Scenario, duration: float | None) -> Scenario:
    if duration is None:
        return scenario
    from dataclasses import replace

    return replace(scenario, duration=duration)


def main(argv: Sequence[str] | None = None) -> int:
    args = _parse(argv)
    try:
        scenario = _with_duration(load_scenario(args.scenario), args.duration)
        variant(args.controller)
        params = node_parameters(scenario, args.controller)
        claim = claim_domain()  # before the children's environment and rclpy.init
    except EhsError as exc:
        print(f'ehs_launch: error: {exc}', file=sys.stderr)
        return 2
    args.bag_name = args.bag_name or run_bag_name(scenario.name, args.controller)
    _log(f'ROS domain {claim.domain} ({"free" if claim.chosen else DOMAIN_ENV})')

    # Imported here: the ROS side (rclpy) is only needed once the arguments are valid.
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from ehs_bringup.monitor import Monitor

    run_dir = Path(tempfile.mkdtemp(prefix='ehs_launch_'))
    params_file = write_params_file(params, run_dir / 'params.yaml')
    env = launch_env()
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
        if args.compose:
            group.add(
                Child(
                    'loop',
                    [
                        sys.executable,
                        '-m',
                        'ehs_bringup.container',
                        '--ros-args',
                        '-r',
                        f'__ns:={NAMESPACE}',
                        '--params-file',
                        str(params_file),
                    ],
                    env,
                )
            )
        else:
            for name, module in LOOP_NODES.items():
                group.add(Child(name, node_command(module, params_file), env))
        recording = not args.no_record
        if recording:
            group.add(
                Child(
                    'recorder',
                    _recorder_command(scenario, args, params_file),
                    env,
                )
            )
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        monitor = Monitor(
            scenario, args.controller, expect_recorder=recording, collect=not recording
        )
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
                _report(monitor, scenario, args, launched_at if recording else None)
            monitor.close()
        rclpy.try_shutdown()
        claim.release()
    return code


def _recorder_command(scenario: Scenario, args: argparse.Namespace, params: Path) -> list[str]:
    argv = [sys.executable, '-m', 'ehs_bringup.recorder_node', '--ros-args']
    argv += ['-r', f'__ns:={NAMESPACE}']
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
    wall0 = time.monotonic()
    last_progress = wall0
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
        if now - wall0 > run_timeout:
            _log(f'run timeout after {run_timeout:.0f} s at t = {monitor.sim_time():.3f} s')
            return EXIT_NODE_FAILED
        if now - last_progress >= 1.0:
            last_progress = now
            t = monitor.sim_time()
            rate = monitor.steps_per_s() or 0.0
            _log(f't = {t:6.3f} / {scenario.duration:.3f} s ({rate:.0f} steps/s)')


def _report(
    monitor: Any, scenario: Scenario, args: argparse.Namespace, bag_since: float | None
) -> None:
    """Print (and write) the run's metrics: from the recorded bag, or the monitor's data."""
    from ehs_bringup.offline import write_json

    if bag_since is not None:
        from ehs_bringup.analyze import run_result
        from ehs_bringup.bag.reader import load_run

        bag = Path(args.bag_dir).resolve() / args.bag_name  # named by this run, nobody else's
        if not bag.is_dir():
            _log(f'the bag of this run, {bag}, was not written')
            return
        _log(f'metrics from the recorded bag {bag}')
        result = run_result(load_run(bag))
        result['wall_s'] = monitor.wall_s
    else:
        result = monitor.metrics()
    doc = {
        scenario.name: {args.controller: result},
        'meta': study_meta(
            [scenario],
            source='node_graph',
            compose=bool(args.compose),
            wall_s=monitor.wall_s,
            steps_per_s=monitor.steps_per_s(),
        ),
    }
    print(format_study(doc))
    if args.json:
        write_json(doc, args.json)
        _log(f'wrote {args.json}')


if __name__ == '__main__':
    sys.exit(main())
