# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Compiled command-filtered backstepping controller of the batch engine (eqs 34-58).

The same arithmetic as :class:`ehs_controller.controller.BacksteppingController` (paper
section 3.3, docs/spec.md §4), as numba kernels on a flat parameter vector and a flat state, so
that a batch of runs can be stepped without Python objects. Every expression keeps the scalar
core's operation order, and the kernels give the scalar core's floats bit for bit:

- PPC (eqs 34-45): ``ρ``, ``ρ'`` (eq 34), ``λ = ε1/ρ`` saturated inside the funnel (eq 36)
  with each saturation counted, ``z1 = ½·ln((λ + v̲)/(v̄ − λ))`` (eq 39),
  ``ζ = (1/(2ρ))·(1/(v̄ − λ) + 1/(λ + v̲))`` (eq 41), ``α1 = ẋ1d + λ·ρ' − k1·z1/ζ`` (eq 45);
  without PPC ``s1 = ε1``, ``ζ = 1``, ``α1 = ẋ1d − k1·ε1`` and the funnel is only monitored.
  Policy ``'restart'`` restarts ``ρ`` when ``λ`` passes the restart thresholds.
- ``α2 = −f2(x̂2) − d̂1 + x2c' − ζ·(s1 − ξ1) − k2·(x̂2 − x2c)`` (eqs 42, 51),
  ``u = N/g3(x3, sgn N)`` with ``N = −f3 − d̂2 + x3c' − (x̂2 − x2c − ξ2) − k3·(x3 − x3c)``
  (eqs 53, 58), clipped to ``±u_limit``.
- Filters and compensators (eqs 43, 47, ``ξ3 ≡ 0``) advance over ``[t_(k−1), t_k]`` by the
  exact transition of :mod:`ehs_controller.discretisation`; the first sample after a reset
  sets ``ξ = 0``, ``x2c = α1``, ``x3c = α2``.
- Safety: non-finite inputs (their sum) or ``dt ≤ 0`` return 0.0, count ``invalid_inputs``
  and leave the state alone; a non-finite result returns 0.0 and counts
  ``nonfinite_outputs`` (the funnel counters and a restart of that sample stay, as in the
  scalar core).

Usage::

    p = pack_controller(ctrl, dt)        # ctrl: a constructed BacksteppingController
    s = np.empty(STATE_SIZE)
    controller_reset(p, s)
    u = controller_step(p, s, t, x1d, x1d_dot, x1, x2_hat, x3, d1_hat, d2_hat, dt)
    controller_request_restart(p, s)     # optional: request_funnel_restart (not offline)

The transition coefficients are computed once in Python for the period given to
:func:`pack_controller` (:func:`ehs_controller.discretisation.compensator_coefficients`). The
engine runs each batch at one fixed period and always passes that ``dt`` to
:func:`controller_step`; a different ``dt`` is only checked (``> 0``, finite), never used to
recompute them (the scalar core would recompute them).

Not reproduced: where the scalar core raises (``ZeroDivisionError`` when a restart from
``|ε1|`` near the largest double makes ``ζ`` underflow to 0; ``math.log`` of 0 for a
``lambda_margin`` below the resolution of ``v̲ + v̄``), the kernels compute IEEE inf/NaN
(``error_model='numpy'``), return 0.0 and count ``nonfinite_outputs``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ehs_controller.controller import BacksteppingController
from ehs_controller.discretisation import compensator_coefficients

__all__ = [
    'PARAM_SIZE',
    'STATE_SIZE',
    'S_FUNNEL_RESTARTS',
    'S_FUNNEL_VIOLATIONS',
    'S_G3_CLAMPS',
    'S_INVALID_INPUTS',
    'S_MAX_FUNNEL_RATIO',
    'S_NONFINITE_OUTPUTS',
    'S_OUTPUT_CLAMPS',
    'S_STEPS',
    'controller_request_restart',
    'controller_reset',
    'controller_step',
    'pack_controller',
]

