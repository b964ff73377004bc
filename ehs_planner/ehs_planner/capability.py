# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Planner bounds derived from what the plant can do (docs/spec.md §1, §3).

The paper's planner bounds (±30 rad/s, ±40 rad/s²) are five times the speed the actuator of
Table 1 can reach: a planner asked to move faster than the plant drives the controller out of
its funnel (docs/spec.md §3). :func:`capability_bounds` gives bounds the plant can follow instead;
``config/planner.yaml`` selects them with ``bounds: capability``.

Derivation (nominal model, eqs 1-4, SI units). In physical variables the mechanics (eq 1) read
``J·θ'' = Dm·P_L − B·θ' − Af·S_f(θ') + J·d1``, with ``|S_f| ≤ 1``. Moving in the positive
direction at speed ``v ≥ 0`` against a disturbance of peak ``d̄1`` (worst case, ``J·d1 = −J·d̄1``)
and full Coulomb friction (``S_f = 1``, conservative), the acceleration available is

    a_avail(v) = (Dm·P_max(v) − B·v − Af)/J − d̄1                                      (C1)

where ``P_max(v)`` is the largest load pressure the valve can hold at speed ``v``:

- pressure limit (Assumption 1, ``|P_L| < Ps``): ``P_max = Ps``;
- flow limit, only if the valve saturates at ``u_max`` [V]: in steady flow (eqs 2-3 with
  ``P_L' = 0``) ``kt·u_max·sqrt(Ps − P_L) = Dm·v + Ct·P_L``. Squaring gives
  ``Ct²·P² + (2·Ct·Dm·v + k²)·P + (Dm²·v² − k²·Ps) = 0`` with ``k = kt·u_max``, whose
  admissible root, written without cancellation (``Ct²`` is 1e-24), is

      P_flow(v) = 2·(k²·Ps − Dm²·v²) / (b + sqrt(b² − 4·Ct²·(Dm²·v² − k²·Ps))),
      b = 2·Ct·Dm·v + k²;                                                             (C2)

  ``P_max(v) = min(Ps, P_flow(v))``.

``a_avail`` decreases with ``v``; the top speed ``v_top`` is its root. With the pressure limit
alone it is closed-form,

    v_top = (Dm·Ps − Af − J·d̄1)/B                                                     (C3)

≈ 6.33 rad/s without disturbance and ≈ 5.22 rad/s against d̄1 = 500 rad/s² (docs/spec.md §1); with
``u_max`` it is found by bisection. The peak acceleration, at standstill, is

    a_peak = a_avail(0) = Dm·Ps/J − Af/J − d̄1                                          (C4)

≈ 2850 rad/s² (2350 rad/s² against d̄1 = 500). Both peaks cannot be had at once: the planner's
trapezoid reaches ``v_max`` while still accelerating at ``a_max``, so the corner
``(v_max, a_max)`` itself must be feasible. With a safety ``margin`` ∈ (0, 1):

    v_max = margin·v_top,     a_max = margin·a_avail(v_max)                            (C5)

e.g. 5.07 rad/s and 456 rad/s² for Table 1 (4.18 rad/s and 376 rad/s² against
d̄1 = 500 rad/s²). The actuator is symmetric and the disturbance changes sign, so the bounds are
symmetric, ``v_min = −v_max``, ``a_min = −a_max``; braking is helped by friction, which
makes them conservative on deceleration. Not covered: the pressure build-up transient
(``Vt/(4βe)·P_L'``, time constant well under 1 ms here), parameter deviations of the true plant
(lower ``margin`` for those) and the controller's own bandwidth.

Tracking limit (``a_limit``). The planner has no jerk bound: each change of its acceleration is a
step, which the closed loop follows with a lag, and the error of that lag grows with the size of
the step. Eq C5's ``a_max`` (376 rad/s² against d̄1 = 500) is what the *plant* can do, not what
the loop tracks inside the paper's final funnel ``ρ∞ = 2 mrad``: with the paper's gains the error
at the start of a move was 0.43, 0.72 and 1.4 mrad at 40, 80 and 120 rad/s² and left the funnel
at 160 rad/s² (docs/robustness.md). ``a_limit`` caps the derived ``a_max`` (``a_max =
min(margin·a_avail(v_max), a_limit)``); ``config/planner.yaml`` sets the paper's 40 rad/s².
"""

from __future__ import annotations

import math
from typing import NamedTuple

from ehs_runtime.errors import ParameterError
from ehs_runtime.model import ModelParams
from ehs_runtime.params import as_finite

__all__ = ['PlantCapability', 'available_acceleration', 'capability_bounds', 'plant_capability']


class PlantCapability(NamedTuple):
    """Kinematic limits of the nominal plant (module docstring, eqs C1-C4)."""

    top_speed: float
    """Root ``v_top`` of ``a_avail(v) = 0`` [rad/s] (eq C3 without a valve limit)."""
    peak_acceleration: float
    """``a_avail(0)`` [rad/s²] (eq C4)."""
    pressure_top_speed: float
    """``(Dm·Ps − Af − J·d̄1)/B`` [rad/s], the pressure limit alone (eq C3)."""


def _check_inputs(model: ModelParams, d1_peak: float, u_max: float | None) -> None:
    if not isinstance(model, ModelParams):
        raise ParameterError(f'model must be a ModelParams, got {type(model).__name__}')
    if as_finite('d1_peak', d1_peak) < 0.0:
        raise ParameterError(f'd1_peak must be >= 0 rad/s^2 (a peak magnitude), got {d1_peak!r}')
    if u_max is not None and as_finite('u_max', u_max) <= 0.0:
        raise ParameterError(f'u_max must be > 0 V, got {u_max!r}')


def _max_load_pressure(v: float, model: ModelParams, u_max: float | None) -> float:
    """``P_max(v) = min(Ps, P_flow(v))`` [Pa] (eq C2)."""
    if u_max is None:
        return model.Ps
    k2 = (model.kt * u_max) ** 2
    dv2 = (model.Dm * v) ** 2
    b = 2.0 * model.Ct * model.Dm * v + k2
    disc = b * b - 4.0 * model.Ct**2 * (dv2 - k2 * model.Ps)
    p_flow = 2.0 * (k2 * model.Ps - dv2) / (b + math.sqrt(max(disc, 0.0)))
    return min(model.Ps, p_flow)


def available_acceleration(
    v: float, model: ModelParams, d1_peak: float = 0.0, u_max: float | None = None
) -> float:
    """Acceleration the plant can still produce at speed ``v ≥ 0`` (eq C1) [rad/s²].

    Parameters
    ----------
    v : float
        Speed [rad/s] (the bound is symmetric; ``|v|`` is used).
    model : ModelParams
        Nominal model (Table 1).
    d1_peak : float
        Peak magnitude of the mechanical disturbance ``d1`` acting against the motion
        [rad/s²] (500 in the paper's scenarios, eq 60).
    u_max : float or None
        Valve input saturation [V]; ``None`` for the unsaturated valve of the paper.

    Returns
    -------
    float
        ``(Dm·P_max(v) − B·v − Af)/J − d1_peak``; negative beyond the top speed.
    """
    _check_inputs(model, d1_peak, u_max)
    v = abs(as_finite('v', v))
    return (model.Dm * _max_load_pressure(v, model, u_max) - model.B * v - model.Af) / (
        model.J
    ) - d1_peak


def plant_capability(
    model: ModelParams, d1_peak: float = 0.0, u_max: float | None = None
) -> PlantCapability:
    """Top speed and peak acceleration of the plant (eqs C1-C4).

    Parameters
    ----------
    model, d1_peak, u_max
        As in :func:`available_acceleration`.

    Returns
    -------
    PlantCapability

    Raises
    ------
    ParameterError
        If the plant cannot even hold still against ``d1_peak`` and friction.
    """
    peak = available_acceleration(0.0, model, d1_peak, u_max)
    if peak <= 0.0:
        raise ParameterError(
            f'the plant cannot accelerate against d1_peak = {d1_peak} rad/s^2 and Coulomb '
            f'friction (a_avail(0) = {peak:.6g} rad/s^2)'
        )
    v_pressure = (model.Dm * model.Ps - model.Af - model.J * d1_peak) / model.B
    if u_max is None:
        return PlantCapability(v_pressure, peak, v_pressure)
    lo, hi = 0.0, v_pressure
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if available_acceleration(mid, model, d1_peak, u_max) > 0.0:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-12 * hi:
            break
    return PlantCapability(lo, peak, v_pressure)


def capability_bounds(
    model: ModelParams,
    d1_peak: float = 0.0,
    margin: float = 0.8,
    *,
    u_max: float | None = None,
    a_limit: float | None = None,
) -> dict[str, float]:
    """Planner bounds the plant can follow (eq C5), for ``PlannerParams``.

    Parameters
    ----------
    model : ModelParams
        Nominal model (Table 1).
    d1_peak : float
        Peak magnitude of the mechanical disturbance to reserve [rad/s²] (0: none; 500 for
        the paper's eq 60).
    margin : float
        Fraction ``∈ (0, 1)`` of the top speed, and of the acceleration left at that speed,
        that the planner may use.
    u_max : float or None
        Valve saturation [V] (``None``: unsaturated, as in the paper).
    a_limit : float or None
        Cap of the derived acceleration bound [rad/s²] (``None``: no cap): the closed loop's
        tracking limit, see the module docstring.

    Returns
    -------
    dict
        ``{'v_max', 'v_min', 'a_max', 'a_min'}`` [rad/s, rad/s²], to pass to
        ``PlannerParams(**bounds)`` or ``dataclasses.replace(params, **bounds)``.

    Examples
    --------
    >>> from ehs_runtime.config import load_model
    >>> b = capability_bounds(load_model(), d1_peak=500.0)
    >>> round(b['v_max'], 3), round(b['a_max'], 1)
    (4.178, 376.0)
    """
    margin = as_finite('margin', margin)
    if not 0.0 < margin < 1.0:
        raise ParameterError(
            f'margin must lie in (0, 1), got {margin!r} (at 1 no acceleration is left at v_max)'
        )
    if a_limit is not None and not as_finite('a_limit', a_limit) > 0.0:
        raise ParameterError(f'a_limit must be > 0 rad/s^2 (or null for none), got {a_limit!r}')
    cap = plant_capability(model, d1_peak, u_max)
    v_max = margin * cap.top_speed
    a_max = margin * available_acceleration(v_max, model, d1_peak, u_max)
    if a_limit is not None:
        a_max = min(a_max, float(a_limit))
    if not (v_max > 0.0 and a_max > 0.0):
        raise ParameterError(
            f'no feasible planner bounds (v_max = {v_max:.6g}, a_max = {a_max:.6g})'
        )
    return {'v_max': v_max, 'v_min': -v_max, 'a_max': a_max, 'a_min': -a_max}
