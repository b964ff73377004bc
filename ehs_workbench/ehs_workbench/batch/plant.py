# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The simulated actuator of :mod:`ehs_plant.simulator`, compiled for the batch engine.

The same arithmetic as :class:`~ehs_plant.simulator.PlantSimulator` in the same order, so a
run of :func:`plant_step` is the scalar plant's bit for bit (``test_batch_plant.py``):

- eq 4 (eqs 1-3 substituted) integrated by RK4 in ``substeps`` steps per period under the held
  command, with the stiffness guard that splits a sub-step whose ``h·λ`` exceeds 0.5 (at most
  256 pieces), the eq-60 disturbances evaluated at every stage;
- the valve: a non-finite request applied as 0 V (counted), saturation at ``valve_limit``
  (counted), the true valve's null offset;
- the sensors: the encoder's quantum (round half to even, as Python's ``round``) and the
  chamber pressures of the load pressure (``docs/spec.md §1``).

:func:`plant_step_lanes` steps many runs at once, most sub-steps as one vectorised loop over
them. Its friction ``tanh`` is :func:`ehs_workbench.batch.vmath.tanh` (within 2 ulp of
libm's) in every sub-step the stiffness guard leaves whole (libm's in the pieces of a split
one), on every path, so a run's bits do not depend on the runs beside it; they are the scalar
plant's within a few ulp per step, no longer to the bit.

