# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The batch engine's estimators: the three of :mod:`ehs_observers.estimators`, compiled.

Compiled (numba) versions of the estimators the controllers use, which reproduce the scalar
cores of :mod:`ehs_observers` bit for bit (every expression in the scalar code's operation
order; docs/interfaces.md for the estimator API):

- ``KIND_ESMO_LESO``: :class:`~ehs_observers.estimators.EsmoLeso`, the ESMO of eq 12 (``tanh``
  boundary layer of Remark 1) cascaded into the LESO of eq 24;
- ``KIND_DESO``: :class:`~ehs_observers.estimators.DesoLeso`, DESO-BC's linear third-order
  mechanical ESO cascaded into the LESO of eq 24 (docs/spec.md §2);
- ``KIND_SESO``: :class:`~ehs_observers.estimators.SesoEstimator`, SESO-BC's fourth-order ESO
  from ``x1`` only (``d1_hat = 0``; docs/spec.md §2).

The kinds are numbered in the order of :data:`ehs_observers.estimators.ESTIMATOR_KINDS`.
:func:`pack_estimator` turns an estimator made by
:func:`~ehs_observers.estimators.make_estimator` into its kind and a parameter vector (the
``P_*`` entries: gains, RK4 sub-steps, the interpolation switch, the model's friction and
pressure terms, the square-root floor and the longest interval one part covers, all read from
the constructed object); the state is a float array of :data:`STATE_SIZE` entries (the ``S_*``
entries; the ``g3`` clamp count is ``s[S_CLAMPS]``). As in the closed loop
(:func:`ehs_workbench.offline.run_offline`)::

    kind, p = pack_estimator(make_estimator('esmo_leso', nominal, params))
    s = np.zeros(STATE_SIZE)
    x2_hat, d1_hat, x3_hat, d2_hat = estimator_reset(kind, p, s, x1, x3)  # sample 0
    x2_hat, d1_hat, x3_hat, d2_hat = estimator_step(kind, p, s, x1, x3, u_prev, dt)  # k >= 1
    clamps = estimator_clamps(kind, s)

Each step integrates the observer ODEs over the interval with ``substeps`` classical RK4
sub-steps (docs/spec.md §2.6), ``x1`` and ``x3`` linearly interpolated between the two samples
or ``y_(k−1)`` held (``interpolate``), and an interval longer than the installed period in
:func:`ehs_observers.estimators.pieces` equal parts (docs/spec.md §2.7), with the scalar
code's arithmetic for the parts. The mechanical observer and the LESO advance in one loop: the
LESO reads the mechanical observer's ``x̂2`` at the same RK4 stage, which is what the scalar
cascade's ``stage_x2`` holds, so no stage buffer is needed.

