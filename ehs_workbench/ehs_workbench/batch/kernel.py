# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The compiled closed loop of the batch engine: many runs, metrics reduced on the fly.

Each run is :func:`ehs_workbench.offline.run_offline`'s loop, sample for sample in the same
order (docs/interfaces.md): measure, estimator (reset at sample 0, then stepped with the
command applied over the last period), the tracked trajectory (shared by the batch:
:mod:`ehs_workbench.batch.inputs`), the controller, the plant's step. Nothing per sample is
kept: the paper's metrics (eqs 61-63) and the outcome of :mod:`ehs_workbench.metrics` are
accumulated as the run goes, so memory does not grow with the duration.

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

__all__ = ['OUT_SIZE', 'run_kernel']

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


@njit(cache=True)
def _run_one(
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
    nominal_x3_per_pa: float,
    bound: float,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """One run into ``out`` (see the ``O_*`` indices)."""
    ps = np.zeros(bp.STATE_SIZE)
    es = np.zeros(bo.STATE_SIZE)
    cs = np.zeros(bc.STATE_SIZE)
    bp.plant_reset(ps)
    bc.controller_reset(cp, cs)
    os_from, os_sign, os_final = overshoot
    n = t.size
    u_applied = 0.0
    diverged_at = math.nan
    max_eps = 0.0
    nonfinite = False
    funnel_max = -math.inf
    peak_u = 0.0
    past = -math.inf
    # Streamed |ε1| against the tracked (0) and the raw (1) reference, inside the windows.
    count = 0
    peak0 = mean0 = m20 = peak1 = mean1 = m21 = 0.0
    k = 0
    while k < n:
        theta, p_a, p_b = bp.plant_measure(pp, ps)
        x3m = nominal_x3_per_pa * (p_a - p_b)  # ehs_runtime.model.x3_from_pressures
        if k == 0:
            x2h, d1h, x3h, d2h = bo.estimator_reset(kind, ep, es, theta, x3m)
        elif math.isfinite(theta) and math.isfinite(x3m) and math.isfinite(u_applied):
            x2h, d1h, x3h, d2h = bo.estimator_step(kind, ep, es, theta, x3m, u_applied, dt)
        else:  # the scalar loop's ValueError: the rest of the run is NaN
            nonfinite = True
            if math.isnan(diverged_at):
                diverged_at = t[k]
            break
        x3_used = x3m if x3_measured else x3h
        u = bc.controller_step(cp, cs, t[k], x1d[k], x1d_dot[k], theta, x2h, x3_used, d1h, d2h, dt)
        x2, x3 = ps[bp.S_X2], ps[bp.S_X3]
        u_applied = bp.plant_step(pp, ps, u, dt)
        # The outcome (ehs_workbench.metrics.run_outcome) and the metrics of this sample.
        eps = abs(theta - x1d[k])
        finite = (
            math.isfinite(theta)
            and math.isfinite(x2)
            and math.isfinite(x3)
            and math.isfinite(u)
            and math.isfinite(u_applied)
        )
        if not finite:
            nonfinite = True
        if (not finite or eps > bound) and math.isnan(diverged_at):
            diverged_at = t[k]
        if eps > max_eps:
            max_eps = eps
        ratio = eps / rho[k]
        if ratio > funnel_max:
            funnel_max = ratio
        if abs(u) > peak_u:
            peak_u = abs(u)
        if 0 <= os_from <= k:
            v = os_sign * (theta - os_final)
            if v > past:
                past = v
        if in_window[k]:
            count += 1
            raw = abs(theta - r[k])
            peak0 = max(peak0, eps)
            peak1 = max(peak1, raw)
            delta0 = eps - mean0
            mean0 += delta0 / count
            m20 += delta0 * (eps - mean0)
            delta1 = raw - mean1
            mean1 += delta1 / count
            m21 += delta1 * (raw - mean1)
        k += 1
    out[O_ME], out[O_MU], out[O_SIGMA] = _finish_stats(count, peak0, mean0, m20)
    out[O_ME_RAW], out[O_MU_RAW], out[O_SIGMA_RAW] = _finish_stats(count, peak1, mean1, m21)
    out[O_FUNNEL_MAX_RATIO] = funnel_max
    out[O_PEAK_U] = peak_u
    out[O_OVERSHOOT] = max(0.0, past) if os_from >= 0 else 0.0
    out[O_MAX_ABS_EPS1] = math.inf if nonfinite else max_eps
    out[O_DIVERGED_AT] = diverged_at
    out[O_SAMPLES_RUN] = k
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
    ``(runs, OUT_SIZE)`` outputs."""
    runs = plant.shape[0]
    out = np.empty((runs, OUT_SIZE))
    for i in range(runs):
        _run_one(
            kind, x3_measured, dt, t, x1d, x1d_dot, r, rho, in_window, overshoot,
            plant[i], estimator[i], controller[i], nominal_x3_per_pa[i], bound[i], out[i],
        )  # fmt: skip
    return out