Not compiled (:func:`pack_plant` raises :class:`NotImplementedError`, and the engine runs such
a draw on the scalar engine): seeded pressure noise (CPython's ``random.gauss``) and the
spool's second-order response (``true_model.valve_bandwidth``).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numba import njit

from ehs_plant.simulator import PlantSimulator
from ehs_workbench.batch import vmath

__all__ = [
    'PARAM_SIZE',
    'STATE_SIZE',
    'S_CLAMPS',
    'S_REJECTED',
    'S_SATURATIONS',
    'S_T',
    'S_X1',
    'S_X2',
    'S_X3',
    'pack_plant',
    'plant_measure',
    'plant_reset',
    'plant_step',
]

# Parameter vector.
P_BJ, P_AFJ, P_FG = 0, 1, 2  # B/J, Af/J, friction gain (ModelParams.friction_terms)
P_C2, P_C3, P_G3, P_INV_C, P_PS, P_FLOOR = 3, 4, 5, 6, 7, 8  # ModelParams.pressure_terms
P_X3_PER_PA = 9
P_DIST_ON, P_A1, P_W1, P_A2, P_W2 = 10, 11, 12, 13, 14  # eq 60
P_SUBSTEPS, P_LIMIT, P_RESOLUTION, P_NULL = 15, 16, 17, 18
PARAM_SIZE = 19

# State vector: x, the plant's time (accumulated as the scalar plant does) and counters.
S_X1, S_X2, S_X3, S_T, S_CLAMPS, S_SATURATIONS, S_REJECTED = 0, 1, 2, 3, 4, 5, 6
STATE_SIZE = 7

#: ehs_plant.simulator's stiffness guard (its _STIFF_LIMIT, _MAX_SPLIT).
_STIFF_LIMIT = 0.5
_MAX_SPLIT = 256


def pack_plant(plant: PlantSimulator) -> np.ndarray:
    """The parameter vector of a constructed scalar plant.

    Raises
    ------
    NotImplementedError
        For pressure noise or spool dynamics (the scalar engine runs those).
    """
    cfg = plant.config
    if cfg.pressure_noise_std > 0.0:
        raise NotImplementedError('pressure noise (plant.pressure_noise_std > 0)')
    if plant.valve.bandwidth > 0.0:
        raise NotImplementedError('spool dynamics (true_model.valve_bandwidth > 0)')
    p, d = plant.params, plant.disturbance
    out = np.empty(PARAM_SIZE)
    out[P_BJ : P_FG + 1] = p.friction_terms
    out[P_C2 : P_FLOOR + 1] = p.pressure_terms
    out[P_X3_PER_PA] = p.x3_per_pa
    out[P_DIST_ON] = 1.0 if d.enabled else 0.0
    out[P_A1 : P_W2 + 1] = (d.d1_amplitude, d.d1_frequency, d.d2_amplitude, d.d2_frequency)
    out[P_SUBSTEPS] = cfg.substeps
    out[P_LIMIT] = cfg.valve_limit
    out[P_RESOLUTION] = cfg.encoder_resolution
    out[P_NULL] = plant.valve.null_offset
    return out


@njit(cache=True)
def plant_reset(s: np.ndarray) -> None:  # pragma: no cover - compiled
    """At rest at 0, time 0, counters 0 (``PlantSimulator.reset()``)."""
    s[:] = 0.0


@njit(cache=True, error_model='numpy')
def plant_measure(p: np.ndarray, s: np.ndarray) -> tuple[float, float, float]:  # pragma: no cover
    """``(θ, p_a, p_b)``: the quantised encoder and the chamber pressures."""
    theta = s[S_X1]
    res = p[P_RESOLUTION]
    if res > 0.0 and math.isfinite(theta):
        theta = np.rint(theta / res) * res  # half to even, as round(); no int64 on the way
    load = s[S_X3] / p[P_X3_PER_PA]
    ps = p[P_PS]
    return theta, 0.5 * (ps + load), 0.5 * (ps - load)


@njit(cache=True, error_model='numpy')
def _applied(p: np.ndarray, s: np.ndarray, u: float) -> float:  # pragma: no cover - compiled
    """``PlantSimulator.applied_command``: non-finite → 0 V, saturation, both counted."""
    if not math.isfinite(u):
        s[S_REJECTED] += 1.0
        return 0.0
    limit = p[P_LIMIT]
    if u > limit:
        s[S_SATURATIONS] += 1.0
        return limit
    if u < -limit:
        s[S_SATURATIONS] += 1.0
        return -limit
    return u


@njit(cache=True, inline='always')
def _libm_tanh(x: float) -> float:  # pragma: no cover - compiled
    return math.tanh(x)


@njit(cache=True, error_model='numpy')
def plant_step(p: np.ndarray, s: np.ndarray, u: float, dt: float) -> float:  # pragma: no cover
    """Integrate ``[t, t + dt]`` holding the command; returns the applied command [V].

    ``_integrate_held`` of :mod:`ehs_plant.simulator`, statement for statement, libm's
    ``tanh`` included (:func:`_lane_substep` is its loop body; one sine serves both
    disturbances when their frequencies are equal, as in the paper's eq 60).
    """
    return _plant_step(p, s, u, dt, _libm_tanh)


@njit(cache=True, inline='always', error_model='numpy')
def _plant_step(
    p: np.ndarray, s: np.ndarray, u: float, dt: float, tanh: Callable[[float], float]
) -> float:  # pragma: no cover - compiled
    """:func:`plant_step` with the given ``tanh``."""
    u_applied = _applied(p, s, u)
    n = int(p[P_SUBSTEPS])
    h_nominal = dt / n
    t0 = s[S_T]
    for i in range(n):
        _lane_substep(p, s, u_applied, t0 + i * h_nominal, h_nominal, False, 0.0, 0.0, 0.0, tanh)
    s[S_T] = t0 + dt
    return u_applied


@njit(cache=True)
def _common_disturbance(p: np.ndarray, active: np.ndarray) -> int:  # pragma: no cover
    """``1`` when every active lane (column of ``p``) has its disturbance on with ``w1 == w2``
    and the same ``w1`` (one sine per time then serves them all, to the bit), ``0`` when every
    active lane has it off, ``-1`` otherwise."""
    w = math.nan
    on = off = False
    for j in range(p.shape[1]):
        if not active[j]:
            continue
        if p[P_DIST_ON, j] == 0.0:
            off = True
        elif p[P_W1, j] != p[P_W2, j] or (w == w and p[P_W1, j] != w):
            return -1
        else:
            on = True
            w = p[P_W1, j]
    if on and off:
        return -1
    return 1 if on else 0


@njit(cache=True, error_model='numpy')
def plant_step_lanes(
    p: np.ndarray, s: np.ndarray, u: np.ndarray, dt: float, active: np.ndarray, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    """:func:`plant_step` of every active lane, the lanes stepped together through each
    sub-step: lane ``j`` is column ``j`` of ``p`` (``(PARAM_SIZE, lanes)``) and of ``s``
    (``(STATE_SIZE, lanes)``), its command ``u[j]``, its applied command into ``out[j]``.

    Every lane's arithmetic is :func:`plant_step`'s, in its order, with :func:`vmath.tanh`
    for libm's ``tanh`` in every sub-step the stiffness guard leaves whole, on every path, so a
    lane's bits do not depend on the other lanes. A
    sub-step that no lane's stiffness guard splits, under a disturbance every lane shares (or
    none has), is one loop over the lanes that the compiler vectorises
    (:func:`_substep_vector`); a lane the guard splits, or every lane under mixed disturbances,
    takes its own sub-step. Lanes of different sub-step counts are stepped one after the other.
    """
    lanes = p.shape[1]
    first = 0
    while first < lanes and not active[first]:
        first += 1
    if first == lanes:
        return
    n = int(p[P_SUBSTEPS, first])
    for j in range(lanes):
        if active[j] and p[P_SUBSTEPS, j] != n:  # other sub-steps: no common grid
            for i in range(lanes):
                if active[i]:
                    out[i] = _plant_step(p[:, i], s[:, i], u[i], dt, vmath.tanh)
            return
    common = _common_disturbance(p, active)
    vector = np.empty(lanes, dtype=np.bool_)
    h_nominal = dt / n
    t0 = s[S_T, first]
    w = p[P_W1, first]
    for j in range(lanes):
        if active[j]:
            out[j] = _applied(p[:, j], s[:, j], u[j])
    for i in range(n):
        t_sub = t0 + i * h_nominal
        if common == 1:
            sa = math.sin(w * t_sub)
            sm = math.sin(w * (t_sub + 0.5 * h_nominal))
            se = math.sin(w * (t_sub + h_nominal))
        else:
            sa = sm = se = 0.0
        if common >= 0:
            _mark_unsplit(p, s, out, active, h_nominal, vector)
            _substep_vector(p, s, out, vector, h_nominal, sa, sm, se)
        else:
            vector[:] = False
        for j in range(lanes):  # the lanes the guard splits, or all under mixed disturbances
            if active[j] and not vector[j]:
                _lane_substep(
                    p[:, j], s[:, j], out[j], t_sub, h_nominal, common == 1, sa, sm, se, vmath.tanh
                )
    for j in range(lanes):
        if active[j]:
            s[S_T, j] = t0 + dt


@njit(cache=True, inline='always', error_model='numpy')
def _stiff_ratio(
    p: np.ndarray, s: np.ndarray, j: int, u_applied: float, h: float
) -> float:  # pragma: no cover - compiled
    """``λ·h`` of lane ``j``'s sub-step, which the stiffness guard holds to ``_STIFF_LIMIT``."""
    spool = u_applied - p[P_NULL, j]
    inv_c, floor = p[P_INV_C, j], p[P_FLOOR, j]
    stiff_gain = 0.5 * abs(p[P_G3, j] * spool) * inv_c
    sgn = 1.0 if spool >= 0.0 else -1.0
    arg = p[P_PS, j] - sgn * s[S_X3, j] * inv_c
    lam = p[P_C3, j] + stiff_gain / math.sqrt(arg if arg > floor else floor)
    return lam * h


@njit(cache=True, error_model='numpy')
def _mark_unsplit(
    p: np.ndarray,
    s: np.ndarray,
    u_applied: np.ndarray,
    active: np.ndarray,
    h: float,
    vector: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """``vector[j]``: lane ``j`` is active and the stiffness guard does not split its
    sub-step (a loop without branches, so that it vectorises)."""
    for j in range(p.shape[1]):
        vector[j] = active[j] and _stiff_ratio(p, s, j, u_applied[j], h) <= _STIFF_LIMIT


@njit(cache=True, error_model='numpy')
def _substep_vector(
    p: np.ndarray,
    s: np.ndarray,
    u_applied: np.ndarray,
    vector: np.ndarray,
    h: float,
    sa: float,
    sm: float,
    se: float,
) -> None:  # pragma: no cover - compiled
    """One unsplit sub-step of the lanes marked in ``vector``, as one loop without branches
    over every lane (the others are computed and left as they were): :func:`_lane_substep`'s
    ``m = 1`` case."""
    h2 = 0.5 * h
    h6 = h / 6.0
    for j in range(p.shape[1]):
        spool = u_applied[j] - p[P_NULL, j]
        on = p[P_DIST_ON, j] != 0.0
        a1 = p[P_A1, j] if on else 0.0
        a2 = p[P_A2, j] if on else 0.0
        x1, x2, x3, clamps = _rk4(
            vmath.tanh, s[S_X1, j], s[S_X2, j], s[S_X3, j], p[P_G3, j] * spool,
            1.0 if spool >= 0.0 else -1.0, p[P_BJ, j], p[P_AFJ, j], p[P_FG, j],
            p[P_C2, j], p[P_C3, j], p[P_INV_C, j], p[P_PS, j], p[P_FLOOR, j], h, h2, h6,
            a1 * sa, a2 * sa, a1 * sm, a2 * sm, a1 * se, a2 * se,
        )  # fmt: skip
        keep = vector[j]
        s[S_X1, j] = x1 if keep else s[S_X1, j]
        s[S_X2, j] = x2 if keep else s[S_X2, j]
        s[S_X3, j] = x3 if keep else s[S_X3, j]
        s[S_CLAMPS, j] += clamps if keep else 0.0


@njit(cache=True, inline='always', error_model='numpy')
def _rk4(
    tanh: Callable[[float], float],
    x1: float,
    x2: float,
    x3: float,
    gu: float,
    sgn: float,
    bj: float,
    afj: float,
    fg: float,
    c2: float,
    c3: float,
    inv_c: float,
    ps: float,
    floor: float,
    h: float,
    h2: float,
    h6: float,
    d1a: float,
    d2a: float,
    d1m: float,
    d2m: float,
    d1e: float,
    d2e: float,
) -> tuple[float, float, float, float]:  # pragma: no cover - compiled
    """One classical RK4 step of eq 4 (``simulator._integrate_held``'s), the square root's
    argument clamped at ``floor`` (counted: the fourth value), friction's ``tanh`` the given
    one (libm's in :func:`plant_step` and in a split sub-step's pieces, :func:`vmath.tanh`
    in every unsplit sub-step of :func:`plant_step_lanes`)."""
    # k1
    arg = ps - sgn * x3 * inv_c
    c = arg < floor
    arg = floor if c else arg
    clamps = 1.0 if c else 0.0
    k1x1 = x2
    k1x2 = x3 - bj * x2 - afj * tanh(fg * x2) + d1a
    k1x3 = -c2 * x2 - c3 * x3 + gu * math.sqrt(arg) + d2a
    # k2
    y2 = x2 + h2 * k1x2
    y3 = x3 + h2 * k1x3
    arg = ps - sgn * y3 * inv_c
    c = arg < floor
    arg = floor if c else arg
    clamps += 1.0 if c else 0.0
    k2x1 = y2
    k2x2 = y3 - bj * y2 - afj * tanh(fg * y2) + d1m
    k2x3 = -c2 * y2 - c3 * y3 + gu * math.sqrt(arg) + d2m
    # k3
    y2 = x2 + h2 * k2x2
    y3 = x3 + h2 * k2x3
    arg = ps - sgn * y3 * inv_c
    c = arg < floor
    arg = floor if c else arg
    clamps += 1.0 if c else 0.0
    k3x1 = y2
    k3x2 = y3 - bj * y2 - afj * tanh(fg * y2) + d1m
    k3x3 = -c2 * y2 - c3 * y3 + gu * math.sqrt(arg) + d2m
    # k4
    y2 = x2 + h * k3x2
    y3 = x3 + h * k3x3
    arg = ps - sgn * y3 * inv_c
    c = arg < floor
    arg = floor if c else arg
    clamps += 1.0 if c else 0.0
    k4x1 = y2
    k4x2 = y3 - bj * y2 - afj * tanh(fg * y2) + d1e
    k4x3 = -c2 * y2 - c3 * y3 + gu * math.sqrt(arg) + d2e
    x1 = x1 + h6 * (k1x1 + 2.0 * k2x1 + 2.0 * k3x1 + k4x1)
    x2 = x2 + h6 * (k1x2 + 2.0 * k2x2 + 2.0 * k3x2 + k4x2)
    x3 = x3 + h6 * (k1x3 + 2.0 * k2x3 + 2.0 * k3x3 + k4x3)
    return x1, x2, x3, clamps


@njit(cache=True, inline='always', error_model='numpy')
def _lane_substep(
    p: np.ndarray,
    s: np.ndarray,
    u_applied: float,
    t_sub: float,
    h_nominal: float,
    shared: bool,
    sa: float,
    sm: float,
    se: float,
    tanh: Callable[[float], float],
) -> None:  # pragma: no cover - compiled
    """One sub-step of one lane: ``plant_step``'s loop body, the shared sines when unsplit.
    Friction's ``tanh`` is the given one when the guard leaves the sub-step whole, libm's
    when it splits it (what the lane itself decides, so its bits never depend on another's;
    the pieces of a split sub-step then run at libm's speed)."""
    spool = u_applied - p[P_NULL]
    bj, afj, fg = p[P_BJ], p[P_AFJ], p[P_FG]
    c2, c3, g3_gain, inv_c, ps, floor = p[P_C2], p[P_C3], p[P_G3], p[P_INV_C], p[P_PS], p[P_FLOOR]
    gu = g3_gain * spool
    stiff_gain = 0.5 * abs(gu) * inv_c
    sgn = 1.0 if spool >= 0.0 else -1.0
    on = p[P_DIST_ON] != 0.0
    a1, w1, a2, w2 = p[P_A1], p[P_W1], p[P_A2], p[P_W2]
    same_w = on and w1 == w2
    x1, x2, x3 = s[S_X1], s[S_X2], s[S_X3]
    clamps = 0.0
    arg = ps - sgn * x3 * inv_c
    lam = c3 + stiff_gain / math.sqrt(arg if arg > floor else floor)
    ratio = lam * h_nominal / _STIFF_LIMIT
    if lam * h_nominal <= _STIFF_LIMIT:
        m = 1
    elif ratio < _MAX_SPLIT:
        m = math.ceil(ratio)
    else:
        m = _MAX_SPLIT
    h = h_nominal / m
    h2 = 0.5 * h
    h6 = h / 6.0
    for j in range(m):
        t = t_sub + j * h
        if shared and m == 1:
            d1a, d2a, d1m, d2m, d1e, d2e = a1 * sa, a2 * sa, a1 * sm, a2 * sm, a1 * se, a2 * se
        elif same_w:
            ya, ym, ye = math.sin(w1 * t), math.sin(w1 * (t + h2)), math.sin(w1 * (t + h))
            d1a, d2a, d1m, d2m, d1e, d2e = a1 * ya, a2 * ya, a1 * ym, a2 * ym, a1 * ye, a2 * ye
        elif on:
            d1a, d2a = a1 * math.sin(w1 * t), a2 * math.sin(w2 * t)
            tm = t + h2
            d1m, d2m = a1 * math.sin(w1 * tm), a2 * math.sin(w2 * tm)
            te = t + h
            d1e, d2e = a1 * math.sin(w1 * te), a2 * math.sin(w2 * te)
        else:
            d1a = d2a = d1m = d2m = d1e = d2e = 0.0
        if m == 1:
            x1, x2, x3, c = _rk4(
                tanh, x1, x2, x3, gu, sgn, bj, afj, fg, c2, c3, inv_c, ps, floor, h, h2, h6,
                d1a, d2a, d1m, d2m, d1e, d2e,
            )  # fmt: skip
        else:
            x1, x2, x3, c = _rk4(
                _libm_tanh, x1, x2, x3, gu, sgn, bj, afj, fg, c2, c3, inv_c, ps, floor, h, h2,
                h6, d1a, d2a, d1m, d2m, d1e, d2e,
            )  # fmt: skip
        clamps += c
    s[S_X1], s[S_X2], s[S_X3] = x1, x2, x3
    s[S_CLAMPS] += clamps
