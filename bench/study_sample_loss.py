# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""How much sample loss the proposed controller's funnel survives, offline (docs/realtime.md).

The offline cores (:func:`ehs_bringup.setup_loop.build_loop`) in the loop of
:func:`ehs_bringup.offline.run_offline`, with what a real-time run does when the actuator's
process stalls: in a stall of ``N`` periods (a gap of ``N·T`` between two answered samples)
the ``N − 1`` samples inside it are superseded (no sensors
published: the estimator and the controller take one step over the gap, with ``dt`` the
stamp difference; the planner advances one period at a time over it; the valve holds the
last command), as ``ehs_plant.actuator.actuator_node`` and the loop nodes do. Commands take
effect ``--latency`` after their sample (the board writes its DAC on arrival). Printed:

- **one stall** of ``N`` periods starting at each instant of a grid (``--every``): the
  largest max |ε1|/ρ over the grid, its instant, and the median;
- **missing samples**: each sample superseded with probability ``p`` (seeded), the max
  |ε1|/ρ of each seed.

|ε1| is measured at every sample (the superseded ones too: the plant moves on), against the
paper's funnel ρ(t), for the shortened scenarios of ``test/test_realtime.py`` (3 s, case 1's
step at 0.25 s) or the full ones (``--full``). ROS-free::

    .venv/bin/python bench/study_sample_loss.py [--case case2] [--stalls 2,4,8,16]
        [--missing 0.01,0.05,0.1] [--full]
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ehs_bringup.latency import CommandPath, LatencyParams
from ehs_bringup.scenario import Scenario, load_scenario, write_shortened
from ehs_bringup.setup_loop import build_loop
from ehs_controller.variants import VARIANTS
from ehs_plant.model import x3_from_pressures
from ehs_plant.timebase import sample_time


def max_funnel_ratio(
    scenario: Scenario, superseded: Callable[[int], bool], latency: float
) -> float:
    """Max |ε1|/ρ of the proposed controller when ``superseded(k)`` samples are skipped."""
    parts = build_loop(scenario, 'proposed')
    plant, estimator, planner, ctrl = parts.plant, parts.estimator, parts.planner, parts.controller
    variant = VARIANTS['proposed']
    rho = parts.paper_rho
    dt = scenario.period
    path = CommandPath(LatencyParams(fixed=latency, dac_update='immediate'), dt)
    u_applied = 0.0
    last: int | None = None
    worst = 0.0
    for k in range(scenario.samples):
        t = sample_time(k, scenario.period_ns)
        y = plant.measure()
        ref = parts.reference.at(t)
        plan = planner.step(ref.position, ref.velocity, dt)  # one period at a time, always
        xd, xd_dot, _ = variant.tracked(ref, plan)
        ratio = abs(y.theta - xd) / rho(t)
        if not math.isfinite(ratio):
            return math.inf
        worst = max(worst, ratio)
        if last is not None and superseded(k):
            u_applied = path.advance(plant, k)
            continue
        x3m = x3_from_pressures(y.p_a, y.p_b, parts.nominal)
        if last is None:
            est = estimator.reset(y.theta, x3m)
            h = dt
        else:
            h = (k - last) * dt
            est = estimator.step(y.theta, x3m, u_applied, h)
        u = ctrl.step(
            t,
            xd,
            xd_dot,
            y.theta,
            est.x2_hat,
            variant.x3(x3m, est.x3_hat),
            est.d1_hat,
            est.d2_hat,
            h,
        )
        last = k
        path.submit(k, u)
        u_applied = path.advance(plant, k)
    return worst


def _floats(text: str) -> list[float]:
    return [float(v) for v in text.split(',') if v]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--case', action='append', help='case1, case2 (default both)')
    parser.add_argument('--stalls', default='2,4,6,8,12,16', help='stall lengths [periods]')
    parser.add_argument('--every', type=float, default=0.05, help='grid of stall starts [s]')
    parser.add_argument('--missing', default='0.01,0.02,0.05,0.1', help='probabilities')
    parser.add_argument('--seeds', type=int, default=3, help='seeds per probability')
    parser.add_argument('--latency', type=float, default=7.0e-4, help='command latency [s]')
    parser.add_argument('--duration', type=float, default=3.0, help='shortened run [s]')
    parser.add_argument('--full', action='store_true', help="the scenarios' own length")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        for case in args.case or ['case1', 'case2']:
            if args.full:
                scenario = load_scenario(case)
            else:
                scenario = load_scenario(write_shortened(case, args.duration, Path(tmp)))
            T = scenario.period
            base = max_funnel_ratio(scenario, lambda _k: False, args.latency)
            print(
                f'{scenario.name}: {scenario.duration:g} s, latency {args.latency * 1e3:g} ms, '
                f'no loss: max |e1|/rho {base:.3f}'
            )
            starts = np.arange(args.every, scenario.duration - 0.05, args.every)
            for n in (int(v) for v in _floats(args.stalls)):
                ratios = []
                for start in starts:
                    k0 = round(start / T)
                    ratio = max_funnel_ratio(
                        scenario, lambda k, k0=k0, n=n: k0 <= k < k0 + n - 1, args.latency
                    )
                    ratios.append((ratio, float(start)))
                worst, at = max(ratios)
                median = float(np.median([r for r, _ in ratios]))
                print(
                    f'  one stall of {n:2d} periods: worst {worst:8.3g} (starting at {at:.2f} s),'
                    f' median {median:.3f} over {len(ratios)} starts'
                )
            for p in _floats(args.missing):
                per_seed = []
                for seed in range(args.seeds):
                    lost = np.random.default_rng(seed).random(scenario.samples) < p
                    per_seed.append(
                        max_funnel_ratio(
                            scenario, lambda k, lost=lost: bool(lost[k]), args.latency
                        )
                    )
                shown = ', '.join(f'{r:.3g}' for r in per_seed)
                print(f'  {p:5.1%} of the samples missing: {shown} (seeds 0-{args.seeds - 1})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
