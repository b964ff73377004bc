# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""``ehs_study``: the paper's two case studies, three controllers, through the node graph.

::

    ehs_study [--bag-dir bags] [--plots results/figures] [--json results/study.json] [--compose]

For case1 and case2 and each of proposed, deso_bc and seso_bc, it runs ``ehs_launch`` as a
subprocess (``python -m ehs_bringup.launcher``: the whole node graph in lockstep, with the
recorder), forwarding the launcher's output line by line with a ``[study i/6 scenario/
controller]`` prefix so the progress is visible. Each run records one bag into ``--bag-dir``.
A run that fails (non-zero exit, no bag, timeout) is reported and the others still run.
Then the bags of the successful runs are analysed in this process
(:func:`ehs_workbench.analyze.analyze`): the paper's tables are printed, the JSON written and
the figures drawn. A run that diverged (the launcher's exit code 6) is a result, not a
failure: its bag is analysed, its rows say ``diverged at t = … s``. The exit code is 0 only
when every run succeeded and none diverged; 1 when a run failed; 6 (``EXIT_DIVERGED``) when
every run succeeded and one diverged; 2 bad input; 130 interrupted.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from ehs_bringup.isolation import run_bag_name
from ehs_controller.variants import VARIANTS
from ehs_runtime.errors import EhsError
from ehs_runtime.version import command_parser, pipe_safe
from ehs_workbench.bag.errors import BagError
from ehs_workbench.bag.format import METADATA_FILE
from ehs_workbench.node_params import node_parameters
from ehs_workbench.offline import EXIT_DIVERGED, diverged_runs, expand_choices
from ehs_workbench.scenario import (
    BUILTIN_SCENARIOS,
    add_model_argument,
    add_overrides_argument,
    load_scenario,
    with_model,
    with_overrides,
)

__all__ = ['RunOutcome', 'main', 'run_one']

EXIT_RUN_FAILED = 1
#: ``ehs_study``'s exit codes (its ``--help`` epilog).
EXIT_HELP = (
    f'exit status: 0 every run succeeded and none diverged; {EXIT_RUN_FAILED} a run failed '
    '(the others are still run and analysed); 2 bad input; '
    f'{EXIT_DIVERGED} every run succeeded and a run diverged (ehs_launch exit code '
    f'{EXIT_DIVERGED}: its bag is analysed, its rows say "diverged at t = ... s"); '
    '130 interrupted (docs/reliability.md)'
)
_PREFIX = '[ehs_study]'


def _log(message: str) -> None:
    print(f'{_PREFIX} {message}', file=sys.stderr, flush=True)


@dataclass
class RunOutcome:
    """How one launcher run went."""

    scenario: str
    controller: str
    code: int | None = None
    bag: Path | None = None
    wall_s: float = 0.0
    problem: str = ''
    tail: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problem


def _env() -> dict[str, str]:
    env = dict(os.environ)  # a full copy: the ROS wheels' bootstrap sets LD_LIBRARY_PATH
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['PYTHONUNBUFFERED'] = '1'
    return env


def run_one(
    scenario: str,
    controller: str,
    bag_dir: Path,
    *,
    label: str,
    scenario_arg: str | None = None,
    compose: bool = False,
    duration: float | None = None,
    timeout: float = 0.0,
    launcher: str = 'ehs_bringup.launcher',
    model: str | None = None,
    overrides: str | None = None,
) -> RunOutcome:
    """Run the launcher once, forwarding its output; return what happened.

    ``scenario`` is the scenario's name (its bag is ``isolation.run_bag_name``, passed on);
    ``scenario_arg`` what the launcher is given (a YAML path; default: the name); ``model``
    and ``overrides`` its ``--model`` and ``--overrides`` files.
    """
    outcome = RunOutcome(scenario, controller)
    cmd = [sys.executable, '-m', launcher, '--scenario', scenario_arg or scenario]
    cmd += ['--controller', controller]
    name = run_bag_name(scenario, controller)  # the run's own bag, not the newest one
    cmd += ['--bag-dir', str(bag_dir), '--bag-name', name]
    if compose:
        cmd.append('--compose')
    if duration is not None:
        cmd += ['--duration', repr(duration)]
    if model is not None:
        cmd += ['--model', str(Path(model).resolve())]
    if overrides is not None:
        cmd += ['--overrides', str(Path(overrides).resolve())]
    wall0 = time.monotonic()
    proc = subprocess.Popen(
        cmd,
        env=_env(),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        bufsize=1,
    )

    def pump() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            line = line.rstrip('\n')
            outcome.tail = [*outcome.tail[-19:], line]
            print(f'[{label}] {line}', file=sys.stderr, flush=True)

    reader = threading.Thread(target=pump, name='launcher-output', daemon=True)
    reader.start()
    limit = timeout if timeout > 0 else float('inf')
    try:
        while proc.poll() is None:
            if time.monotonic() - wall0 > limit:
                outcome.problem = f'timed out after {timeout:.0f} s'
                _stop(proc)
                break
            time.sleep(0.1)
    except KeyboardInterrupt:
        _stop(proc)  # the launcher got the terminal's SIGINT too; let it finish stopping
        raise
    finally:
        reader.join(timeout=5.0)
    outcome.code = proc.wait()
    outcome.wall_s = time.monotonic() - wall0
    if (bag_dir / name).is_dir():
        outcome.bag = bag_dir / name
    if not outcome.problem and outcome.code not in (0, EXIT_DIVERGED):
        outcome.problem = f'ehs_launch exited with code {outcome.code}'
    if not outcome.problem and outcome.bag is None:
        outcome.problem = f'no bag {name} appeared in {bag_dir}'
    if outcome.bag is not None and not (outcome.bag / METADATA_FILE).is_file():
        outcome.problem = outcome.problem or 'the bag has no metadata.yaml'
        outcome.problem += f' (salvage the bag with: ehs_bag_recover {outcome.bag})'
    return outcome


def _stop(proc: subprocess.Popen) -> None:
    """SIGINT (the launcher stops its nodes), then SIGTERM, then SIGKILL."""
    for sig, grace in ((signal.SIGINT, 20.0), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        if proc.poll() is not None:
            return
        proc.send_signal(sig)
        try:
            proc.wait(grace)
        except subprocess.TimeoutExpired:
            continue


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = command_parser('ehs_study', __doc__, 'ehs_bringup')
    parser.epilog = EXIT_HELP
    parser.add_argument('--bag-dir', default='bags', help='folder of the bags (default bags/)')
    parser.add_argument(
        '--plots', default='results/figures', help='folder of the figures (default %(default)s)'
    )
    parser.add_argument(
        '--json', default='results/study.json', help='metrics file (default %(default)s)'
    )
    parser.add_argument('--compose', action='store_true', help='loop nodes in one process')
    parser.add_argument(
        '--scenario',
        action='append',
        help=f'a shipped scenario (ehs_offline --list), a scenario YAML, or all (= '
        f'{", ".join(BUILTIN_SCENARIOS)}; repeatable; default all)',
    )
    parser.add_argument(
        '--controller',
        action='append',
        help=f'{", ".join(VARIANTS)} or all (repeatable; default all)',
    )
    parser.add_argument('--duration', type=float, help='override every scenario duration [s]')
    add_model_argument(parser)
    add_overrides_argument(parser)
    parser.add_argument(
        '--run-timeout',
        type=float,
        default=0.0,
        help='per run [s], as ehs_launch --run-timeout (0: 120 s + 20x the scenario)',
    )
    parser.add_argument('--timeout', dest='run_timeout', type=float, help=argparse.SUPPRESS)
    parser.add_argument(
        '--launcher',
        default='ehs_bringup.launcher',
        help=argparse.SUPPRESS,  # the module run with python -m for each run (tests' stand-in)
    )
    return parser.parse_args(argv)


@pipe_safe
def main(argv: Sequence[str] | None = None) -> int:
    args = _parse(argv)
    try:
        names = expand_choices(args.scenario, BUILTIN_SCENARIOS)
        scenarios = [
            with_overrides(with_model(load_scenario(s), args.model), args.overrides) for s in names
        ]
        controllers = expand_choices(args.controller, tuple(VARIANTS))
        unknown = [c for c in controllers if c not in VARIANTS]
        if unknown:
            raise EhsError(
                f'unknown controller(s) {", ".join(unknown)}: choose from {", ".join(VARIANTS)}'
            )
        for scenario in scenarios:  # a bad gain stops the study before any run, not each run
            for controller in controllers:
                node_parameters(scenario, controller)
    except EhsError as exc:
        print(f'ehs_study: error: {exc}', file=sys.stderr)
        return 2
    bag_dir = Path(args.bag_dir).resolve()
    bag_dir.mkdir(parents=True, exist_ok=True)
    plan = [(s, c) for s in scenarios for c in controllers]
    outcomes: list[RunOutcome] = []
    _log(f'{len(plan)} runs, bags into {bag_dir}')
    for i, (scenario, controller) in enumerate(plan, start=1):
        duration = args.duration if args.duration is not None else scenario.duration
        timeout = args.run_timeout or 120.0 + 20.0 * duration
        _log(f'run {i}/{len(plan)}: {scenario.name} / {controller}')
        try:
            outcome = run_one(
                scenario.name,
                controller,
                bag_dir,
                label=f'study {i}/{len(plan)} {scenario.name}/{controller}',
                scenario_arg=scenario.source or scenario.name,
                compose=args.compose,
                duration=args.duration,
                timeout=timeout,
                launcher=args.launcher,
                model=args.model,
                overrides=args.overrides,
            )
        except KeyboardInterrupt:
            _log('interrupted: no further runs')
            return 130
        outcomes.append(outcome)
        if outcome.ok:
            how = ' (diverged)' if outcome.code == EXIT_DIVERGED else ''
            _log(f'run {i}/{len(plan)} done{how} in {outcome.wall_s:.1f} s: {outcome.bag}')
        else:
            _log(f'run {i}/{len(plan)} FAILED ({outcome.problem})')
    return _finish(outcomes, args)


def _finish(outcomes: list[RunOutcome], args: argparse.Namespace) -> int:
    from ehs_workbench.analyze import analyze
    from ehs_workbench.offline import write_json
    from ehs_workbench.plots import plot_runs
    from ehs_workbench.report import diverged_text, format_study

    good = [o for o in outcomes if o.ok and o.bag is not None]
    failed = [o for o in outcomes if not o.ok]
    code = EXIT_RUN_FAILED if failed else 0
    if good:
        try:
            runs, doc = analyze([o.bag for o in good if o.bag is not None])
        except (BagError, EhsError) as exc:
            _log(f'analysis failed: {exc}')
            return EXIT_RUN_FAILED
        doc['meta']['source'] = 'node_graph_bags'
        doc['meta']['compose'] = bool(args.compose)
        doc['meta']['failed_runs'] = [
            {'scenario': o.scenario, 'controller': o.controller, 'problem': o.problem}
            for o in failed
        ]
        print(format_study(doc))
        for scenario, controller, at in diverged_runs(doc):
            _log(f'{scenario} / {controller} {diverged_text(at)}')
            code = code or EXIT_DIVERGED
        write_json(doc, args.json)
        _log(f'wrote {args.json}')
        files = plot_runs(runs, args.plots)
        _log(f'drew {len(files)} figure files (PDF, SVG, PNG) in {args.plots}')
    _log('runs:')
    for o in outcomes:
        status = f'FAILED: {o.problem}' if not o.ok else 'ok'
        status = 'diverged' if o.ok and o.code == EXIT_DIVERGED else status
        _log(f'  {o.scenario:<8} {o.controller:<9} {o.wall_s:7.1f} s  {status}  {o.bag or ""}')
    if failed:
        _log(f'{len(failed)} of {len(outcomes)} runs failed')
        for o in failed:
            if o.tail:
                _log(f'last output of {o.scenario}/{o.controller}:')
                for line in o.tail[-8:]:
                    _log(f'    {line}')
    return code


if __name__ == '__main__':
    sys.exit(main())
