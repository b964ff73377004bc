# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Cost and accuracy of the plant core (``PlantSimulator.step``) against its RK4 sub-steps.

Runs the paper's disturbance case (eq 60: d1 = 500·sin(πt/2), d2 = 5e5·sin(πt/2)) open loop
for 10 s at T = 1 ms under a zero-order-held command u_k = amplitude·sin(2π·f·t_k), and prints
for each sub-step count:

- µs per ``PlantSimulator.step`` (one control period) and simulated seconds per wall second;
- the RK4 error against a run with many more sub-steps (max over every sample of |Δθ|,
  |Δω| (ω = θ') and |ΔP_L|), so users can choose ``substeps``.

Usage::

    PYTHONPATH=ehs_plant .venv/bin/python bench/bench_plant_core.py [--ref-substeps 640]
"""

from __future__ import annotations

import argparse
import math
import time

from ehs_plant.simulator import Disturbance, PlantConfig, PlantSimulator
from ehs_runtime.config import load_model

PERIOD = 1e-3
EQ60 = Disturbance(
    enabled=True,
    d1_amplitude=500.0,
    d1_frequency=math.pi / 2,
    d2_amplitude=5e5,
    d2_frequency=math.pi / 2,
)


def trajectory(substeps: int, duration: float, amplitude: float, frequency: float):
    """(wall seconds, [(θ, θ', x3) at every sample]) of one run."""
    model = load_model()
    sim = PlantSimulator(model, EQ60, PlantConfig(substeps=substeps))
    steps = round(duration / PERIOD)
    commands = [amplitude * math.sin(2 * math.pi * frequency * k * PERIOD) for k in range(steps)]
    states = []
    step = sim.step
    start = time.perf_counter()
    for u in commands:
        step(u, PERIOD)
        states.append(sim.x)
    return time.perf_counter() - start, states, sim.clamp_count


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=10.0, help='simulated seconds')
    parser.add_argument('--substeps', type=int, nargs='+', default=[5, 10, 20, 40])
    parser.add_argument('--ref-substeps', type=int, default=640, help='reference sub-steps')
    parser.add_argument('--amplitude', type=float, default=2.0, help='command amplitude [V]')
    parser.add_argument('--frequency', type=float, default=1.0, help='command frequency [Hz]')
    parser.add_argument('--repeat', type=int, default=3, help='timing runs (best is kept)')
    args = parser.parse_args(argv)

    model = load_model()
    pa_per_x3 = 1.0 / model.x3_per_pa
    _, ref, _ = trajectory(args.ref_substeps, args.duration, args.amplitude, args.frequency)
    steps = len(ref)
    print(
        f'plant core: {args.duration:g} s at T = {PERIOD * 1e3:g} ms, eq-60 disturbances, '
        f'u = {args.amplitude:g}·sin(2π·{args.frequency:g}·t) V held; '
        f'reference: {args.ref_substeps} sub-steps'
    )
    header = (
        f'{"substeps":>8} {"h [µs]":>7} {"µs/step":>8} {"sim s/wall s":>12} '
        f'{"max|Δθ| [rad]":>14} {"max|Δω| [rad/s]":>17} {"max|ΔP_L| [Pa]":>15} {"clamps":>6}'
    )
    print(header)
    print('-' * len(header))
    for n in args.substeps:
        wall = math.inf
        for _ in range(max(1, args.repeat)):
            seconds, states, clamps = trajectory(n, args.duration, args.amplitude, args.frequency)
            wall = min(wall, seconds)
        e1 = max(abs(a[0] - b[0]) for a, b in zip(states, ref, strict=True))
        e2 = max(abs(a[1] - b[1]) for a, b in zip(states, ref, strict=True))
        e3 = max(abs(a[2] - b[2]) for a, b in zip(states, ref, strict=True)) * pa_per_x3
        print(
            f'{n:>8d} {PERIOD / n * 1e6:>7.1f} {wall / steps * 1e6:>8.1f} '
            f'{args.duration / wall:>12.1f} {e1:>14.3e} {e2:>17.3e} {e3:>15.3e} {clamps:>6d}'
        )


if __name__ == '__main__':
    main()
