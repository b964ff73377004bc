# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The paper's tracking metrics (eqs 61-63) and the extra figures of docs/spec.md §5.

On the samples (at the control period T) inside the steady-state windows:

- ``Me = max |ε1|`` (eq 61), ``μ = mean |ε1|`` (eq 62), ``σ = std |ε1|`` with 1/N (eq 63),

where ``ε1 = x1 − x1d`` is the error against what the controller tracks (the planner output
for the proposed controller, the raw reference for the baselines). The same three figures
against the raw reference (``*_raw``), ``funnel_max_ratio = max |ε1|/ρ(t)`` over the whole
run with the paper's ρ(t) (for every controller, so the baselines' violations show), the
peak |u| and the overshoot of the last setpoint change.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ['METRIC_KEYS', 'overshoot', 'tracking_metrics', 'window_mask']

#: The keys every result carries, in table order.
METRIC_KEYS = (
    'Me',
    'mu',
    'sigma',
    'Me_raw',
    'mu_raw',
    'sigma_raw',
    'funnel_max_ratio',
    'peak_u',
    'overshoot',
)


def window_mask(t: np.ndarray, windows: Sequence[tuple[float, float]]) -> np.ndarray:
    """Boolean mask of the samples inside the union of half-open windows ``[lo, hi)``.

    No windows means the whole run. Bounds are compared with a tolerance of 1e-9 s, so a
    sample stamped 1.0 s is inside ``[1, 3)`` whatever the float rounding of ``k·T``.
    """
    if not windows:
        return np.ones_like(t, dtype=bool)
    mask = np.zeros_like(t, dtype=bool)
    for lo, hi in windows:
        mask |= (t >= lo - 1e-9) & (t < hi - 1e-9)
    return mask


def _abs_stats(err: np.ndarray) -> tuple[float, float, float]:
    a = np.abs(err)
    if a.size == 0:
        return float('nan'), float('nan'), float('nan')
    return float(a.max()), float(a.mean()), float(a.std())


def overshoot(t: np.ndarray, x1: np.ndarray, r: np.ndarray) -> float:
    """Overshoot [rad] past the final raw reference after its last jump (0 if none).

    A jump is a sample-to-sample change of the raw reference larger than 1e-6 rad and more
    than 10 times the changes on either side of it (a sampled sine changes at every sample,
    by nearly the same amount as its neighbours: no jump); for a smooth reference (no jump)
    the overshoot is reported as 0.
    """
    d = np.abs(np.diff(r))
    side = np.maximum(np.concatenate(([0.0], d[:-1])), np.concatenate((d[1:], [0.0])))
    jumps = np.flatnonzero((d > 1e-6) & (d > 10.0 * side))
    if jumps.size == 0:
        return 0.0
    k = int(jumps[-1]) + 1
    delta = r[k] - r[k - 1]
    final = r[-1]
    past = np.sign(delta) * (x1[k:] - final)
    return float(max(0.0, past.max()))


def tracking_metrics(
    t: np.ndarray,
    x1: np.ndarray,
    x1d: np.ndarray,
    r: np.ndarray,
    u: np.ndarray,
    rho: np.ndarray,
    windows: Sequence[tuple[float, float]],
) -> dict[str, float]:
    """All metrics of one run (arrays sampled at T; see the module docstring).

    Parameters
    ----------
    t : sample times [s].
    x1 : measured position [rad].
    x1d : the trajectory the controller tracks [rad].
    r : the raw reference [rad].
    u : the valve command [V].
    rho : the paper's prescribed performance function ρ(t) at ``t`` [rad].
    windows : steady-state windows ``[lo, hi)`` [s].
    """
    mask = window_mask(t, windows)
    eps = x1 - x1d
    me, mu, sigma = _abs_stats(eps[mask])
    me_raw, mu_raw, sigma_raw = _abs_stats((x1 - r)[mask])
    return {
        'Me': me,
        'mu': mu,
        'sigma': sigma,
        'Me_raw': me_raw,
        'mu_raw': mu_raw,
        'sigma_raw': sigma_raw,
        'funnel_max_ratio': float(np.max(np.abs(eps) / rho)),
        'peak_u': float(np.max(np.abs(u))),
        'overshoot': overshoot(t, x1, r),
    }
