# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The compiled closed loop of the batch engine: many runs, metrics reduced on the fly.

Each run is :func:`ehs_workbench.offline.run_offline`'s loop, sample for sample in the same
order (docs/interfaces.md): measure, estimator (reset at sample 0, then stepped with the
command applied over the last period), the tracked trajectory (shared by the batch:
:mod:`ehs_workbench.batch.inputs`), the controller, the plant's step. :data:`LANES` runs go
through each sample together: the estimator and the plant step all of them at once
(:func:`~ehs_workbench.batch.observers.estimator_step_lanes`,
:func:`~ehs_workbench.batch.plant.plant_step_lanes`: vectorised loops over the runs, with
:func:`ehs_workbench.batch.vmath.tanh`), the controller one run after the other. A run's
numbers do not depend on the runs beside it; they are the scalar loop's within the tolerance
of docs/tuning.md §4, no longer to the bit.
Nothing per sample is kept: the paper's metrics (eqs 61-63) and the outcome of
:mod:`ehs_workbench.metrics` are accumulated as the run goes, so memory does not grow with the
duration.

A run whose estimator would be handed a non-finite measurement (the scalar loop's
``ValueError``) stops there, ``diverged`` at that sample, as the scalar loop's NaN rows are.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ehs_workbench.batch import controller as bc
from ehs_workbench.batch import observers as bo
from ehs_workbench.batch import plant as bp

__all__ = ['LANES', 'OUT_SIZE', 'run_kernel']

# The output row of a run. The first nine are METRIC_KEYS in order.
O_ME, O_MU, O_SIGMA, O_ME_RAW, O_MU_RAW, O_SIGMA_RAW = 0, 1, 2, 3, 4, 5
O_FUNNEL_MAX_RATIO, O_PEAK_U, O_OVERSHOOT = 6, 7, 8
O_MAX_ABS_EPS1, O_DIVERGED_AT, O_SAMPLES_RUN = 9, 10, 11
O_PLANT_CLAMPS, O_SATURATIONS, O_REJECTED = 12, 13, 14
O_FUNNEL_VIOLATIONS, O_FUNNEL_RESTARTS, O_NONFINITE, O_INVALID = 15, 16, 17, 18
O_OUTPUT_CLAMPS, O_G3_CLAMPS, O_MAX_RATIO, O_EST_CLAMPS = 19, 20, 21, 22
OUT_SIZE = 23


@njit(cache=True)
def _finish_stats(count: int, peak: float, mean: float, m2: float) -> tuple[float, float, float]:
    """``(max, mean, std with 1/N)`` of a streamed ``|ε1|`` (Welford); NaN for no samples."""
    if count == 0:
        return math.nan, math.nan, math.nan
    return peak, mean, math.sqrt(m2 / count)


#: Runs stepped together through each sample (the width of the lanes' work array:
#: ``bench/bench_lanes.py`` times the lanes against one run at a time).
LANES = bo.LANE_STRIDE

# Per-run accumulators of the outcome and the streamed metrics.
A_DIVERGED_AT, A_MAX_EPS, A_NONFINITE, A_FUNNEL_MAX, A_PEAK_U, A_PAST = 0, 1, 2, 3, 4, 5
A_COUNT, A_PEAK0, A_MEAN0, A_M20, A_PEAK1, A_MEAN1, A_M21, A_SAMPLES = 6, 7, 8, 9, 10, 11, 12, 13
ACC_SIZE = 14


@njit(cache=True)
def _new_accumulators(lanes: int) -> np.ndarray:  # pragma: no cover - compiled
    acc = np.zeros((lanes, ACC_SIZE))
    for j in range(lanes):
        acc[j, A_DIVERGED_AT] = math.nan
        acc[j, A_FUNNEL_MAX] = -math.inf
        acc[j, A_PAST] = -math.inf
    return acc