# Parameter vector: ControllerParams and the controller's derived values.
P_K1 = 0
P_K2 = 1
P_K3 = 2
P_INV_TF = 3  # 1/Tf (ctrl._inv_tf)
P_PPC = 4  # 1.0: prescribed performance, 0.0: the baselines
P_RESTART = 5  # 1.0: PPC with policy 'restart' (ctrl._restart)
P_RHO0 = 6
P_RHO_INF = 7
P_PHI = 8
P_V_LOWER = 9
P_V_UPPER = 10
P_LAM_LOW = 11  # saturation interval of λ (ctrl._lam_low, ctrl._lam_high)
P_LAM_HIGH = 12
P_RESTART_LOW = 13  # restart thresholds of λ (ctrl._restart_low, ctrl._restart_high)
P_RESTART_HIGH = 14
P_RESTART_FILL = 15
P_U_LIMIT = 16
# Nominal model terms of f2, f3, g3 (ModelParams' derived coefficients).
P_B_OVER_J = 17
P_AF_OVER_J = 18
P_FRICTION_GAIN = 19
P_F3_X2 = 20
P_F3_X3 = 21
P_G3_GAIN = 22
P_X3_PER_PA = 23
P_PS = 24
P_SQRT_FLOOR = 25
# Exact transition coefficients over the packed period (CompensatorCoefficients).
P_DT = 26
P_FILTER_DECAY = 27
P_XI1_DECAY = 28
P_XI2_DECAY = 29
P_XI1_FROM_XI2 = 30
P_XI1_FROM_W1 = 31
P_XI1_FROM_W2 = 32
P_XI2_FROM_W2 = 33
PARAM_SIZE = 34

# State: what the scalar core keeps between samples.
S_STARTED = 0  # 1.0 once a sample produced a command after reset
S_T_ORIGIN = 1  # time origin of ρ (first sample or last restart) [s]
S_RHO_START = 2  # ρ at the origin (ρ0, or the restart value) [rad]
S_RESTART_REQUESTED = 3  # 1.0: restart at the next step (request_funnel_restart)
S_X2C = 4
S_X3C = 5
S_XI1 = 6
S_XI2 = 7
S_ALPHA1 = 8  # α1, α2, ζ of the last sample, held over the next interval
S_ALPHA2 = 9
S_ZETA_HELD = 10
# Counters (ControllerDiagnostics), as floats.
S_STEPS = 11
S_FUNNEL_VIOLATIONS = 12
S_FUNNEL_RESTARTS = 13
S_INVALID_INPUTS = 14
S_NONFINITE_OUTPUTS = 15
S_G3_CLAMPS = 16
S_OUTPUT_CLAMPS = 17
S_MAX_FUNNEL_RATIO = 18
# Last values (ControllerDiagnostics).
S_EPSILON1 = 19
S_RHO = 20
S_RHO_DOT = 21
S_LAMBDA = 22
S_Z1 = 23
S_ZETA = 24
S_U = 25
STATE_SIZE = 26

_jit = numba.njit(cache=True, error_model='numpy')


def pack_controller(ctrl: BacksteppingController, dt: float) -> np.ndarray:
    """The parameter vector (``P_...`` entries) of a constructed controller at period ``dt``.

    Parameters
    ----------
    ctrl : BacksteppingController
        The scalar controller; its parameters, nominal model, funnel and restart bounds and
        ``1/Tf`` are copied as it computed them.
    dt : float
        The run's fixed period [s], for the transition coefficients.

    Raises
    ------
    ParameterError
        If ``dt`` is not finite and > 0.
    """
    p = ctrl.params
    m = ctrl.model
    c = compensator_coefficients(p.k1, p.k2, p.Tf, dt)
    values = {
        P_K1: p.k1,
        P_K2: p.k2,
        P_K3: p.k3,
        P_INV_TF: ctrl._inv_tf,
        P_PPC: 1.0 if p.ppc else 0.0,
        P_RESTART: 1.0 if ctrl._restart else 0.0,
        P_RHO0: p.rho0,
        P_RHO_INF: p.rho_inf,
        P_PHI: p.phi,
        P_V_LOWER: p.v_lower,
        P_V_UPPER: p.v_upper,
        P_LAM_LOW: ctrl._lam_low,
        P_LAM_HIGH: ctrl._lam_high,
        P_RESTART_LOW: ctrl._restart_low,
        P_RESTART_HIGH: ctrl._restart_high,
        P_RESTART_FILL: p.restart_fill,
        P_U_LIMIT: p.u_limit,
        P_B_OVER_J: m.b_over_j,
        P_AF_OVER_J: m.af_over_j,
        P_FRICTION_GAIN: m.friction_gain,
        P_F3_X2: m.f3_x2,
        P_F3_X3: m.f3_x3,
        P_G3_GAIN: m.g3_gain,
        P_X3_PER_PA: m.x3_per_pa,
        P_PS: m.Ps,
        P_SQRT_FLOOR: m.sqrt_floor,
        P_DT: c.dt,
        P_FILTER_DECAY: c.filter_decay,
        P_XI1_DECAY: c.xi1_decay,
        P_XI2_DECAY: c.xi2_decay,
        P_XI1_FROM_XI2: c.xi1_from_xi2,
        P_XI1_FROM_W1: c.xi1_from_w1,
        P_XI1_FROM_W2: c.xi1_from_w2,
        P_XI2_FROM_W2: c.xi2_from_w2,
    }
    packed = np.empty(PARAM_SIZE)
    for index, value in values.items():
        packed[index] = float(value)
    return packed


