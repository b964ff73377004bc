# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""A shipped tuning's wall time and result, with each optimiser, in one run.

Runs ``ehs_tune TUNE --out TMP/<optimiser>`` for ``--optimisers`` (default ``de cma``) on all
cores (or ``--workers``), then prints per optimiser: the wall time, the evaluations, how many
of them held on every tuning draw, the best objective and at which evaluation it was first
within 2 % of its final value, and the held-out hold rates and median μ of the starting and
the tuned gains. Quote ``bench/bench_offline.py`` beside the times.

Usage::

    .venv/bin/python bench/bench_tune.py [--tune retune_2ms] [--optimisers de cma]
        [--budget N] [--workers N] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from ehs_workbench.tune.cli import main as tune_main
from ehs_workbench.tune.evaluate import INFEASIBLE


def _first_within(rows: list[dict], best: float, fraction: float = 0.02) -> int:
    """The first evaluation whose objective is within ``fraction`` of ``best``."""
    for r in rows:
        if r['score'] < INFEASIBLE and r['objective'] <= best * (1.0 + fraction):
            return int(r['i']) + 1
    return -1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--tune', default='retune_2ms')
    parser.add_argument('--optimisers', nargs='+', default=['de', 'cma'])
    parser.add_argument('--budget', type=int)
    parser.add_argument('--workers', type=int)
    parser.add_argument('--keep', metavar='DIR', help='keep the output folders here')
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.keep or tmp)
        for method in args.optimisers:
            out = root / method
            argv = [args.tune, '--out', str(out), '--optimiser', method, '--no-progress']
            if args.budget:
                argv += ['--budget', str(args.budget)]
            if args.workers:
                argv += ['--workers', str(args.workers)]
            t0 = time.perf_counter()
            code = tune_main(argv)
            wall = time.perf_counter() - t0
            doc = json.loads((out / 'report.json').read_text())
            rows = [json.loads(line) for line in (out / 'evaluations.jsonl').open()]
            held = doc['held_out']
            best = doc['tuned_objective']
            print(
                f'{method}: exit {code}, {wall:.0f} s, {doc["evaluations"]} evaluations '
                f'({doc["feasible_evaluations"]} held on every draw), best {best:.4e} rad '
                f'(within 2 % from evaluation {_first_within(rows, best)}); held out: start '
                f'{held["start"]["held"]}/{held["start"]["draws"]}, tuned '
                f'{held["tuned"]["held"]}/{held["tuned"]["draws"]}, tuned median mu '
                f'{held["tuned"]["mu"]["median"]}, Me {held["tuned"]["Me"]["median"]}'
            )


if __name__ == '__main__':
    main()