@njit(cache=True, inline='always')
def _observe(
    a: np.ndarray,
    k: int,
    theta: float,
    x2: float,
    x3: float,
    u: float,
    u_applied: float,
    t: np.ndarray,
    x1d: np.ndarray,
    r: np.ndarray,
    rho: np.ndarray,
    in_window: np.ndarray,
    overshoot: tuple[int, float, float],
    bound: float,
) -> None:  # pragma: no cover - compiled
    """One sample into a run's accumulators: ``run_outcome``'s rule and the metrics."""
    os_from, os_sign, os_final = overshoot
    eps = abs(theta - x1d[k])
    finite = (
        math.isfinite(theta)
        and math.isfinite(x2)
        and math.isfinite(x3)
        and math.isfinite(u)
        and math.isfinite(u_applied)
    )
    if not finite:
        a[A_NONFINITE] = 1.0
    if (not finite or eps > bound) and math.isnan(a[A_DIVERGED_AT]):
        a[A_DIVERGED_AT] = t[k]
    if eps > a[A_MAX_EPS]:
        a[A_MAX_EPS] = eps
    ratio = eps / rho[k]
    if ratio > a[A_FUNNEL_MAX]:
        a[A_FUNNEL_MAX] = ratio
    if abs(u) > a[A_PEAK_U]:
        a[A_PEAK_U] = abs(u)
    if 0 <= os_from <= k:
        v = os_sign * (theta - os_final)
        if v > a[A_PAST]:
            a[A_PAST] = v
    if in_window[k]:
        count = a[A_COUNT] + 1.0
        a[A_COUNT] = count
        raw = abs(theta - r[k])
        a[A_PEAK0] = max(a[A_PEAK0], eps)
        a[A_PEAK1] = max(a[A_PEAK1], raw)
        delta0 = eps - a[A_MEAN0]
        a[A_MEAN0] += delta0 / count
        a[A_M20] += delta0 * (eps - a[A_MEAN0])
        delta1 = raw - a[A_MEAN1]
        a[A_MEAN1] += delta1 / count
        a[A_M21] += delta1 * (raw - a[A_MEAN1])


