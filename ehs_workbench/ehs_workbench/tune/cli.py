# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""``ehs_tune``: robust gains for a rig, searched over plant draws on the batch engine.

::

    ehs_tune TUNE --out DIR [--budget N] [--workers N] [--scheduler ADDR] [--resume]
                  [--no-progress] [--seed S] [--optimiser de|cma]

TUNE is a tuning YAML or the name of a shipped one (``retune_2ms``, ``retune_identified``;
:mod:`ehs_workbench.tune.spec`). The search runs every candidate on the tuning draws in
parallel (all local cores by default, or the Dask cluster at ``--scheduler``), with a
progress bar; each generation's candidates land in ``DIR/evaluations.jsonl`` as the
generation finishes, so a stopped tuning continues exactly with ``--resume`` (the generation
that was running, and the held-out verification, run again). Then the starting and the tuned
gains run on the held-out draws, and ``DIR`` gets ``gains.yaml`` (for
``ehs_offline --overrides`` and ``ehs_launch --overrides``), ``params.yaml`` (for the nodes'
``--params-file``), ``report.json`` and ``figures/`` (:mod:`ehs_workbench.tune.outputs`).

Exit codes: 0 done; 2 bad input (the tuning file, an option, a used folder); 3 no candidate
held on every tuning draw (the report says how close the best came); 130 interrupted
(continue with ``--resume``).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from ehs_runtime.errors import EhsError
from ehs_runtime.version import add_version_argument, pipe_safe
from ehs_workbench.campaign.cli import available_cores, positive_int

__all__ = ['EXIT_INFEASIBLE', 'main']

EXIT_INFEASIBLE = 3
_PREFIX = '[ehs_tune]'


def _log(message: str) -> None:
    print(f'{_PREFIX} {message}', file=sys.stderr, flush=True)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='ehs_tune',
        description='Search controller gains that hold on every drawn plant and minimise a '
        'robust objective (a quantile of mu, Me or sigma), then verify them on held-out draws.',
        epilog='exit status: 0 done; 2 bad input; 3 no candidate held on every tuning draw; '
        '130 interrupted (continue with --resume)',
    )
    add_version_argument(parser, 'ehs_workbench')
    parser.add_argument('tune', help='tuning YAML, or a shipped name (retune_2ms, ...)')
    parser.add_argument('--out', required=True, help='output folder')
    parser.add_argument('--budget', type=positive_int, help='evaluations (default: the file)')
    parser.add_argument('--workers', type=positive_int, help='local processes (default: all)')
    parser.add_argument('--scheduler', metavar='ADDR', help='Dask scheduler, e.g. tcp://HOST:8786')
    parser.add_argument('--resume', action='store_true', help='continue the tuning in --out')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    parser.add_argument('--seed', type=int, help="the optimiser's seed (default: file)")
    parser.add_argument('--optimiser', choices=('de', 'cma'), help='default: file')
    return parser


def _spec(args: argparse.Namespace) -> Any:
    from ehs_workbench.tune.spec import load_tune

    spec = load_tune(args.tune)
    changes: dict[str, Any] = {}
    if args.budget is not None:
        changes['budget'] = args.budget
    if args.seed is not None:
        if args.seed < 0:
            raise EhsError(f'--seed must be >= 0, got {args.seed}')
        changes['seed'] = args.seed
    if args.optimiser is not None:
        changes['method'] = args.optimiser
    return replace(spec, **changes)


def _run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from ehs_workbench.batch.engine import batch_available
    from ehs_workbench.tune.evaluate import INFEASIBLE
    from ehs_workbench.tune.outputs import report, write_outputs
    from ehs_workbench.tune.run import tune

    spec = _spec(args)
    workers = args.workers or available_cores()
    engine = 'batch engine' if batch_available() else 'scalar engine (numba is not installed)'
    where = args.scheduler or f'{workers} local processes'
    _log(
        f'{spec.name}: {spec.controller} on {spec.scenario.name} (T = {spec.scenario.period:g} '
        f's), {len(spec.parameters)} parameters, {spec.method} with {spec.budget} evaluations '
        f'x {spec.draws.samples} draws, {spec.held_out.samples} held-out draws; {engine} on '
        f'{where}; results in {args.out}'
    )
    bar = tqdm(total=spec.budget, unit='cand', desc=spec.name, disable=args.no_progress)
    best = [INFEASIBLE * 2]

    def on_row(row: dict[str, Any]) -> None:
        best[0] = min(best[0], row['score'])
        bar.update(1)
        bar.set_postfix(best=f'{best[0]:.3f}', refresh=False)

    wall0 = time.perf_counter()
    folder = Path(args.out)
    t = tune(spec, folder, workers, args.scheduler, args.resume, on_row, _log)
    bar.close()
    doc = report(t, time.perf_counter() - wall0, engine)
    files = write_outputs(t, folder, doc)
    _summary(doc)
    _log(f'wrote {len(files)} files in {folder}')
    return 0 if t.best['score'] < INFEASIBLE else EXIT_INFEASIBLE


def _summary(doc: dict[str, Any]) -> None:
    held = doc['held_out']
    for name in ('start', 'tuned'):
        h = held[name]
        lo, hi = h['hold_rate_ci95']
        mu = h['mu']['median']
        mu_text = f'{mu:.3e} rad' if mu is not None else 'n/a'
        _log(
            f'{name:5s} gains: hold {h["held"]}/{h["draws"]} ({100 * lo:.1f}-{100 * hi:.1f} %), '
            f'median mu {mu_text}'
        )
    _log(f'tuned: {doc["tuned"]}')


@pipe_safe
def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.scheduler and args.workers:
        print('ehs_tune: error: --workers is for the local pool, not --scheduler', file=sys.stderr)
        return 2
    try:
        return _run(args)
    except KeyboardInterrupt:
        _log(f'interrupted: continue with ehs_tune {args.tune} --out {args.out} --resume')
        return 130
    except (EhsError, ImportError) as exc:
        print(f'ehs_tune: error: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