@_jit
def controller_reset(p: np.ndarray, s: np.ndarray) -> None:
    """The state after :meth:`BacksteppingController.reset`: next step is sample 0, ρ = ρ0."""
    s[:] = 0.0
    s[S_RHO_START] = p[P_RHO0]
    s[S_ZETA_HELD] = 1.0
    s[S_RHO] = p[P_RHO0]
    s[S_ZETA] = 1.0


@_jit
def controller_request_restart(p: np.ndarray, s: np.ndarray) -> bool:
    """:meth:`BacksteppingController.request_funnel_restart`: under policy ``'restart'`` ρ
    restarts at the next step; whether the request has an effect."""
    if p[P_RESTART] != 0.0:
        s[S_RESTART_REQUESTED] = 1.0
        return True
    return False


@_jit
def _restart_funnel(
    p: np.ndarray, s: np.ndarray, t: float, e1: float
) -> tuple[float, float, float]:
    """Restart ρ at ``t`` so that ``ε1`` fills ``restart_fill`` of the funnel: ``(ρ, ρ', λ)``."""
    side = p[P_V_UPPER] if e1 >= 0.0 else p[P_V_LOWER]
    # max(ρ0, |ε1|/(restart_fill·v)) as Python's max picks: the first unless the second is greater.
    rho_start = p[P_RHO0]
    candidate = abs(e1) / (p[P_RESTART_FILL] * side)
    if candidate > rho_start:
        rho_start = candidate
    s[S_T_ORIGIN] = t
    s[S_RHO_START] = rho_start
    s[S_RESTART_REQUESTED] = 0.0
    s[S_FUNNEL_RESTARTS] += 1.0
    return rho_start, -p[P_PHI] * (rho_start - p[P_RHO_INF]), e1 / rho_start


@_jit
def _funnel(p: np.ndarray, s: np.ndarray, t: float, e1: float) -> tuple[float, float, float]:
    """``(ρ, ρ', λ)`` at ``t`` (eq 34, a restart included), the ratio and violation counted,
    λ saturated under PPC (eq 36)."""
    tau = t - s[S_T_ORIGIN]
    if tau < 0.0:
        tau = 0.0
    rho_inf = p[P_RHO_INF]
    decay = (s[S_RHO_START] - rho_inf) * math.exp(-p[P_PHI] * tau)
    rho = decay + rho_inf
    rho_dot = -p[P_PHI] * decay
    lam = e1 / rho
    low = p[P_LAM_LOW]
    high = p[P_LAM_HIGH]
    if p[P_RESTART] != 0.0 and (
        s[S_RESTART_REQUESTED] != 0.0 or lam > p[P_RESTART_HIGH] or lam < p[P_RESTART_LOW]
    ):
        rho, rho_dot, lam = _restart_funnel(p, s, t, e1)
    ratio = lam / p[P_V_UPPER] if lam >= 0.0 else -lam / p[P_V_LOWER]
    if ratio > s[S_MAX_FUNNEL_RATIO]:
        s[S_MAX_FUNNEL_RATIO] = ratio
    if lam > high or lam < low:
        s[S_FUNNEL_VIOLATIONS] += 1.0
        if p[P_PPC] != 0.0:
            lam = high if lam > high else low
    return rho, rho_dot, lam


@_jit
def _advance(p: np.ndarray, s: np.ndarray) -> tuple[float, float, float, float]:
    """``(ξ1, ξ2, x2c, x3c)`` advanced over the packed period, α1, α2, ζ of the last sample
    held (eqs 43, 47, the command filters; ehs_controller.discretisation)."""
    held_alpha1 = s[S_ALPHA1]
    held_alpha2 = s[S_ALPHA2]
    w1 = s[S_X2C] - held_alpha1
    w2 = s[S_X3C] - held_alpha2
    xi2_prev = s[S_XI2]
    xi1 = p[P_XI1_DECAY] * s[S_XI1] + s[S_ZETA_HELD] * (
        p[P_XI1_FROM_XI2] * xi2_prev + p[P_XI1_FROM_W1] * w1 + p[P_XI1_FROM_W2] * w2
    )
    xi2 = p[P_XI2_DECAY] * xi2_prev + p[P_XI2_FROM_W2] * w2
    decay_f = p[P_FILTER_DECAY]
    return xi1, xi2, held_alpha1 + decay_f * w1, held_alpha2 + decay_f * w2