@njit(cache=True)
def _finish(
    a: np.ndarray,
    ps: np.ndarray,
    cs: np.ndarray,
    es: np.ndarray,
    kind: int,
    os_from: int,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """A run's output row (``O_*``) from its accumulators and its cores' counters."""
    count = int(a[A_COUNT])
    out[O_ME], out[O_MU], out[O_SIGMA] = _finish_stats(count, a[A_PEAK0], a[A_MEAN0], a[A_M20])
    out[O_ME_RAW], out[O_MU_RAW], out[O_SIGMA_RAW] = _finish_stats(
        count, a[A_PEAK1], a[A_MEAN1], a[A_M21]
    )
    out[O_FUNNEL_MAX_RATIO] = a[A_FUNNEL_MAX]
    out[O_PEAK_U] = a[A_PEAK_U]
    out[O_OVERSHOOT] = max(0.0, a[A_PAST]) if os_from >= 0 else 0.0
    out[O_MAX_ABS_EPS1] = math.inf if a[A_NONFINITE] else a[A_MAX_EPS]
    out[O_DIVERGED_AT] = a[A_DIVERGED_AT]
    out[O_SAMPLES_RUN] = a[A_SAMPLES]
    out[O_PLANT_CLAMPS] = ps[bp.S_CLAMPS]
    out[O_SATURATIONS] = ps[bp.S_SATURATIONS]
    out[O_REJECTED] = ps[bp.S_REJECTED]
    out[O_FUNNEL_VIOLATIONS] = cs[bc.S_FUNNEL_VIOLATIONS]
    out[O_FUNNEL_RESTARTS] = cs[bc.S_FUNNEL_RESTARTS]
    out[O_NONFINITE] = cs[bc.S_NONFINITE_OUTPUTS]
    out[O_INVALID] = cs[bc.S_INVALID_INPUTS]
    out[O_OUTPUT_CLAMPS] = cs[bc.S_OUTPUT_CLAMPS]
    out[O_G3_CLAMPS] = cs[bc.S_G3_CLAMPS]
    out[O_MAX_RATIO] = cs[bc.S_MAX_FUNNEL_RATIO]
    out[O_EST_CLAMPS] = bo.estimator_clamps(kind, es)


@njit(cache=True)
def _run_lanes(
    kind: int,
    x3_measured: bool,
    dt: float,
    t: np.ndarray,
    x1d: np.ndarray,
    x1d_dot: np.ndarray,
    r: np.ndarray,
    rho: np.ndarray,
    in_window: np.ndarray,
    overshoot: tuple[int, float, float],
    pp: np.ndarray,
    ep: np.ndarray,
    cp: np.ndarray,
    nominal_x3_per_pa: np.ndarray,
    bound: np.ndarray,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """The runs of the rows of ``pp``, ``ep``, ``cp`` together, sample by sample, into
    ``out``: each run is ``run_offline``'s loop (see the module docstring)."""
    lanes = pp.shape[0]
    pt = np.ascontiguousarray(pp.T)  # lanes are columns (plant_step_lanes, estimator_step_lanes)
    et = np.ascontiguousarray(ep.T)
    ps = np.zeros((bp.STATE_SIZE, lanes))
    es = np.zeros((bo.STATE_SIZE, lanes))
    work = np.zeros(bo.WORK_SIZE * bo.LANE_STRIDE)
    cs = np.zeros((lanes, bc.STATE_SIZE))
    acc = _new_accumulators(lanes)
    active = np.ones(lanes, dtype=np.bool_)
    u = np.zeros(lanes)
    u_applied = np.zeros(lanes)
    theta = np.zeros(lanes)
    x3m = np.zeros(lanes)
    truth = np.zeros((lanes, 3))
    for j in range(lanes):
        bp.plant_reset(ps[:, j])
        bc.controller_reset(cp[j], cs[j])
    left = lanes
    for k in range(t.size):
        for j in range(lanes):
            if not active[j]:
                continue
            theta[j], p_a, p_b = bp.plant_measure(pt[:, j], ps[:, j])
            x3m[j] = nominal_x3_per_pa[j] * (p_a - p_b)  # ehs_runtime.model.x3_from_pressures
            if k == 0:
                bo.estimator_reset(kind, et[:, j], es[:, j], theta[j], x3m[j])
            elif not (
                math.isfinite(theta[j]) and math.isfinite(x3m[j]) and math.isfinite(u_applied[j])
            ):  # the scalar loop's ValueError: the rest of the run is NaN
                a = acc[j]
                a[A_NONFINITE] = 1.0
                if math.isnan(a[A_DIVERGED_AT]):
                    a[A_DIVERGED_AT] = t[k]
                a[A_SAMPLES] = k
                active[j] = False
                left -= 1
        if left == 0:
            break
        if k > 0:
            bo.estimator_step_lanes(kind, et, es, theta, x3m, u_applied, dt, active, work)
        for j in range(lanes):
            if not active[j]:
                continue
            x3_used = x3m[j] if x3_measured else es[bo.S_X3_HAT, j]
            u[j] = bc.controller_step(
                cp[j], cs[j], t[k], x1d[k], x1d_dot[k], theta[j], es[bo.S_X2_HAT, j], x3_used,
                es[bo.S_D1_HAT, j], es[bo.S_D2_HAT, j], dt,
            )  # fmt: skip
            truth[j, 0], truth[j, 1], truth[j, 2] = theta[j], ps[bp.S_X2, j], ps[bp.S_X3, j]
        bp.plant_step_lanes(pt, ps, u, dt, active, u_applied)
        for j in range(lanes):
            if active[j]:
                _observe(
                    acc[j], k, truth[j, 0], truth[j, 1], truth[j, 2], u[j], u_applied[j],
                    t, x1d, r, rho, in_window, overshoot, bound[j],
                )  # fmt: skip
    for j in range(lanes):
        if active[j]:
            acc[j, A_SAMPLES] = t.size
        _finish(acc[j], ps[:, j], cs[j], es[:, j], kind, overshoot[0], out[j])


@njit(cache=True)
def run_kernel(
    kind: int,
    x3_measured: bool,
    dt: float,
    t: np.ndarray,
    x1d: np.ndarray,
    x1d_dot: np.ndarray,
    r: np.ndarray,
    rho: np.ndarray,
    in_window: np.ndarray,
    overshoot: tuple[int, float, float],
    plant: np.ndarray,
    estimator: np.ndarray,
    controller: np.ndarray,
    nominal_x3_per_pa: np.ndarray,
    bound: np.ndarray,
) -> np.ndarray:  # pragma: no cover - compiled
    """Every run of a batch: row ``i`` of the ``plant``, ``estimator`` and ``controller``
    parameter matrices, ``nominal_x3_per_pa`` and ``bound`` is run ``i``; returns the
    ``(runs, OUT_SIZE)`` outputs. The runs go :data:`LANES` at a time."""
    runs = plant.shape[0]
    out = np.empty((runs, OUT_SIZE))
    for i in range(0, runs, LANES):
        e = min(runs, i + LANES)
        _run_lanes(
            kind, x3_measured, dt, t, x1d, x1d_dot, r, rho, in_window, overshoot,
            plant[i:e], estimator[i:e], controller[i:e], nominal_x3_per_pa[i:e], bound[i:e],
            out[i:e],
        )  # fmt: skip
    return out
