# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Exact sample-rate discretisation of the controller's own ODE states (docs/spec.md §4).

The command filters and compensators of the command-filtered backstepping (eqs 43, 47 and the
filters ``Tf·x_c' + x_c = α``) are linear ODEs driven by ``α1``, ``α2`` and ``ζ``. Over one
period ``[t_k, t_k + h]`` these inputs are held (zero-order hold, as the controller sees them
only at the samples); the states then obey, with ``c = 1/Tf``, ``w1 = x2c − α1`` and
``w2 = x3c − α2``::

    w1' = −c·w1                       w2' = −c·w2
    ξ2' = −k2·ξ2 + w2                 (eq 47, ξ3 ≡ 0 by eq 55 with ξ3(0) = 0)
    ξ1' = −k1·ξ1 + ζ·w1 + ζ·ξ2        (eq 43)

a triangular linear system whose exact solution is::

    x2c ← α1 + e^(−ch)·w1             x3c ← α2 + e^(−ch)·w2
    ξ2  ← e^(−k2·h)·ξ2 + ψ(k2, c)·w2
    ξ1  ← e^(−k1·h)·ξ1 + ζ·(ψ(k1, k2)·ξ2 + ψ(k1, c)·w1 + χ(k1, k2, c)·w2)

with ``ψ(p, q) = ∫₀ʰ e^(−p(h−s))·e^(−qs) ds`` (the first divided difference of
``−e^(−hx)``) and ``χ(p, q, r) = ∫₀ʰ e^(−p(h−s))·ψ_s(q, r) ds`` (the second divided difference
of ``e^(−hx)``). Why not forward Euler: with ``Tf = h`` an Euler step
``x_c ← x_c + h/Tf·(α − x_c)`` is ``x_c ← α``, a pure one-sample delay instead of a
first-order lag, and the compensators see a different filter from the one the analysis
assumes. The coefficients depend only on the gains, ``Tf`` and ``h``, so they are computed
once per distinct period and the update costs a few multiplications. Both divided
differences are evaluated without cancellation for any rates, including equal ones
(``k1 = k2`` or ``k = 1/Tf``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ehs_runtime.errors import ParameterError

__all__ = [
    'CompensatorCoefficients',
    'compensator_coefficients',
    'exp_convolution',
    'exp_convolution2',
]

# Below this spread of rates·h the second divided difference uses its Taylor series about the
# mean rate (relative error < 1e-13); above it the difference quotient loses < 1e-12.
_SERIES_SPREAD = 1.0e-3


def exp_convolution(p: float, q: float, h: float) -> float:
    """``ψ(p, q) = ∫₀ʰ e^(−p·(h−s))·e^(−q·s) ds`` [s].

    Equals ``(e^(−qh) − e^(−ph))/(p − q)``, and ``h·e^(−ph)`` when ``p = q``; evaluated with
    ``expm1`` so that close rates lose no digits.

    Parameters
    ----------
    p, q : float
        Decay rates ≥ 0 [1/s] (symmetric).
    h : float
        Interval length > 0 [s].
    """
    lo, hi = (p, q) if p <= q else (q, p)
    x = (hi - lo) * h
    if x > 0.5:
        return (math.exp(-lo * h) - math.exp(-hi * h)) / (hi - lo)
    if x == 0.0:
        return h * math.exp(-hi * h)
    return h * math.exp(-hi * h) * (math.expm1(x) / x)


def exp_convolution2(p: float, q: float, r: float, h: float) -> float:
    """``χ(p, q, r) = ∫₀ʰ e^(−p·(h−s))·ψ_s(q, r) ds`` [s²], ``ψ_s`` as :func:`exp_convolution`.

    This is the second divided difference of ``x ↦ e^(−hx)`` at ``p, q, r`` (symmetric in
    them), ``h²·e^(−ph)/2`` when all three are equal. For rates spread by less than
    ``1e-3/h`` it is the Taylor series about their mean ``m``:
    ``(h²/2)·e^(−hm)·(1 + p2/24 − p3/180)``, ``p_n = Σ((r_i − m)·h)^n``.

    Parameters
    ----------
    p, q, r : float
        Decay rates ≥ 0 [1/s].
    h : float
        Interval length > 0 [s].
    """
    r0, r1, r2 = sorted((p, q, r))
    spread = (r2 - r0) * h
    if spread > _SERIES_SPREAD:
        return (exp_convolution(r0, r1, h) - exp_convolution(r1, r2, h)) / (r2 - r0)
    mean = (r0 + r1 + r2) / 3.0
    y0, y1, y2 = (r0 - mean) * h, (r1 - mean) * h, (r2 - mean) * h
    p2 = y0 * y0 + y1 * y1 + y2 * y2
    p3 = y0**3 + y1**3 + y2**3
    return 0.5 * h * h * math.exp(-mean * h) * (1.0 + p2 / 24.0 - p3 / 180.0)


@dataclass(frozen=True)
class CompensatorCoefficients:
    """Exact one-period transition of filters and compensators (module docstring).

    Attributes
    ----------
    dt : float
        The period ``h`` they were computed for [s].
    filter_decay : float
        ``e^(−h/Tf)``.
    xi1_decay, xi2_decay : float
        ``e^(−k1·h)``, ``e^(−k2·h)``.
    xi1_from_xi2 : float
        ``ψ(k1, k2)`` [s] (multiplied by ζ).
    xi1_from_w1 : float
        ``ψ(k1, 1/Tf)`` [s] (multiplied by ζ).
    xi1_from_w2 : float
        ``χ(k1, k2, 1/Tf)`` [s²] (multiplied by ζ).
    xi2_from_w2 : float
        ``ψ(k2, 1/Tf)`` [s].
    """

    dt: float
    filter_decay: float
    xi1_decay: float
    xi2_decay: float
    xi1_from_xi2: float
    xi1_from_w1: float
    xi1_from_w2: float
    xi2_from_w2: float


def compensator_coefficients(
    k1: float, k2: float, Tf: float, dt: float
) -> CompensatorCoefficients:
    """Transition coefficients of eqs 43, 47 and the command filters over one period.

    Parameters
    ----------
    k1, k2 : float
        Backstepping gains > 0 [1/s].
    Tf : float
        Command filter time constant > 0 [s].
    dt : float
        Period > 0 [s].

    Returns
    -------
    CompensatorCoefficients
    """
    for name, value in (('k1', k1), ('k2', k2), ('Tf', Tf), ('dt', dt)):
        if not (math.isfinite(value) and value > 0.0):
            raise ParameterError(f'{name} must be finite and > 0, got {value!r}')
    c = 1.0 / Tf
    return CompensatorCoefficients(
        dt=dt,
        filter_decay=math.exp(-c * dt),
        xi1_decay=math.exp(-k1 * dt),
        xi2_decay=math.exp(-k2 * dt),
        xi1_from_xi2=exp_convolution(k1, k2, dt),
        xi1_from_w1=exp_convolution(k1, c, dt),
        xi1_from_w2=exp_convolution2(k1, k2, c, dt),
        xi2_from_w2=exp_convolution(k2, c, dt),
    )
