# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The batch engine's lanes: the plant and the estimator of L runs stepped together.

For L = 1, 8, 32, 64 runs of case 2 (proposed controller's ESMO + LESO, paper plant under the
eq-60 disturbances, each run its own command), it times, in ns per sample and run:

- ``plant_step_lanes`` (one vectorised loop over the lanes per sub-step, ``vmath.tanh``)
  against ``plant_step`` of each run alone (libm's ``tanh``);
- ``estimator_step_lanes`` against ``estimator_step`` of each run alone;

and prints how far the two part (largest difference relative to each state's scale) after
the samples; first, ns per value of ``vmath.tanh`` and libm's ``tanh`` in a loop over 3 M
arguments (the vectorised loop against the call). Figures go to docs/performance.md
("Batch engine"), with ``bench/bench_offline.py`` beside them.

Usage::

    .venv/bin/python bench/bench_lanes.py [--samples 5000]
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable

import numpy as np
from numba import njit

from ehs_workbench.batch import observers as bo
from ehs_workbench.batch import plant as bp
from ehs_workbench.batch import vmath
from ehs_workbench.scenario import load_scenario
from ehs_workbench.setup_loop import build_loop


@njit(cache=False)
def _command(k: int, j: int) -> float:
    return 0.5 * math.sin(k * 0.003 + j) + 0.2 * math.sin(k * 0.031 + 2.0 * j)


@njit(cache=False)
def plant_together(p: np.ndarray, s: np.ndarray, n: int) -> None:
    lanes = p.shape[1]
    u, out, active = np.empty(lanes), np.empty(lanes), np.ones(lanes, dtype=np.bool_)
    for k in range(n):
        for j in range(lanes):
            u[j] = _command(k, j)
        bp.plant_step_lanes(p, s, u, 1e-3, active, out)


@njit(cache=False)
def plant_alone(p: np.ndarray, s: np.ndarray, n: int) -> None:
    for k in range(n):
        for j in range(p.shape[1]):
            bp.plant_step(p[:, j], s[:, j], _command(k, j), 1e-3)


@njit(cache=False)
def _measurement(k: int, j: int) -> tuple[float, float, float]:
    t = k * 1e-3
    return 0.3 * math.sin(t + j), 400.0 * math.cos(3.0 * t + j), _command(k, j)


@njit(cache=False)
def estimator_together(kind: int, p: np.ndarray, s: np.ndarray, n: int) -> None:
    lanes = p.shape[1]
    x1, x3, u = np.empty(lanes), np.empty(lanes), np.empty(lanes)
    work, active = np.zeros(bo.WORK_SIZE * bo.LANE_STRIDE), np.ones(lanes, dtype=np.bool_)
    for k in range(1, n):
        for j in range(lanes):
            x1[j], x3[j], u[j] = _measurement(k, j)
        bo.estimator_step_lanes(kind, p, s, x1, x3, u, 1e-3, active, work)


@njit(cache=False)
def estimator_alone(kind: int, p: np.ndarray, s: np.ndarray, n: int) -> None:
    for k in range(1, n):
        for j in range(p.shape[1]):
            x1, x3, u = _measurement(k, j)
            bo.estimator_step(kind, p[:, j], s[:, j], x1, x3, u, 1e-3)


@njit(cache=False, error_model='numpy')
def tanh_vmath(x: np.ndarray, out: np.ndarray) -> None:
    for i in range(x.size):
        out[i] = vmath.tanh(x[i])


@njit(cache=False)
def tanh_libm(x: np.ndarray, out: np.ndarray) -> None:
    for i in range(x.size):
        out[i] = math.tanh(x[i])


def _ns(fun: Callable[..., None], *args: object, per: int) -> float:
    t0 = time.perf_counter()
    fun(*args)
    return (time.perf_counter() - t0) / per * 1e9


def _parted(a: np.ndarray, b: np.ndarray) -> float:
    scale = np.maximum(np.max(np.abs(b), axis=1, keepdims=True), 1e-300)
    return float(np.max(np.abs(a - b) / scale))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--samples', type=int, default=5000)
    n = parser.parse_args().samples
    parts = build_loop(load_scenario('case2'), 'proposed')
    plant = bp.pack_plant(parts.plant)
    kind, estimator = bo.pack_estimator(parts.estimator)
    x = np.random.default_rng(1).uniform(-3.0, 3.0, 3_000_000)
    out = np.empty_like(x)
    for fun in (tanh_vmath, tanh_libm):
        fun(x[:10], out[:10])
    vector, libm = (
        min(_ns(f, x, out, per=x.size) for _ in range(5)) for f in (tanh_vmath, tanh_libm)
    )
    print(f'tanh: vmath {vector:.2f} ns per value in a loop, libm {libm:.2f} ns')
    print('ns per sample and run; "parted": largest difference over the run, per state scale')
    for lanes in (1, 8, 32, 64):
        pp = np.ascontiguousarray(np.repeat(plant[:, None], lanes, axis=1))
        ep = np.ascontiguousarray(np.repeat(estimator[:, None], lanes, axis=1))
        states = [np.zeros((size, lanes)) for size in (bp.STATE_SIZE,) * 2 + (bo.STATE_SIZE,) * 2]
        for j in range(lanes):
            for s in states[2:]:
                bo.estimator_reset(kind, ep[:, j], s[:, j], 0.0, 400.0 * math.cos(j))
        warm = [np.zeros_like(s) for s in states]
        plant_together(pp, warm[0], 2)
        plant_alone(pp, warm[1], 2)
        estimator_together(kind, ep, states[2].copy(), 3)
        estimator_alone(kind, ep, states[3].copy(), 3)
        per = n * lanes
        plant_t = _ns(plant_together, pp, states[0], n, per=per)
        plant_a = _ns(plant_alone, pp, states[1], n, per=per)
        est_t = _ns(estimator_together, kind, ep, states[2], n, per=per)
        est_a = _ns(estimator_alone, kind, ep, states[3], n, per=per)
        print(
            f'L = {lanes:2d}: plant {plant_t:6.0f} together, {plant_a:6.0f} alone '
            f'(parted {_parted(states[0][:3], states[1][:3]):.1e}); '
            f'estimator {est_t:6.0f} together, {est_a:6.0f} alone '
            f'(parted {_parted(states[2][2:7], states[3][2:7]):.1e})'
        )


if __name__ == '__main__':
    main()
