# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""What the unrolled RK4 loops save: each against one shared RK4 helper over ``derivative``.

The observers' ``advance`` (``MechanicalEso``, ``Leso``, ``Seso``) and the plant's
``_integrate_held`` write the four RK4 stages out on local floats. The alternative that
shares the stage code is one generic RK4 sub-step over a state tuple that calls the class's
reference ``derivative`` at each stage (the form ``test_exactness.py`` and
``test_simulator.py`` check the loops against). For each core this times one estimator or
plant step (1 ms, the installed sub-steps) both ways on the same open-loop inputs and prints
µs per step and the ratio (median of ``--repeat`` interleaved rounds).

Usage::

    .venv/bin/python bench/bench_hot_loops.py [--steps 2000 --repeat 5]
"""

from __future__ import annotations

import argparse
import math
import platform
import statistics
import time
from collections.abc import Callable, Sequence

from ehs_observers.estimators import make_estimator
from ehs_observers.leso import Leso
from ehs_observers.params import load_observer_params
from ehs_observers.seso import Seso
from ehs_plant.simulator import Disturbance, PlantSimulator, derivative, rk4_step
from ehs_runtime.config import load_model
from ehs_runtime.model import x3_from_pressures

State = tuple[float, ...]
Deriv = Callable[[tuple[float, float], State], Sequence[float]]
T = 1.0e-3


def rk4_substep(
    f: Deriv,
    s: State,
    start: tuple[float, float],
    mid: tuple[float, float],
    end: tuple[float, float],
    h: float,
) -> State:
    """One classical RK4 step of ``s' = f(measurement, s)``: the shared-helper form."""
    k1 = f(start, s)
    k2 = f(mid, tuple(x + 0.5 * h * k for x, k in zip(s, k1, strict=True)))
    k3 = f(mid, tuple(x + 0.5 * h * k for x, k in zip(s, k2, strict=True)))
    k4 = f(end, tuple(x + h * k for x, k in zip(s, k3, strict=True)))
    return tuple(
        x + h / 6.0 * (a + 2.0 * (b + c) + d)
        for x, a, b, c, d in zip(s, k1, k2, k3, k4, strict=True)
    )


def rk4_interval(
    f: Deriv, s: State, y0: tuple[float, float], y1: tuple[float, float], dt: float, n: int
) -> State:
    """``n`` :func:`rk4_substep` over ``dt`` with the measurements linear in time."""
    h = dt / n
    for i in range(n):
        a = i / n
        m = (i + 0.5) / n
        e = (i + 1) / n
        s = rk4_substep(
            f,
            s,
            (y0[0] + a * (y1[0] - y0[0]), y0[1] + a * (y1[1] - y0[1])),
            (y0[0] + m * (y1[0] - y0[0]), y0[1] + m * (y1[1] - y0[1])),
            (y0[0] + e * (y1[0] - y0[0]), y0[1] + e * (y1[1] - y0[1])),
            h,
        )
    return s


def open_loop(steps: int) -> list[tuple[float, float, float]]:
    """``(x1, x3, u_prev)`` of the true plant under ``u = 1 + 0.5·sin(2πt)`` V."""
    model = load_model()
    plant = PlantSimulator(model, Disturbance(enabled=True))
    out = []
    u = 0.0
    for k in range(steps):
        y = plant.measure()
        out.append((y.theta, x3_from_pressures(y.p_a, y.p_b, model), u))
        u = plant.step(1.0 + 0.5 * math.sin(2.0 * math.pi * k * T), T)
    return out


def time_unrolled(kind: str, rec: list[tuple[float, float, float]]) -> float:
    """µs per ``estimator.step`` (the unrolled loops)."""
    est = make_estimator(kind, load_model(), load_observer_params())
    est.reset(rec[0][0], rec[0][1])
    c0 = time.perf_counter()
    for x1, x3, u in rec[1:]:
        est.step(x1, x3, u, T)
    return 1e6 * (time.perf_counter() - c0) / (len(rec) - 1)


def time_shared(kind: str, rec: list[tuple[float, float, float]]) -> float:
    """µs per step of the same observers as :func:`rk4_interval` of their ``derivative``."""
    model = load_model()
    params = load_observer_params()
    est = make_estimator(kind, model, params)
    if kind == 'seso':
        seso = Seso(model, params)

        def f(y: tuple[float, float], s: State) -> Sequence[float]:
            return seso.derivative(y[0], u, *s)

        s: State = (rec[0][0], 0.0, rec[0][1], 0.0)
    else:
        mech = est._mech  # the same gains as the unrolled run
        leso = Leso(model, params)

        def f(y: tuple[float, float], s: State) -> Sequence[float]:
            return (
                *mech.derivative(y[0], y[1], s[0], s[1], s[2]),
                *leso.derivative(y[1], s[1], u, s[3], s[4]),
            )

        s = (rec[0][0], 0.0, 0.0, rec[0][1], 0.0)
    n = params.substeps
    c0 = time.perf_counter()
    for k in range(1, len(rec)):
        x1, x3, u = rec[k]
        s = rk4_interval(f, s, rec[k - 1][:2], (x1, x3), T, n)
    return 1e6 * (time.perf_counter() - c0) / (len(rec) - 1)


def time_plant(shared: bool, steps: int) -> float:
    """µs per plant step (1 ms, the installed sub-steps), unrolled or :func:`rk4_step`."""
    model = load_model()
    dist = Disturbance(enabled=True)
    plant = PlantSimulator(model, dist)
    n = plant.config.substeps
    h = T / n
    x = plant.x
    c0 = time.perf_counter()
    for k in range(steps):
        u = 1.0 + 0.5 * math.sin(2.0 * math.pi * k * T)
        if shared:

            def f(t: float, z: State, u: float = u) -> State:
                return derivative(t, z, u, model, dist)[0]

            for i in range(n):
                x = rk4_step(f, k * T + i * h, x, h)
        else:
            plant.step(u, T)
    return 1e6 * (time.perf_counter() - c0) / steps


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--steps', type=int, default=2000, help='1 ms steps per timing')
    parser.add_argument('--repeat', type=int, default=5, help='interleaved rounds (median)')
    args = parser.parse_args(argv)
    rec = open_loop(args.steps)
    rows: dict[str, tuple[list[float], list[float]]] = {
        k: ([], []) for k in ('esmo_leso', 'deso', 'seso', 'plant')
    }
    for _ in range(max(1, args.repeat)):
        for kind in ('esmo_leso', 'deso', 'seso'):
            rows[kind][0].append(time_unrolled(kind, rec))
            rows[kind][1].append(time_shared(kind, rec))
        rows['plant'][0].append(time_plant(False, args.steps))
        rows['plant'][1].append(time_plant(True, args.steps))
    print(
        f'RK4 hot loops, Python {platform.python_version()} on {platform.machine()}; '
        f'{args.steps} steps of 1 ms, median of {args.repeat} interleaved rounds'
    )
    print(f'{"core":<10} {"unrolled [µs/step]":>18} {"shared [µs/step]":>16} {"ratio":>6}')
    for kind, (unrolled, shared) in rows.items():
        a, b = statistics.median(unrolled), statistics.median(shared)
        print(f'{kind:<10} {a:18.1f} {b:16.1f} {b / a:6.2f}')
    print(
        'unrolled: estimator.step / PlantSimulator.step as installed; shared: one generic RK4 '
        'sub-step over a tuple calling derivative() per stage (no clamp counting).'
    )


if __name__ == '__main__':
    main()
