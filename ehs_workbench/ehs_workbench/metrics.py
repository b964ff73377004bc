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

The **outcome** of a run (:func:`run_outcome`, the one rule of ``ehs_offline``, ``ehs_launch``,
``ehs_analyze``, ``ehs_study`` and the campaigns), the first that applies:

- ``diverged``: a state (x1, x2, x3) or the command (u, u_applied) became non-finite, or
  ``|ε1| = |x1 − x1d|`` exceeded the divergence bound [rad]; ``diverged_at`` is the time of
  the first such sample. A campaign's bound is its ``divergence_bound``; a single run's is
  :func:`divergence_bound`: 0.5 rad beyond what the reference's own travel and the initial
  error explain;
- ``left_funnel``: the proposed controller counted funnel violations (the baselines have no
  funnel to keep);
- ``ok``.

A diverged run has no tracking figures: :func:`with_outcome` replaces its metrics by None.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    'DIVERGENCE_MARGIN',
    'METRIC_KEYS',
    'STATE_SIGNALS',
    'RunOutcome',
    'divergence_bound',
    'is_diverged',
    'last_jump',
    'overshoot',
    'run_outcome',
    'tracking_metrics',
    'window_mask',
    'with_outcome',
]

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
    with np.errstate(over='ignore', invalid='ignore'):  # a diverged run: inf, not a warning
        return float(a.max()), float(a.mean()), float(a.std())


def last_jump(t: np.ndarray, r: np.ndarray) -> int:
    """The first sample after the raw reference's last jump (see :func:`overshoot`); -1 for a
    reference without one."""
    d = np.abs(np.diff(r))
    side = np.maximum(np.concatenate(([0.0], d[:-1])), np.concatenate((d[1:], [0.0])))
    steps = np.diff(t)
    regular = steps <= 1.5 * np.min(steps) if steps.size else np.zeros(0, dtype=bool)
    jumps = np.flatnonzero((d > 1e-6) & (d > 10.0 * side) & regular)
    return int(jumps[-1]) + 1 if jumps.size else -1


def overshoot(t: np.ndarray, x1: np.ndarray, r: np.ndarray) -> float:
    """Overshoot [rad] past the final raw reference after its last jump (0 if none).

    A jump is a sample-to-sample change of the raw reference larger than 1e-6 rad and more
    than 10 times the changes on either side of it (a sampled sine changes at every sample,
    by nearly the same amount as its neighbours: no jump); for a smooth reference (no jump)
    the overshoot is reported as 0. A change across a gap in the samples (a real-time record
    that misses some: more than 1.5 sample periods) is no jump: a sine moves far in a gap.
    """
    k = last_jump(t, r)
    if k < 0:
        return 0.0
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


#: The signals whose non-finite value makes a run diverged (those a run has).
STATE_SIGNALS = ('x1', 'x2', 'x3', 'u', 'u_applied')
#: A single run's divergence bound beyond the reference's travel and the initial error [rad]
#: (the shipped campaigns' ``divergence_bound``).
DIVERGENCE_MARGIN = 0.5


@dataclass(frozen=True)
class RunOutcome:
    """The outcome of one run (see the module docstring)."""

    #: ``ok``, ``left_funnel`` or ``diverged``.
    outcome: str
    #: Time [s] of the first sample beyond the rule (None unless diverged).
    diverged_at: float | None
    #: max |ε1| over the run [rad] (inf when a state or the command became non-finite).
    max_abs_eps1: float

    @property
    def diverged(self) -> bool:
        return self.outcome == 'diverged'


def divergence_bound(signals: Mapping[str, np.ndarray]) -> float:
    """A single run's bound on |ε1| [rad]: :data:`DIVERGENCE_MARGIN` plus the raw reference's
    peak-to-peak travel ``r`` plus the initial error |ε1(0)| (a 3 rad step tracked by a
    baseline is an error of 3 rad for a moment, not a divergence)."""
    r = np.asarray(signals['r'], dtype=float)
    r = r[np.isfinite(r)]
    travel = float(np.ptp(r)) if r.size else 0.0
    eps0 = abs(float(signals['x1'][0]) - float(signals['x1d'][0])) if len(signals['x1']) else 0.0
    return DIVERGENCE_MARGIN + travel + (eps0 if math.isfinite(eps0) else 0.0)


def run_outcome(
    signals: Mapping[str, np.ndarray],
    controller: str,
    funnel_violations: int = 0,
    bound: float | None = None,
) -> RunOutcome:
    """The outcome of a run from its per-sample ``signals`` (``t``, ``x1``, ``x1d`` and those
    of :data:`STATE_SIGNALS` it has; ``r`` when ``bound`` is None: :func:`divergence_bound`)."""
    if bound is None:
        bound = divergence_bound(signals)
    states = [np.asarray(signals[k], dtype=float) for k in STATE_SIGNALS if k in signals]
    bad = np.zeros(len(signals['t']), dtype=bool)
    for values in states:
        bad |= ~np.isfinite(values)
    with np.errstate(invalid='ignore', over='ignore'):
        eps = np.abs(np.asarray(signals['x1'], dtype=float) - signals['x1d'])
        bad |= eps > bound
    if not all(bool(np.isfinite(v).all()) for v in states):
        max_abs_eps1 = math.inf
    else:
        max_abs_eps1 = float(np.max(eps)) if eps.size else math.nan
    if bad.any():
        at = float(signals['t'][int(np.argmax(bad))])
        return RunOutcome('diverged', at, max_abs_eps1)
    outcome = 'left_funnel' if controller == 'proposed' and funnel_violations > 0 else 'ok'
    return RunOutcome(outcome, None, max_abs_eps1)


def with_outcome(result: dict[str, Any], outcome: RunOutcome) -> dict[str, Any]:
    """``result`` (a run's metrics) with ``outcome`` and ``diverged_at``; a diverged run's
    metrics (:data:`METRIC_KEYS`) become None."""
    if outcome.diverged:
        result.update({k: None for k in METRIC_KEYS})
    result['outcome'] = outcome.outcome
    result['diverged_at'] = outcome.diverged_at
    return result


def is_diverged(result: Mapping[str, Any]) -> bool:
    """Whether a run's result (see :func:`with_outcome`) says it diverged."""
    return result.get('outcome') == 'diverged'
