# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""An experiment for the batch engine: the plant's step for L runs in lockstep.

The batch kernel steps one run after the other. Here L runs share the RK4 loop (all in the
normal case of no stiffness split), and the eq-60 sines, which depend only on t, are computed
once for all of them. The arithmetic of each run is unchanged, so the states are the same to
the bit (printed). It prints µs per sample and run for L = 1, 2, 4, 8 (docs/performance.md,
"Batch engine"; docs/notes/2026-12-25-batch-engine.md).

Usage::

    .venv/bin/python bench/bench_plant_lanes.py
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from ehs_workbench.batch import plant as bp
from ehs_workbench.scenario import load_scenario
from ehs_workbench.setup_loop import build_loop


@njit(cache=False)
def lanes_step(p: np.ndarray, s: np.ndarray, u: np.ndarray, dt: float) -> None:
    """``plant_step`` of every row of ``p``/``s`` under ``u`` together (no stiffness split)."""
    lanes = p.shape[0]
    n = int(p[0, bp.P_SUBSTEPS])
    h = dt / n
    h2 = 0.5 * h
    h6 = h / 6.0
    w1 = p[0, bp.P_W1]
    t0 = s[0, bp.S_T]
    for i in range(n):
        t = t0 + i * h
        sa, sm, se = math.sin(w1 * t), math.sin(w1 * (t + h2)), math.sin(w1 * (t + h))
        for j in range(lanes):
            q = p[j]
            bj, afj, fg, c2, c3 = q[bp.P_BJ], q[bp.P_AFJ], q[bp.P_FG], q[bp.P_C2], q[bp.P_C3]
            inv_c, ps, floor = q[bp.P_INV_C], q[bp.P_PS], q[bp.P_FLOOR]
            a1, a2 = q[bp.P_A1], q[bp.P_A2]
            gu = q[bp.P_G3] * u[j]
            sgn = 1.0 if u[j] >= 0.0 else -1.0
            x1, x2, x3 = s[j, bp.S_X1], s[j, bp.S_X2], s[j, bp.S_X3]
            c = (bj, afj, fg, c2, c3, inv_c, ps, floor, gu, sgn)
            k1x1, k1x2, k1x3 = _stage(x2, x3, c, a1 * sa, a2 * sa)
            k2x1, k2x2, k2x3 = _stage(x2 + h2 * k1x2, x3 + h2 * k1x3, c, a1 * sm, a2 * sm)
            k3x1, k3x2, k3x3 = _stage(x2 + h2 * k2x2, x3 + h2 * k2x3, c, a1 * sm, a2 * sm)
            k4x1, k4x2, k4x3 = _stage(x2 + h * k3x2, x3 + h * k3x3, c, a1 * se, a2 * se)
            s[j, bp.S_X1] = x1 + h6 * (k1x1 + 2.0 * k2x1 + 2.0 * k3x1 + k4x1)
            s[j, bp.S_X2] = x2 + h6 * (k1x2 + 2.0 * k2x2 + 2.0 * k3x2 + k4x2)
            s[j, bp.S_X3] = x3 + h6 * (k1x3 + 2.0 * k2x3 + 2.0 * k3x3 + k4x3)
    for j in range(lanes):
        s[j, bp.S_T] = t0 + dt


@njit(cache=False, inline='always')
def _stage(
    y2: float, y3: float, c: tuple[float, ...], d1: float, d2: float
) -> tuple[float, float, float]:
    """One RK4 stage of eq 4 (``_integrate_held``'s expressions, in its order)."""
    bj, afj, fg, c2, c3, inv_c, ps, floor, gu, sgn = c
    arg = ps - sgn * y3 * inv_c
    if arg < floor:
        arg = floor
    dx2 = y3 - bj * y2 - afj * math.tanh(fg * y2) + d1
    return y2, dx2, -c2 * y2 - c3 * y3 + gu * math.sqrt(arg) + d2


@njit(cache=False)
def run_lanes(p: np.ndarray, s: np.ndarray, n: int) -> None:
    u = np.empty(p.shape[0])
    for k in range(n):
        for j in range(p.shape[0]):
            u[j] = 0.5 * math.sin(k * 0.001 + j)
        lanes_step(p, s, u, 1e-3)


@njit(cache=False)
def run_seq(p: np.ndarray, s: np.ndarray, n: int) -> None:
    for j in range(p.shape[0]):
        for k in range(n):
            bp.plant_step(p[j], s[j], 0.5 * math.sin(k * 0.001 + j), 1e-3)


def _timed(fun, *args) -> float:
    t0 = time.perf_counter()
    fun(*args)
    return time.perf_counter() - t0


def main() -> None:
    parts = build_loop(load_scenario('case2'), 'proposed')
    p = bp.pack_plant(parts.plant)
    print('µs per sample and run: L runs in lockstep vs one after the other (same bits?)')
    n = 20000
    for lanes in (1, 2, 4, 8):
        params = np.ascontiguousarray(np.tile(p, (lanes, 1)))
        run_lanes(params, np.zeros((lanes, bp.STATE_SIZE)), 10)  # compile
        run_seq(params, np.zeros((lanes, bp.STATE_SIZE)), 10)
        together = np.zeros((lanes, bp.STATE_SIZE))
        apart = np.zeros((lanes, bp.STATE_SIZE))
        t_together = _timed(run_lanes, params, together, n) / (n * lanes) * 1e6
        t_apart = _timed(run_seq, params, apart, n) / (n * lanes) * 1e6
        same = np.array_equal(together[:, :3], apart[:, :3])
        print(
            f'L = {lanes}: lockstep {t_together:.2f}, one by one {t_apart:.2f}, same bits {same}'
        )


if __name__ == '__main__':
    main()