@_jit
def _g3_clamped(p: np.ndarray, x3: float, u: float) -> tuple[float, bool]:
    """``g3(x3, sgn u)`` (eq 4) and whether its root argument hit the floor."""
    load = x3 / p[P_X3_PER_PA]
    arg = p[P_PS] - load if u >= 0.0 else p[P_PS] + load
    if arg < p[P_SQRT_FLOOR]:
        return p[P_G3_GAIN] * math.sqrt(p[P_SQRT_FLOOR]), True
    return p[P_G3_GAIN] * math.sqrt(arg), False


@_jit
def controller_step(
    p: np.ndarray,
    s: np.ndarray,
    t: float,
    x1d: float,
    x1d_dot: float,
    x1: float,
    x2_hat: float,
    x3: float,
    d1_hat: float,
    d2_hat: float,
    dt: float,
) -> float:
    """:meth:`BacksteppingController.step`: advance ``s`` over the packed period, return ``u``
    [V] (eq 58), always finite; ``dt`` is only checked (the coefficients are the packed ones)."""
    if not (
        math.isfinite(t + x1d + x1d_dot + x1 + x2_hat + x3 + d1_hat + d2_hat + dt) and dt > 0.0
    ):
        s[S_INVALID_INPUTS] += 1.0
        s[S_U] = 0.0
        return 0.0
    started = s[S_STARTED] != 0.0
    if not started:
        s[S_T_ORIGIN] = t
    e1 = x1 - x1d
    rho, rho_dot, lam = _funnel(p, s, t, e1)
    k1 = p[P_K1]
    if p[P_PPC] != 0.0:
        vl = p[P_V_LOWER]
        vu = p[P_V_UPPER]
        z1 = 0.5 * math.log((lam + vl) / (vu - lam))  # eq 39
        zeta = (0.5 / rho) * (1.0 / (vu - lam) + 1.0 / (lam + vl))  # eq 41
        s1 = z1
        alpha1 = x1d_dot + lam * rho_dot - k1 * z1 / zeta  # eq 45
    else:
        z1 = e1
        zeta = 1.0
        s1 = e1
        alpha1 = x1d_dot - k1 * e1
    if started:
        xi1, xi2, x2c, x3c_advanced = _advance(p, s)
    else:  # sample 0: ξ = 0, x2c = α1, x3c = α2
        xi1 = xi2 = 0.0
        x2c = alpha1
        x3c_advanced = 0.0
    inv_tf = p[P_INV_TF]
    x2c_dot = (alpha1 - x2c) * inv_tf
    e2 = x2_hat - x2c
    f2 = -p[P_B_OVER_J] * x2_hat - p[P_AF_OVER_J] * math.tanh(p[P_FRICTION_GAIN] * x2_hat)
    alpha2 = -f2 - d1_hat + x2c_dot - zeta * (s1 - xi1) - p[P_K2] * e2  # eq 51
    x3c = x3c_advanced if started else alpha2
    x3c_dot = (alpha2 - x3c) * inv_tf
    f3 = -p[P_F3_X2] * x2_hat - p[P_F3_X3] * x3
    n = -f3 - d2_hat + x3c_dot - (e2 - xi2) - p[P_K3] * (x3 - x3c)  # eq 58, numerator
    g, clamped = _g3_clamped(p, x3, n)
    u = n / g
    limit = p[P_U_LIMIT]
    clipped = False
    if u > limit:
        u = limit
        clipped = True
    elif u < -limit:
        u = -limit
        clipped = True
    if not math.isfinite(u + xi1 + xi2 + x2c + x3c + alpha1 + alpha2 + zeta + z1):
        s[S_NONFINITE_OUTPUTS] += 1.0
        s[S_U] = 0.0
        return 0.0
    s[S_STARTED] = 1.0
    s[S_XI1] = xi1
    s[S_XI2] = xi2
    s[S_X2C] = x2c
    s[S_X3C] = x3c
    s[S_ALPHA1] = alpha1
    s[S_ALPHA2] = alpha2
    s[S_ZETA_HELD] = zeta
    s[S_EPSILON1] = e1
    s[S_RHO] = rho
    s[S_RHO_DOT] = rho_dot
    s[S_LAMBDA] = lam
    s[S_STEPS] += 1.0
    if clamped:
        s[S_G3_CLAMPS] += 1.0
    if clipped:
        s[S_OUTPUT_CLAMPS] += 1.0
    s[S_Z1] = z1
    s[S_ZETA] = zeta
    s[S_U] = u
    return u
