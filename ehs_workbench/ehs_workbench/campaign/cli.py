# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""``ehs_campaign``: robustness campaigns over uncertain plants, locally or on Dask.

::

    ehs_campaign run CAMPAIGN.yaml --out DIR [--samples N] [--workers N]
                                   [--scheduler tcp://HOST:8786] [--resume]
                                   [--engine batch|scalar] [--json SUMMARY.json]
                                   [--model FILE] [--overrides FILE]
    ehs_campaign report DIR --plots DIR [--json PATH]

``run`` checks the whole campaign file first (a bad key or an impossible distribution
stops it before any run), then runs every (draw, controller) on a local process pool (all
cores by default) or on the Dask cluster at ``--scheduler``, writing each row as it finishes
(:mod:`~ehs_workbench.campaign.store`), with a progress bar (runs done, failures, ETA).
``--engine batch`` (the default) steps many draws at once in the compiled kernel
(:mod:`ehs_workbench.batch.engine`; a draw it cannot run takes the scalar engine, and the
summary counts it); ``--engine scalar`` runs them one by one. The rows are the same either
way (but ``wall_s`` and ``worker``). ``--json`` writes ``{"engine", "runs", "simulated_s",
"wall_s", "scalar_runs"}`` of this invocation.
Stopped (Ctrl-C, a kill, a lost machine), it continues exactly with ``--resume``.
``--model`` and ``--overrides`` (:mod:`ehs_workbench.scenario`) apply to the base scenario
and enter the campaign's hash (when they change it), so ``--resume`` refuses a folder run
without them or with other ones. The estimator's, planner's and controllers' parameters of
the base scenario are built once before any run: a bad gain is an error (exit 2), not a
campaign of failed runs.

``report`` prints the tables (Markdown), writes the JSON summary and draws the figures
(:mod:`~ehs_workbench.campaign.report`).

Exit codes: 0 done (failed runs, diverged ones too, are results, not errors: each row records
its outcome), 2 bad input, 130 interrupted.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ehs_runtime.errors import EhsError
from ehs_runtime.version import add_version_argument, pipe_safe
from ehs_workbench.scenario import add_model_argument, add_overrides_argument, with_overrides

if TYPE_CHECKING:
    from ehs_workbench.campaign.spec import Campaign

__all__ = ['available_cores', 'main', 'positive_int']

_PREFIX = '[ehs_campaign]'


def _log(message: str) -> None:
    print(f'{_PREFIX} {message}', file=sys.stderr, flush=True)


def _log_workers(count: int) -> None:
    _log(f'{count} Dask workers')


def available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be >= 1, got {value}')
    return value


def cmd_run(args: argparse.Namespace) -> int:
    from ehs_workbench.campaign.cluster import package_fingerprint
    from ehs_workbench.campaign.sampling import draws
    from ehs_workbench.campaign.spec import load_campaign
    from ehs_workbench.campaign.store import ResultStore

    campaign = load_campaign(args.campaign, samples=args.samples)
    if args.model is not None:
        campaign = replace(campaign, scenario=campaign.scenario.with_model(args.model))
    if args.overrides is not None:
        campaign = replace(campaign, scenario=with_overrides(campaign.scenario, args.overrides))
    _check_loop_params(campaign)
    all_draws = draws(campaign)
    store = ResultStore(args.out, campaign, all_draws)
    done = store.open(args.resume, package_fingerprint())
    try:
        return _execute(args, store, done)
    finally:
        store.close()


def _check_loop_params(campaign: Campaign) -> None:
    """Build the estimator's, planner's and each controller's parameters of the base scenario
    (the draws do not change them): a bad key or value raises here, before any run."""
    from ehs_workbench.setup_loop import controller_params, estimator_params, planner_params

    scenario = campaign.scenario
    estimator_params(scenario.observers)
    planner_params(scenario.planner, scenario.nominal())
    for controller in campaign.controllers:
        controller_params(controller, scenario.controller)


def _execute(args: argparse.Namespace, store: Any, done: set) -> int:
    """Run what ``store`` has not recorded yet, with a progress bar."""
    from tqdm import tqdm

    from ehs_workbench.campaign.cluster import run_dask
    from ehs_workbench.campaign.execute import ENGINE_KEY, make_tasks, run_local
    from ehs_workbench.campaign.store import read_rows

    campaign, all_draws = store.campaign, store.draws
    tasks = make_tasks(campaign, all_draws, done)
    total = len(all_draws) * len(campaign.controllers)
    outcomes: Counter[str] = Counter()
    engines: Counter[str] = Counter()
    simulated = [0.0]
    if done:
        outcomes.update(read_rows(args.out)['outcome'].to_pylist())
    where = args.scheduler or f'{args.workers or available_cores()} local processes'
    where += f', {args.engine} engine'
    _log(
        f'campaign {campaign.name} ({campaign.hash}): {len(all_draws)} draws x '
        f'{len(campaign.controllers)} controllers = {total} runs, {len(done)} already done; '
        f'{len(tasks)} to run on {where}; results in {args.out}'
    )
    bar = tqdm(
        total=total,
        initial=len(done),
        unit='run',
        desc=campaign.name,
        smoothing=0.05,
        mininterval=0.5,
        dynamic_ncols=True,
        disable=args.no_progress,
    )

    def on_rows(rows: list[dict]) -> None:
        for row in rows:
            engines[row.pop(ENGINE_KEY, 'none')] += 1  # none: a raised or lost run
            outcomes[row['outcome']] += 1
            if row['sim_s'] == row['sim_s']:  # not NaN (a raised or lost run)
                simulated[0] += row['sim_s']
        store.append_rows(rows)
        bar.update(len(rows))
        bar.set_postfix(failed=sum(v for k, v in outcomes.items() if k != 'ok'), refresh=False)

    wall0 = time.perf_counter()
    try:
        if args.scheduler:
            run_dask(tasks, args.scheduler, on_rows, _log_workers, engine=args.engine)
        else:
            run_local(tasks, args.workers or available_cores(), on_rows, engine=args.engine)
    except KeyboardInterrupt:
        bar.close()
        recorded = sum(outcomes.values())
        _log(f'interrupted: {recorded} of {total} runs recorded; continue with --resume')
        return 130
    bar.close()
    store.compact()
    failed = {k: v for k, v in outcomes.items() if k != 'ok'}
    _log(
        f'done: {sum(outcomes.values())} runs, outcomes {dict(sorted(outcomes.items()))}'
        + (f' ({sum(failed.values())} failed)' if failed else '')
    )
    wall = time.perf_counter() - wall0
    if engines['scalar'] and args.engine == 'batch':
        _log(f'{engines["scalar"]} runs took the scalar engine (the batch engine cannot run them)')
    if args.json:
        from ehs_workbench.offline import write_json

        summary = {
            'engine': args.engine,
            'runs': len(tasks),
            'simulated_s': simulated[0],
            'wall_s': wall,
            'scalar_runs': engines['scalar'],
        }
        write_json(summary, args.json)
        _log(f'wrote {args.json}')
    _log(f'report: ehs_campaign report {args.out} --plots {Path(args.out) / "figures"}')
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from ehs_workbench.campaign.report import draw_figures, format_summary, summarize
    from ehs_workbench.campaign.store import read_meta, read_rows
    from ehs_workbench.offline import write_json

    meta = read_meta(args.dir)
    table = read_rows(args.dir)
    doc = summarize(table, meta)
    print(format_summary(doc))
    if args.json:
        write_json(doc, args.json)
        _log(f'wrote {args.json}')
    if args.plots:
        files = draw_figures(table, meta, doc, args.plots)
        _log(f'drew {len(files)} files in {args.plots}')
    return 0


#: The exit codes of ``ehs_campaign`` and ``ehs_campaign run`` (their ``--help`` epilog).
EXIT_HELP = (
    'exit status: 0 done (a run that diverged, left the funnel, raised or was lost is a '
    'result: its row records the outcome); 2 bad input; 130 interrupted (continue with '
    '--resume)'
)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='ehs_campaign',
        description='Monte Carlo and one-factor-at-a-time robustness campaigns: every '
        'controller on the same drawn plants, on all local cores or a Dask cluster.',
        epilog=EXIT_HELP,
    )
    add_version_argument(parser, 'ehs_workbench')
    sub = parser.add_subparsers(dest='command', required=True)
    run = sub.add_parser('run', help='run (or --resume) a campaign', epilog=EXIT_HELP)
    run.add_argument(
        'campaign', help='campaign YAML, or an installed campaign name (paper_robustness)'
    )
    run.add_argument('--out', required=True, help='results folder')
    run.add_argument(
        '--samples', type=positive_int, help='override sampling.samples (oat: sampling.levels)'
    )
    run.add_argument('--workers', type=positive_int, help='local processes (default: every core)')
    add_model_argument(run)
    add_overrides_argument(run)
    run.add_argument('--scheduler', metavar='ADDR', help='Dask scheduler, e.g. tcp://HOST:8786')
    run.add_argument('--resume', action='store_true', help='continue the campaign in --out')
    run.add_argument('--no-progress', action='store_true', help='no progress bar')
    run.add_argument(
        '--engine',
        choices=('batch', 'scalar'),
        default='batch',
        help='batch: many draws per compiled kernel call (default; a draw it cannot run takes '
        'the scalar engine); scalar: one ehs_offline run after the other',
    )
    run.add_argument(
        '--json',
        metavar='SUMMARY',
        help='write {"engine", "runs", "simulated_s", "wall_s", "scalar_runs"} of this run',
    )
    run.set_defaults(func=cmd_run)
    report = sub.add_parser(
        'report',
        help='tables, JSON and figures of a campaign folder',
        epilog='exit status: 0 reported; 2 bad input (not a campaign folder, no rows)',
    )
    report.add_argument('dir', help='results folder of ehs_campaign run')
    report.add_argument('--plots', metavar='DIR', help='draw the figures into this folder')
    report.add_argument('--json', metavar='PATH', help='write the summary as JSON')
    report.set_defaults(func=cmd_report)
    return parser


@pipe_safe
def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if getattr(args, 'scheduler', None) and args.workers:
        print(
            'ehs_campaign: error: --workers is for the local pool, not --scheduler',
            file=sys.stderr,
        )
        return 2
    try:
        return args.func(args)
    except EhsError as exc:
        print(f'ehs_campaign: error: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
