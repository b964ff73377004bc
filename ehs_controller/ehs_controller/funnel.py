# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Prescribed performance funnel and error transformation (paper eqs 34-41).

- Performance function (eq 34): ``ρ(t) = (ρ0 − ρ∞)·e^(−φt) + ρ∞`` and its derivative
  ``ρ'(t) = −φ·(ρ0 − ρ∞)·e^(−φt)``.
- Normalised error ``λ = ε1/ρ``; the funnel (eq 36) is ``−v̲ < λ < v̄``.
- Transformation (eq 39) ``z1 = ½·ln((λ + v̲)/(v̄ − λ))`` and its inverse (eqs 37-38)
  ``λ = S(z1) = (v̄·e^z1 − v̲·e^−z1)/(e^z1 + e^−z1)``.
- ``ζ = ∂z1/∂ε1 = (1/(2ρ))·(1/(v̄ − λ) + 1/(λ + v̲))`` (eq 41).

docs/spec.md §4: λ must never reach ``−v̲`` or ``v̄``. :func:`saturate_lambda` keeps it inside
``[−v̲ + m·w, v̄ − m·w]`` with ``w = v̲ + v̄`` the funnel width and ``m`` the margin, and says
whether it had to, so that the controller can count the violation and keep controlling with
finite numbers.

Plain float functions, no numpy. :meth:`~ehs_controller.controller.BacksteppingController.step`
writes eqs 34, 39 and 41 out inline; ``test_funnel.py`` checks at every sample of a trajectory
that it gives exactly the floats these functions give.
"""

from __future__ import annotations

import math

__all__ = [
    'funnel_bounds',
    'inverse_transform',
    'performance',
    'rho',
    'rho_dot',
    'saturate_lambda',
    'transform',
    'zeta',
]


def rho(t: float, rho0: float, rho_inf: float, phi: float) -> float:
    """Prescribed performance function ``ρ(t)`` [rad] (eq 34).

    Parameters
    ----------
    t : float
        Time since the funnel started [s].
    rho0 : float
        ``ρ(0)`` [rad].
    rho_inf : float
        ``lim ρ(t)`` as ``t → ∞`` [rad].
    phi : float
        Convergence rate ``φ`` [1/s].

    Returns
    -------
    float
        ``(ρ0 − ρ∞)·e^(−φt) + ρ∞``.
    """
    return (rho0 - rho_inf) * math.exp(-phi * t) + rho_inf


def rho_dot(t: float, rho0: float, rho_inf: float, phi: float) -> float:
    """Time derivative ``ρ'(t) = −φ·(ρ0 − ρ∞)·e^(−φt)`` [rad/s] of eq 34."""
    return -phi * (rho0 - rho_inf) * math.exp(-phi * t)


def performance(t: float, rho0: float, rho_inf: float, phi: float) -> tuple[float, float]:
    """``(ρ(t), ρ'(t))`` of eq 34 with a single exponential.

    Parameters
    ----------
    t, rho0, rho_inf, phi : float
        As in :func:`rho`.

    Returns
    -------
    tuple of float
        ``ρ`` [rad] and ``ρ'`` [rad/s].
    """
    decay = (rho0 - rho_inf) * math.exp(-phi * t)
    return decay + rho_inf, -phi * decay


def transform(lam: float, v_lower: float, v_upper: float) -> float:
    """Transformed error ``z1 = ½·ln((λ + v̲)/(v̄ − λ))`` (eq 39).

    Parameters
    ----------
    lam : float
        Normalised error ``λ = ε1/ρ``, strictly inside ``(−v̲, v̄)``.
    v_lower, v_upper : float
        Funnel bounds ``v̲ > 0`` and ``v̄ > 0`` (eq 36).

    Returns
    -------
    float
        ``z1`` (dimensionless).
    """
    return 0.5 * math.log((lam + v_lower) / (v_upper - lam))


def inverse_transform(z1: float, v_lower: float, v_upper: float) -> float:
    """``λ = S(z1) = (v̄·e^z1 − v̲·e^−z1)/(e^z1 + e^−z1)`` (eqs 37-38).

    Evaluated as ``(v̄ − v̲)/2 + (v̄ + v̲)/2·tanh(z1)``, the same function without overflow
    for large ``|z1|``. ``ε1 = ρ·S(z1)`` (eq 37).
    """
    return 0.5 * (v_upper - v_lower) + 0.5 * (v_upper + v_lower) * math.tanh(z1)


def zeta(lam: float, rho_value: float, v_lower: float, v_upper: float) -> float:
    """``ζ = ∂z1/∂ε1 = (1/(2ρ))·(1/(v̄ − λ) + 1/(λ + v̲))`` [1/rad] (eq 41).

    Parameters
    ----------
    lam : float
        Normalised error ``λ``, strictly inside ``(−v̲, v̄)``.
    rho_value : float
        ``ρ(t)`` [rad].
    v_lower, v_upper : float
        Funnel bounds.
    """
    return (0.5 / rho_value) * (1.0 / (v_upper - lam) + 1.0 / (lam + v_lower))


def funnel_bounds(v_lower: float, v_upper: float, margin: float) -> tuple[float, float]:
    """Saturation interval ``[−v̲ + m·w, v̄ − m·w]`` of λ, ``w = v̲ + v̄``.

    Parameters
    ----------
    v_lower, v_upper : float
        Funnel bounds.
    margin : float
        ``m``, a fraction of the funnel width, ``0 < m < 0.5``.
    """
    inset = margin * (v_lower + v_upper)
    return -v_lower + inset, v_upper - inset


def saturate_lambda(lam: float, low: float, high: float) -> tuple[float, bool]:
    """Clip λ into ``[low, high]`` (from :func:`funnel_bounds`).

    Returns
    -------
    tuple
        The saturated λ and whether it was outside (a funnel violation, docs/spec.md §4). A NaN
        λ is reported as a violation and returned as 0 (the caller should not pass NaN).
    """
    if lam > high:
        return high, True
    if lam < low:
        return low, True
    if lam != lam:  # NaN
        return 0.0, True
    return lam, False
