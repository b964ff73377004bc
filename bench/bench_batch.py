# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The batch engine against the scalar engine, in simulated seconds per wall second, one run.

Case 2 (the paper's sine under the eq-60 disturbances) on the paper_robustness draws (J, B,
βe, kt, Af ±20 %), one controller at a time, in this process (one core):

- scalar: :func:`ehs_workbench.offline.run_offline` on ``--scalar-runs`` draws;
- batch, N = 1, 64, 1024, 8192 draws (``--sizes``): :func:`ehs_workbench.batch.engine.run_runs`
  end to end (building every draw's cores, packing, the shared planner pass, the kernel),
  and the kernel alone (the same arrays stepped again).

The kernel is compiled (or loaded from numba's cache) before anything is timed. Ratios are
of figures measured in this run; quote ``bench/bench_offline.py`` beside them.

Usage::

    .venv/bin/python bench/bench_batch.py [--duration 1.0] [--sizes 1 64 1024 8192]
        [--controller proposed] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from dataclasses import replace

from ehs_workbench.batch import pack
from ehs_workbench.batch.engine import run_runs
from ehs_workbench.campaign.sampling import apply_draw, draws, noise_seed
from ehs_workbench.campaign.spec import load_campaign
from ehs_workbench.offline import run_offline
from ehs_workbench.scenario import Scenario


def scenarios(count: int, duration: float) -> list[Scenario]:
    campaign = load_campaign('paper_robustness', samples=count)
    base = replace(
        campaign.scenario, duration=duration, windows=((min(1.0, duration / 2), duration),)
    )
    seed = campaign.seed
    return [apply_draw(base, d.values, noise_seed(seed, d.index)) for d in draws(campaign)]


def time_kernel(runs: list[Scenario], controller: str) -> float:
    """Wall time of the kernel alone on the packed arrays of ``runs``."""
    bounds = [0.5] * len(runs)
    groups, fallback = pack.pack_runs(runs, controller, bounds)
    assert not fallback, fallback
    t0 = time.perf_counter()
    for group in groups.values():
        pack.run_group(group, controller, runs[0].period)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=1.0, help='simulated s per run')
    parser.add_argument('--sizes', type=int, nargs='+', default=[1, 64, 1024, 8192])
    parser.add_argument('--scalar-runs', type=int, default=6)
    parser.add_argument('--controller', default='proposed')
    parser.add_argument('--json', metavar='PATH')
    args = parser.parse_args()
    c = args.controller
    run_runs(scenarios(1, 0.05), c)  # compile or load the kernel
    scalar_runs = scenarios(args.scalar_runs, args.duration)
    t0 = time.perf_counter()
    for s in scalar_runs:
        run_offline(s, c)
    scalar = len(scalar_runs) * args.duration / (time.perf_counter() - t0)
    print(f'{platform.node()}: case 2, {args.duration} s per run, {c}, one core')
    print(f'scalar: {scalar:8.1f} simulated s per wall s ({len(scalar_runs)} runs)')
    doc = {'scalar': scalar, 'duration': args.duration, 'controller': c, 'batch': {}}
    for n in args.sizes:
        runs = scenarios(n, args.duration)
        t0 = time.perf_counter()
        results = run_runs(runs, c, [0.5] * n)
        whole = n * args.duration / (time.perf_counter() - t0)
        kernel = n * args.duration / time_kernel(runs, c)
        assert all(r.engine == 'batch' for r in results)
        doc['batch'][n] = {'end_to_end': whole, 'kernel': kernel}
        print(
            f'batch N={n:5d}: {whole:8.1f} end to end ({whole / scalar:5.1f}x), '
            f'kernel alone {kernel:8.1f} ({kernel / scalar:5.1f}x)'
        )
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as f:
            json.dump(doc, f, indent=2)


if __name__ == '__main__':
    main()
