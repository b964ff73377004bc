# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""95 % intervals, correlations and identifiability of a fit (docs/identification.md §4).

Two covariances of the free parameters, both from the final Jacobian ``J`` of the weighted
residuals ``r`` (``A = JᵀJ``, the segments' states included, so their uncertainty passes into
the globals'):

- the classical one, ``s²·A⁻¹`` with ``s² = |r|²/(m − n)``: right when the residuals are
  independent. Quantised encoder readings and a model not quite the rig's make them correlated
  along a segment, and this interval is then too narrow;
- the cluster-robust (sandwich) one over segments, ``A⁻¹·(Σ_s g_s g_sᵀ)·A⁻¹·S/(S − 1)`` with
  ``g_s = J_sᵀ r_s`` the score of segment ``s``: the analytic counterpart of a bootstrap that
  resamples whole segments, valid whatever the correlation inside a segment.

The reported interval takes, per parameter, the wider of the two (a Student t quantile with
``S − 1`` degrees of freedom for the robust one). Positive parameters are fitted as
logarithms, so their intervals are ``value·exp(±q·σ)`` (never below 0).

A parameter is *not identifiable* when its interval is wider than a factor
:data:`MAX_RATIO` either way (the null offset: wider than ±:data:`MAX_NULL_HALF_WIDTH` V): the
data does not determine it, and the report gives no value for it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import sparse, stats

from ehs_workbench.identify.fit import LINEAR, FitResult

__all__ = ['MAX_NULL_HALF_WIDTH', 'MAX_RATIO', 'Interval', 'intervals']

#: An interval wider than this factor either way: the parameter is not identifiable.
MAX_RATIO = 1.5
#: A null-offset interval wider than ± this [V]: not identifiable.
MAX_NULL_HALF_WIDTH = 0.1


@dataclass(frozen=True)
class Interval:
    """One free parameter's estimate and uncertainty."""

    value: float
    low: float
    high: float
    sigma: float  # of the solved variable: a log-ratio, or volts for the null offset
    identifiable: bool


#: An eigenvalue of the scaled ``JᵀJ`` below this fraction of the largest (forward differences
#: leave ~1e-12 on an exactly undetermined one) is a direction the
#: data does not determine; a parameter that loads on it by more than :data:`_NULL_LOADING`
#: gets an infinite variance.
_NULL_EIGENVALUE = 1.0e-8
_NULL_LOADING = 0.05


def _inverse(jac: sparse.csr_matrix) -> tuple[np.ndarray, np.ndarray]:
    """``(JᵀJ)⁻¹`` on the determined directions, and which variables load on an undetermined
    one (their variance is infinite: a pseudo-inverse alone would give them a finite,
    meaningless one)."""
    a = (jac.T @ jac).toarray()
    d = np.sqrt(np.clip(np.diag(a), 1e-300, None))
    w, v = np.linalg.eigh(a / np.outer(d, d))
    null = w <= _NULL_EIGENVALUE * w.max()
    keep = ~null
    inv = (v[:, keep] / w[keep]) @ v[:, keep].T / np.outer(d, d)
    lost = np.any(np.abs(v[:, null]) > _NULL_LOADING, axis=1)
    inv[lost, :] = 0.0
    inv[:, lost] = 0.0
    return inv, lost


def _covariances(fit: FitResult) -> tuple[np.ndarray, np.ndarray, int]:
    """Classical and cluster-robust covariances of all solved variables, and S."""
    jac: sparse.csr_matrix = fit.jacobian
    r = fit.residuals
    m, n = jac.shape
    a_inv, lost = _inverse(jac)
    s2 = float(r @ r) / max(m - n, 1)
    segments = int(fit.segment_rows.max()) + 1
    weighted = sparse.diags(r) @ jac
    indicator = sparse.csr_matrix(
        (np.ones(m), (fit.segment_rows, np.arange(m))), shape=(segments, m)
    )
    scores = (indicator @ weighted).toarray()  # (S, n)
    meat = scores.T @ scores * segments / max(segments - 1, 1)
    classical, robust = s2 * a_inv, a_inv @ meat @ a_inv
    for cov in (classical, robust):
        cov[lost, lost] = np.inf
    return classical, robust, segments


def intervals(fit: FitResult) -> tuple[dict[str, Interval], np.ndarray]:
    """The free parameters' :class:`Interval` s and their correlation matrix (free order)."""
    classical, robust, segments = _covariances(fit)
    k = len(fit.free)
    q_classical = float(stats.norm.ppf(0.975))
    q_robust = float(stats.t.ppf(0.975, max(segments - 1, 1)))
    out: dict[str, Interval] = {}
    for i, name in enumerate(fit.free):
        s_c = math.sqrt(max(classical[i, i], 0.0))
        s_r = math.sqrt(max(robust[i, i], 0.0))
        half = max(q_classical * s_c, q_robust * s_r)
        value = fit.values[name]
        if name == 'valve_null_offset':
            low, high, ok = value - half, value + half, half <= MAX_NULL_HALF_WIDTH
        elif name in LINEAR:  # the spool's lag [s] and damping
            unit = LINEAR[name][0]
            low, high = value - half * unit, value + half * unit
            ok = low > 0.0 and high <= MAX_RATIO * value and low >= value / MAX_RATIO
        else:
            low, high = value * math.exp(-half), value * math.exp(half)
            ok = half <= math.log(MAX_RATIO)
        out[name] = Interval(value, low, high, max(s_c, s_r), ok)
    cov = robust[:k, :k] if np.all(np.diag(robust)[:k] > 0) else classical[:k, :k]
    d = np.sqrt(np.clip(np.diag(cov), 1e-300, None))
    with np.errstate(invalid='ignore'):
        corr = cov / np.outer(d, d)
    corr[~np.isfinite(d), :] = np.nan  # an undetermined parameter has no correlation
    corr[:, ~np.isfinite(d)] = np.nan
    return out, corr