:func:`estimator_step_lanes` steps many runs at once: the mechanical + LESO kinds as one
vectorised loop over them, whose ``tanh`` is :func:`ehs_workbench.batch.vmath.tanh` (within
2 ulp of libm's), so those runs are the scalar cores' within a few ulp per step rather than to
the bit; the SESO one run after the other, to the bit.

Not reproduced (:func:`pack_estimator` raises ``NotImplementedError``, so the engine falls back
to the scalar engine): an estimator of any other class than the three above (a subclass or a
wrapper included), or one whose observers were replaced by others than
:class:`~ehs_observers.esmo.Esmo` / :class:`~ehs_observers.deso.Deso`,
:class:`~ehs_observers.leso.Leso` and :class:`~ehs_observers.seso.Seso` or given different
sub-step counts. The scalar estimators' refusals are left to the engine: it resets before the
first step and passes only finite inputs and ``dt > 0`` (the compiled step does not check).
"""

from __future__ import annotations

import math

import numba
import numpy as np

import ehs_observers.estimators as scalar_estimators
from ehs_observers.deso import Deso
from ehs_observers.esmo import Esmo
from ehs_observers.estimators import DesoLeso, EsmoLeso, SesoEstimator
from ehs_observers.leso import Leso
from ehs_observers.seso import Seso
from ehs_workbench.batch import vmath

__all__ = [
    'KIND_DESO',
    'KIND_ESMO_LESO',
    'KIND_SESO',
    'LANE_STRIDE',
    'PARAM_SIZE',
    'STATE_SIZE',
    'WORK_SIZE',
    'estimator_clamps',
    'estimator_reset',
    'estimator_step',
    'estimator_step_lanes',
    'pack_estimator',
]

#: Estimator kinds, in the order of :data:`ehs_observers.estimators.ESTIMATOR_KINDS`.
KIND_ESMO_LESO = 0
KIND_DESO = 1
KIND_SESO = 2

# Parameter vector entries.
P_SUBSTEPS = 0  #: RK4 sub-steps per interval (part)
P_INTERPOLATE = 1  #: 1.0: x1, x3 linear inside the interval; 0.0: y_(k−1) held
P_MAX_INTERVAL = 2  #: the longest part of an interval [s] (estimators.MAX_INTERVAL)
P_K1 = 3  #: gains of the mechanical observer (k1, k2, k3) or of the SESO (k1 … k4)
P_K2 = 4
P_K3 = 5
P_K4 = 6  #: SESO only (0.0 otherwise)
P_SLIDING = 7  #: 1.0: injection tanh(e/δ) (ESMO); 0.0: e (DESO)
P_INV_DELTA = 8  #: 1/δ of the ESMO (1.0 for the DESO, as the scalar code keeps it)
P_BJ = 9  #: friction terms (B/J, Af/J, friction_gain) of f2
P_AFJ = 10
P_FG = 11
P_CX2 = 12  #: pressure terms (∂f3/∂x2, ∂f3/∂x3, g3 gain, 1/(x3 per Pa), Ps, sqrt floor)
P_CX3 = 13
P_G3_GAIN = 14
P_INV_C = 15
P_PS = 16
P_FLOOR = 17
P_L1 = 18  #: LESO gains (2·ω2, ω2²) (0.0 for the SESO)
P_L2 = 19
PARAM_SIZE = 20

# State entries.
S_X1 = 0  #: x1 of the last sample (or part end) the estimator kept
S_X3 = 1  #: x3 of the last sample (mechanical + LESO kinds only)
S_X1_HAT = 2  #: x̂1 [rad]
S_X2_HAT = 3  #: x̂2 [rad/s]
S_D1_HAT = 4  #: d̂1 = x̂e1 [rad/s²] (always 0.0 for the SESO)
S_X3_HAT = 5  #: x̂3 [rad/s²]
S_D2_HAT = 6  #: d̂2 = x̂e2 of the LESO or x̂4 of the SESO [rad/s³]
S_CLAMPS = 7  #: intervals (parts) in which g3's root argument was clamped, since reset
STATE_SIZE = 8


def pack_estimator(estimator: object) -> tuple[int, np.ndarray]:
    """The kind and the parameter vector of an estimator made by
    :func:`~ehs_observers.estimators.make_estimator`.

    Raises
    ------
    NotImplementedError
        For what is not reproduced (module doc).
    """
    p = np.zeros(PARAM_SIZE)
    cls = type(estimator)
    if cls is EsmoLeso or cls is DesoLeso:
        assert isinstance(estimator, EsmoLeso | DesoLeso)
        kind = KIND_ESMO_LESO if cls is EsmoLeso else KIND_DESO
        mech, leso = estimator._mech, estimator._leso
        if type(mech) is not (Esmo if cls is EsmoLeso else Deso):
            raise NotImplementedError(f'{cls.__name__} with a {type(mech).__name__} observer')
        if type(leso) is not Leso or estimator._clamping is not leso:
            raise NotImplementedError(f'{cls.__name__} with a {type(leso).__name__} LESO')
        if mech._n != leso._n:
            raise NotImplementedError('mechanical observer and LESO with different substeps')
        p[P_SUBSTEPS] = mech._n
        p[P_K1], p[P_K2], p[P_K3] = mech._gains
        p[P_SLIDING] = 1.0 if mech._sliding else 0.0
        p[P_INV_DELTA] = mech._inv_delta
        p[P_BJ], p[P_AFJ], p[P_FG] = mech._friction
        pressure = leso._pressure
        p[P_L1], p[P_L2] = leso._gains
    elif cls is SesoEstimator:
        assert isinstance(estimator, SesoEstimator)
        kind = KIND_SESO
        seso = estimator._seso
        if type(seso) is not Seso or estimator._clamping is not seso:
            raise NotImplementedError(f'SesoEstimator with a {type(seso).__name__} observer')
        p[P_SUBSTEPS] = seso._n
        p[P_K1], p[P_K2], p[P_K3], p[P_K4] = seso._gains
        p[P_BJ], p[P_AFJ], p[P_FG] = seso._friction
        pressure = seso._pressure
    else:
        raise NotImplementedError(f'estimator of class {cls.__qualname__}')
    p[P_CX2], p[P_CX3], p[P_G3_GAIN], p[P_INV_C], p[P_PS], p[P_FLOOR] = pressure
    p[P_INTERPOLATE] = 1.0 if estimator._interpolate else 0.0
    p[P_MAX_INTERVAL] = scalar_estimators.MAX_INTERVAL
    return kind, p


@numba.njit(cache=True)
def _pieces(p: np.ndarray, dt: float) -> int:
    """:func:`ehs_observers.estimators.pieces`."""
    return max(1, math.ceil(dt / p[P_MAX_INTERVAL] * (1.0 - 1e-9)))


@numba.njit(cache=True)
def _mech_rhs(
    p: np.ndarray, y: float, z: float, q1: float, q2: float, qe: float
) -> tuple[float, float, float]:
    """Mechanical ESO right-hand side at ``x1 = y``, ``x3 = z`` (MechanicalEso.advance)."""
    if p[P_SLIDING] != 0.0:
        s = math.tanh((y - q1) * p[P_INV_DELTA])
    else:
        s = y - q1
    bj = p[P_BJ]
    d1 = q2 + p[P_K1] * s
    d2 = z - bj * q2 - p[P_AFJ] * math.tanh(p[P_FG] * q2) + qe + p[P_K2] * s
    return d1, d2, p[P_K3] * s


@numba.njit(cache=True)
def _leso_input(p: np.ndarray, gu: float, sgn: float, z: float) -> tuple[float, bool]:
    """The LESO's known input ``g3(z, u)·u − c3·z`` and whether ``g3``'s root was clamped."""
    arg = p[P_PS] - sgn * z
    clamped = False
    if arg < p[P_FLOOR]:
        arg = p[P_FLOOR]
        clamped = True
    return gu * math.sqrt(arg) - p[P_CX3] * z, clamped


@numba.njit(cache=True)
def _leso_rhs(
    p: np.ndarray, w: float, x2: float, z: float, q3: float, qe: float
) -> tuple[float, float]:
    """LESO right-hand side (eq 24) with known input ``w`` and the stage's ``x̂2``."""
    e = z - q3
    return w - p[P_CX2] * x2 + qe + p[P_L1] * e, p[P_L2] * e


@numba.njit(cache=True)
def _mech_leso_advance(
    p: np.ndarray,
    s: np.ndarray,
    x1_0: float,
    x1_1: float,
    x3_0: float,
    x3_1: float,
    u: float,
    dt: float,
) -> bool:
    """MechanicalEso.advance and Leso.advance over one interval, stage by stage; returns
    whether ``g3``'s root was clamped."""
    n = int(p[P_SUBSTEPS])
    h = dt / n
    h2 = 0.5 * h
    h6 = h / 6.0
    gu = p[P_G3_GAIN] * u
    sgn = p[P_INV_C] if u >= 0.0 else -p[P_INV_C]
    dx1 = (x1_1 - x1_0) / n
    dx3 = (x3_1 - x3_0) / n
    hx1 = 0.5 * dx1
    hx3 = 0.5 * dx3
    p1 = s[S_X1_HAT]
    p2 = s[S_X2_HAT]
    pe = s[S_D1_HAT]
    p3 = s[S_X3_HAT]
    pl = s[S_D2_HAT]
    lza = x3_0  # the LESO's own x3 grid (Leso.advance)
    wa, clamped = _leso_input(p, gu, sgn, lza)
    for i in range(n):
        ya = x1_0 + dx1 * i
        ym = ya + hx1
        ye = ya + dx1
        za = x3_0 + dx3 * i
        zm = za + hx3
        ze = za + dx3
        lzm = lza + hx3
        lze = x3_0 + dx3 * (i + 1)
        wm, cm = _leso_input(p, gu, sgn, lzm)
        we, ce = _leso_input(p, gu, sgn, lze)
        clamped = clamped or cm or ce
        # stage 1
        a1, a2, ae = _mech_rhs(p, ya, za, p1, p2, pe)
        a3, al = _leso_rhs(p, wa, p2, lza, p3, pl)
        # stage 2
        q1 = p1 + h2 * a1
        q2 = p2 + h2 * a2
        qe = pe + h2 * ae
        r3 = p3 + h2 * a3
        rl = pl + h2 * al
        b1, b2, be = _mech_rhs(p, ym, zm, q1, q2, qe)
        b3, bl = _leso_rhs(p, wm, q2, lzm, r3, rl)
        # stage 3
        q1 = p1 + h2 * b1
        q2 = p2 + h2 * b2
        qe = pe + h2 * be
        r3 = p3 + h2 * b3
        rl = pl + h2 * bl
        c1, c2, ce_ = _mech_rhs(p, ym, zm, q1, q2, qe)
        c3, cl = _leso_rhs(p, wm, q2, lzm, r3, rl)
        # stage 4
        q1 = p1 + h * c1
        q2 = p2 + h * c2
        qe = pe + h * ce_
        r3 = p3 + h * c3
        rl = pl + h * cl
        d1, d2, de = _mech_rhs(p, ye, ze, q1, q2, qe)
        d3, dl = _leso_rhs(p, we, q2, lze, r3, rl)
        p1 += h6 * (a1 + 2.0 * (b1 + c1) + d1)
        p2 += h6 * (a2 + 2.0 * (b2 + c2) + d2)
        pe += h6 * (ae + 2.0 * (be + ce_) + de)
        p3 += h6 * (a3 + 2.0 * (b3 + c3) + d3)
        pl += h6 * (al + 2.0 * (bl + cl) + dl)
        lza = lze
        wa = we
    s[S_X1_HAT] = p1
    s[S_X2_HAT] = p2
    s[S_D1_HAT] = pe
    s[S_X3_HAT] = p3
    s[S_D2_HAT] = pl
    return clamped


@numba.njit(cache=True)
def _mech_leso_part(
    p: np.ndarray, s: np.ndarray, x1: float, x3: float, u: float, dt: float
) -> None:
    """``_MechanicalPlusLeso._advance``: one interval (or part) ending at ``x1``, ``x3``."""
    x1_0 = s[S_X1]
    x3_0 = s[S_X3]
    if p[P_INTERPOLATE] != 0.0:
        x1_1 = x1
        x3_1 = x3
    else:
        x1_1 = x1_0
        x3_1 = x3_0
    if _mech_leso_advance(p, s, x1_0, x1_1, x3_0, x3_1, u, dt):
        s[S_CLAMPS] += 1.0
    s[S_X1] = x1
    s[S_X3] = x3


@numba.njit(cache=True)
def _seso_rhs(
    p: np.ndarray, gu: float, sgn: float, y: float, q1: float, q2: float, q3: float, q4: float
) -> tuple[float, float, float, float, bool]:
    """SESO right-hand side at ``x1 = y`` (Seso.advance) and whether ``g3``'s root was
    clamped."""
    e = y - q1
    arg = p[P_PS] - sgn * q3
    clamped = False
    if arg < p[P_FLOOR]:
        arg = p[P_FLOOR]
        clamped = True
    d1 = q2 + p[P_K1] * e
    d2 = q3 - p[P_BJ] * q2 - p[P_AFJ] * math.tanh(p[P_FG] * q2) + p[P_K2] * e
    d3 = gu * math.sqrt(arg) - p[P_CX2] * q2 - p[P_CX3] * q3 + q4 + p[P_K3] * e
    return d1, d2, d3, p[P_K4] * e, clamped


@numba.njit(cache=True)
def _seso_advance(
    p: np.ndarray, s: np.ndarray, x1_0: float, x1_1: float, u: float, dt: float
) -> None:
    """Seso.advance over one interval (or part); counts a clamped one."""
    n = int(p[P_SUBSTEPS])
    h = dt / n
    h2 = 0.5 * h
    h6 = h / 6.0
    gu = p[P_G3_GAIN] * u
    sgn = p[P_INV_C] if u >= 0.0 else -p[P_INV_C]
    dx1 = (x1_1 - x1_0) / n
    hx1 = 0.5 * dx1
    clamped = False
    p1 = s[S_X1_HAT]
    p2 = s[S_X2_HAT]
    p3 = s[S_X3_HAT]
    p4 = s[S_D2_HAT]
    for i in range(n):
        ya = x1_0 + dx1 * i
        ym = ya + hx1
        ye = ya + dx1
        a1, a2, a3, a4, c = _seso_rhs(p, gu, sgn, ya, p1, p2, p3, p4)
        clamped = clamped or c
        b1, b2, b3, b4, c = _seso_rhs(
            p, gu, sgn, ym, p1 + h2 * a1, p2 + h2 * a2, p3 + h2 * a3, p4 + h2 * a4
        )
        clamped = clamped or c
        c1, c2, c3, c4, c = _seso_rhs(
            p, gu, sgn, ym, p1 + h2 * b1, p2 + h2 * b2, p3 + h2 * b3, p4 + h2 * b4
        )
        clamped = clamped or c
        d1, d2, d3, d4, c = _seso_rhs(
            p, gu, sgn, ye, p1 + h * c1, p2 + h * c2, p3 + h * c3, p4 + h * c4
        )
        clamped = clamped or c
        p1 += h6 * (a1 + 2.0 * (b1 + c1) + d1)
        p2 += h6 * (a2 + 2.0 * (b2 + c2) + d2)
        p3 += h6 * (a3 + 2.0 * (b3 + c3) + d3)
        p4 += h6 * (a4 + 2.0 * (b4 + c4) + d4)
    s[S_X1_HAT] = p1
    s[S_X2_HAT] = p2
    s[S_X3_HAT] = p3
    s[S_D2_HAT] = p4
    if clamped:
        s[S_CLAMPS] += 1.0


@numba.njit(cache=True)
def estimator_reset(
    kind: int, p: np.ndarray, s: np.ndarray, x1: float, x3: float
) -> tuple[float, float, float, float]:
    """Initialise the state ``s`` from ``y_0``: ``x̂1 = x1``, ``x̂3 = x3``, the rest 0 (the
    clamp count too); returns ``(x̂2, d̂1, x̂3, d̂2)``."""
    s[:] = 0.0
    s[S_X1] = x1
    s[S_X3] = x3
    s[S_X1_HAT] = x1
    s[S_X3_HAT] = x3
    return s[S_X2_HAT], s[S_D1_HAT], s[S_X3_HAT], s[S_D2_HAT]


@numba.njit(cache=True)
def estimator_step(
    kind: int, p: np.ndarray, s: np.ndarray, x1: float, x3: float, u_prev: float, dt: float
) -> tuple[float, float, float, float]:
    """Advance from ``t_(k−1)`` to ``t_k`` with the measurements ``x1``, ``x3`` at ``t_k`` and
    the command ``u_prev`` applied over the interval ``dt`` [s]; returns
    ``(x̂2, d̂1, x̂3, d̂2)`` at ``t_k`` (the scalar ``step``, parts of long intervals
    included)."""
    n = _pieces(p, dt)
    if kind == KIND_SESO:
        x1_0 = s[S_X1]
        interpolate = p[P_INTERPOLATE] != 0.0
        for i in range(1, n + 1):
            x1_i = x1 if i == n else x1_0 + i / n * (x1 - x1_0)
            x1_a = s[S_X1]
            _seso_advance(p, s, x1_a, x1_i if interpolate else x1_a, u_prev, dt / n)
            s[S_X1] = x1_i
    elif n > 1:
        x1_0 = s[S_X1]
        x3_0 = s[S_X3]
        for i in range(1, n):
            f = i / n
            _mech_leso_part(p, s, x1_0 + f * (x1 - x1_0), x3_0 + f * (x3 - x3_0), u_prev, dt / n)
        _mech_leso_part(p, s, x1, x3, u_prev, dt / n)
    else:
        _mech_leso_part(p, s, x1, x3, u_prev, dt)
    return s[S_X2_HAT], s[S_D1_HAT], s[S_X3_HAT], s[S_D2_HAT]


@numba.njit(cache=True)
def estimator_clamps(kind: int, s: np.ndarray) -> float:
    """The scalar ``clamp_count``: intervals (parts) in which ``g3``'s root was clamped."""
    return s[S_CLAMPS]


#: The row length of the lanes' work array: at most this many lanes. A constant, so that
#: the compiler sees that rows do not overlap and vectorises _lanes_substep (with rows of a
#: length known only at run time it gave up: too many run-time overlap checks).
LANE_STRIDE = 64

# Where the rows of the lanes' work array start (estimator_step_lanes): whether the lane is
# stepped here, the interval's constants and the running state (so that a lane's state is
# written only where it is). Lane j of row W_X is w[W_X + j].
W_ON, W_N, W_H, W_DX1, W_DX3, W_GU, W_SGN, W_LZA, W_WA, W_CLAMPED = (
    row * LANE_STRIDE for row in range(10)
)
W_P1, W_P2, W_PE, W_P3, W_PL = (row * LANE_STRIDE for row in range(10, 15))
WORK_SIZE = 15  #: rows


@numba.njit(cache=True, inline='always', error_model='numpy')
def _leso_input_v(
    ps: float, floor: float, cx3: float, gu: float, sgn: float, z: float
) -> tuple[float, float]:  # pragma: no cover - compiled
    """:func:`_leso_input` without branches; the clamp as 1.0 or 0.0."""
    arg = ps - sgn * z
    clamped = arg < floor
    arg = floor if clamped else arg
    return gu * math.sqrt(arg) - cx3 * z, 1.0 if clamped else 0.0


@numba.njit(cache=True, inline='always', error_model='numpy')
def _mech_rhs_v(
    p: np.ndarray, j: int, y: float, z: float, q1: float, q2: float, qe: float
) -> tuple[float, float, float]:  # pragma: no cover - compiled
    """:func:`_mech_rhs` of lane ``j`` without branches, with :func:`vmath.tanh`."""
    e = y - q1
    injected = vmath.tanh(e * p[P_INV_DELTA, j])
    s = injected if p[P_SLIDING, j] != 0.0 else e
    d1 = q2 + p[P_K1, j] * s
    d2 = z - p[P_BJ, j] * q2 - p[P_AFJ, j] * vmath.tanh(p[P_FG, j] * q2) + qe + p[P_K2, j] * s
    return d1, d2, p[P_K3, j] * s


@numba.njit(cache=True, inline='always', error_model='numpy')
def _leso_rhs_v(
    p: np.ndarray, j: int, w: float, x2: float, z: float, q3: float, qe: float
) -> tuple[float, float]:  # pragma: no cover - compiled
    """:func:`_leso_rhs` of lane ``j``."""
    e = z - q3
    return w - p[P_CX2, j] * x2 + qe + p[P_L1, j] * e, p[P_L2, j] * e


@numba.njit(cache=True, error_model='numpy')
def _lanes_start(
    p: np.ndarray,
    s: np.ndarray,
    x1: np.ndarray,
    x3: np.ndarray,
    u: np.ndarray,
    dt: float,
    w: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """The interval's constants and the running state of every lane into ``w`` (the head of
    :func:`_mech_leso_advance`, with :func:`_mech_leso_part`'s interpolation switch)."""
    for j in range(p.shape[1]):
        n = p[P_SUBSTEPS, j]
        x1_0, x3_0 = s[S_X1, j], s[S_X3, j]
        interpolate = p[P_INTERPOLATE, j] != 0.0
        x1_1 = x1[j] if interpolate else x1_0
        x3_1 = x3[j] if interpolate else x3_0
        gu = p[P_G3_GAIN, j] * u[j]
        sgn = p[P_INV_C, j] if u[j] >= 0.0 else -p[P_INV_C, j]
        w[W_N + j], w[W_H + j] = n, dt / n
        w[W_DX1 + j] = (x1_1 - x1_0) / n
        w[W_DX3 + j] = (x3_1 - x3_0) / n
        w[W_GU + j], w[W_SGN + j], w[W_LZA + j] = gu, sgn, x3_0
        w[W_WA + j], w[W_CLAMPED + j] = _leso_input_v(
            p[P_PS, j], p[P_FLOOR, j], p[P_CX3, j], gu, sgn, x3_0
        )
        w[W_P1 + j], w[W_P2 + j], w[W_PE + j] = s[S_X1_HAT, j], s[S_X2_HAT, j], s[S_D1_HAT, j]
        w[W_P3 + j], w[W_PL + j] = s[S_X3_HAT, j], s[S_D2_HAT, j]


@numba.njit(cache=True, error_model='numpy')
def _lanes_substep(
    p: np.ndarray, s: np.ndarray, i: int, w: np.ndarray
) -> None:  # pragma: no cover - compiled
    """Sub-step ``i`` of every lane that has one (``i`` below its sub-steps; the others are
    computed and left as they were): :func:`_mech_leso_advance`'s loop body, as one loop
    without branches over the lanes."""
    for j in range(p.shape[1]):
        # every load before the first store
        go = i < w[W_N + j]
        h, dx1, dx3, gu, sgn = w[W_H + j], w[W_DX1 + j], w[W_DX3 + j], w[W_GU + j], w[W_SGN + j]
        lza, wa, clamped = w[W_LZA + j], w[W_WA + j], w[W_CLAMPED + j]
        p1, p2, pe, p3, pl = w[W_P1 + j], w[W_P2 + j], w[W_PE + j], w[W_P3 + j], w[W_PL + j]
        ps, floor, cx3 = p[P_PS, j], p[P_FLOOR, j], p[P_CX3, j]
        h2 = 0.5 * h
        h6 = h / 6.0
        hx1, hx3 = 0.5 * dx1, 0.5 * dx3
        ya = s[S_X1, j] + dx1 * i
        ym = ya + hx1
        ye = ya + dx1
        za = s[S_X3, j] + dx3 * i
        zm = za + hx3
        ze = za + dx3
        lzm = lza + hx3
        lze = s[S_X3, j] + dx3 * (i + 1)
        wm, cm = _leso_input_v(ps, floor, cx3, gu, sgn, lzm)
        we, ce = _leso_input_v(ps, floor, cx3, gu, sgn, lze)
        a1, a2, ae = _mech_rhs_v(p, j, ya, za, p1, p2, pe)
        a3, al = _leso_rhs_v(p, j, wa, p2, lza, p3, pl)
        q1, q2, qe, r3, rl = p1 + h2 * a1, p2 + h2 * a2, pe + h2 * ae, p3 + h2 * a3, pl + h2 * al
        b1, b2, be = _mech_rhs_v(p, j, ym, zm, q1, q2, qe)
        b3, bl = _leso_rhs_v(p, j, wm, q2, lzm, r3, rl)
        q1, q2, qe, r3, rl = p1 + h2 * b1, p2 + h2 * b2, pe + h2 * be, p3 + h2 * b3, pl + h2 * bl
        c1, c2, ce_ = _mech_rhs_v(p, j, ym, zm, q1, q2, qe)
        c3, cl = _leso_rhs_v(p, j, wm, q2, lzm, r3, rl)
        q1, q2, qe, r3, rl = p1 + h * c1, p2 + h * c2, pe + h * ce_, p3 + h * c3, pl + h * cl
        d1, d2, de = _mech_rhs_v(p, j, ye, ze, q1, q2, qe)
        d3, dl = _leso_rhs_v(p, j, we, q2, lze, r3, rl)
        w[W_P1 + j] = p1 + h6 * (a1 + 2.0 * (b1 + c1) + d1) if go else p1
        w[W_P2 + j] = p2 + h6 * (a2 + 2.0 * (b2 + c2) + d2) if go else p2
        w[W_PE + j] = pe + h6 * (ae + 2.0 * (be + ce_) + de) if go else pe
        w[W_P3 + j] = p3 + h6 * (a3 + 2.0 * (b3 + c3) + d3) if go else p3
        w[W_PL + j] = pl + h6 * (al + 2.0 * (bl + cl) + dl) if go else pl
        w[W_LZA + j] = lze if go else lza
        w[W_WA + j] = we if go else wa
        w[W_CLAMPED + j] = clamped + cm + ce if go else clamped


@numba.njit(cache=True, error_model='numpy')
def estimator_step_lanes(
    kind: int,
    p: np.ndarray,
    s: np.ndarray,
    x1: np.ndarray,
    x3: np.ndarray,
    u: np.ndarray,
    dt: float,
    active: np.ndarray,
    w: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """:func:`estimator_step` of every active lane (column ``j`` of ``p`` and ``s``; its
    measurements ``x1[j]``, ``x3[j]`` and command ``u[j]``), inactive lanes left as they were;
    ``w`` is a work array of ``WORK_SIZE * LANE_STRIDE`` floats (at most
    :data:`LANE_STRIDE` lanes).

    A lane of a mechanical + LESO kind whose interval is one part goes through one vectorised
    loop with the others (:func:`_lanes_substep`; ``tanh`` from
    :mod:`ehs_workbench.batch.vmath`, so it is :func:`estimator_step` within a few ulp per
    step, not to the bit); any other lane takes :func:`estimator_step`. Which one a lane takes
    depends on that lane alone, so its bits do not depend on the others.
    """
    lanes = p.shape[1]
    if lanes > LANE_STRIDE or w.size < WORK_SIZE * LANE_STRIDE:  # rows would overlap
        raise ValueError('estimator_step_lanes: more lanes than LANE_STRIDE or a short work array')
    n_max = 0.0
    for j in range(lanes):
        on = active[j] and kind != KIND_SESO and _pieces(p[:, j], dt) == 1
        w[W_ON + j] = 1.0 if on else 0.0
        if on:
            n_max = max(n_max, p[P_SUBSTEPS, j])
        elif active[j]:
            estimator_step(kind, p[:, j], s[:, j], x1[j], x3[j], u[j], dt)
    if n_max == 0.0:
        return
    _lanes_start(p, s, x1, x3, u, dt, w)
    for i in range(int(n_max)):
        _lanes_substep(p, s, i, w)
    for j in range(lanes):
        if w[W_ON + j] != 0.0:
            s[S_X1_HAT, j], s[S_X2_HAT, j], s[S_D1_HAT, j] = w[W_P1 + j], w[W_P2 + j], w[W_PE + j]
            s[S_X3_HAT, j], s[S_D2_HAT, j] = w[W_P3 + j], w[W_PL + j]
            s[S_CLAMPS, j] += 1.0 if w[W_CLAMPED + j] > 0.0 else 0.0
            s[S_X1, j], s[S_X3, j] = x1[j], x3[j]
