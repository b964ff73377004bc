# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Discrete-time minimum-time trajectory planner (paper section 3.2, eqs 31-33; docs/spec.md §3).

The planner is the second-order nonlinear filter of Zanasi, Guarino Lo Bianco and Tonielli
("Nonlinear filters for the generation of smooth trajectories", Automatica 36, 2000) with
asymmetric velocity bounds ``v⁻ < 0 < v⁺`` and acceleration bounds ``a⁻ < 0 < a⁺``. It drives
the double integrator of eq 31 from its state ``(p, q)`` onto the reference ``(r_k, ṙ_k)`` in
minimum time without overshoot (law ``sat``), or with the paper's smooth law ``u = −A·tanh(C·σ)``
of eq 32 (law ``tanh``). The paper's printed eq 33 is garbled; the algorithm below is
docs/spec.md §3, implemented step by step:

1. ``y = p − r_k``, ``ẏ = q − ṙ_k``, ``w = y/T + ẏ/2``.
2. ``b = a⁺`` if ``w > 0`` else ``|a⁻|``; ``z = w/(T·b)``.
3. ``c⁺ = max(0, (v⁺ − ṙ_k)/(T·|a⁻|))``, ``c⁻ = max(0, (ṙ_k − v⁻)/(T·a⁺))``,
   ``Z(c) = n·(c − (n − 1)/2)`` with ``n = ceil(c)`` (``Z(0) = 0``),
   ``γ = min(max(z, −Z(c⁺)), +Z(c⁻))``.
4. ``m = floor((1 + sqrt(1 + 8·|γ|))/2)``, ``ν = −γ/m − ((m − 1)/2)·sgn(γ)``, ``v_c = T·b·ν``.
5. ``Δ = ẏ − v_c``; ``A = |a⁻|`` if ``Δ ≥ 0`` else ``a⁺``; ``σ = Δ/(T·A)``.
6. ``u_k = −A·clip(σ, −1, 1)`` (``sat``) or ``u_k = −A·tanh(C·σ)`` (``tanh``, eq 32).
7. Output ``(x1d, ẋ1d, ẍ1d) = (p, q, u_k)``, then (eq 31)
   ``p ← p + T·q + T²·u_k/2``, ``q ← q + T·u_k``.

The step is scalar float math: it runs at 1 kHz inside the offline simulator and the planner
node alike, so both give the same numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

from ehs_runtime.errors import ParameterError
from ehs_runtime.params import Params, as_finite, check_period, param

__all__ = ['LAWS', 'PlannedPoint', 'PlannerParams', 'TrajectoryPlanner']

#: Control laws of step 6: the original saturation of Zanasi et al. and the paper's eq 32.
LAWS: tuple[str, ...] = ('sat', 'tanh')

_INF = math.inf


@dataclass(frozen=True)
class PlannerParams(Params):
    """Parameters of the trajectory planner (docs/spec.md §3; paper section 4 for the defaults).

    Every field is an :func:`ehs_runtime.params.param`; the numeric ranges are open (a bound
    itself is refused: ``v_max = 0`` is not a velocity bound).

    Parameters
    ----------
    period : float
        Nominal sample period ``T`` of eq 31 [s]; a whole number of nanoseconds (the stamps of
        docs/spec.md §6 are integer ns). The filter itself uses the ``dt`` passed to each ``step``.
    v_max, v_min : float
        Velocity bounds ``v⁺ > 0`` and ``v⁻ < 0`` of ``ẋ1d`` [rad/s].
    a_max, a_min : float
        Acceleration bounds ``a⁺ > 0`` and ``a⁻ < 0`` of ``ẍ1d`` [rad/s²].
    law : {'tanh', 'sat'}
        Step 6: ``'tanh'`` is eq 32 as published, ``'sat'`` the original minimum-time filter.
    tanh_gain : float
        Gain ``C`` of ``tanh(C·σ)`` in eq 32 [-] (unused by ``'sat'``).
    clamp_reference_velocity : bool
        Clip ``ṙ_k`` into ``[v⁻, v⁺]`` before step 1 (an addition to docs/spec.md §3, see
        :class:`TrajectoryPlanner`). Bit-identical to docs/spec.md §3 whenever
        ``v⁻ ≤ ṙ_k ≤ v⁺``, which holds for both paper scenarios.

    Everything but ``period`` may change while a planner runs: the filter keeps its state
    ``(p, q)`` and steers it under the new bounds from the next sample on.

    Raises
    ------
    ParameterError
        On a wrong type, a non-finite value or a value outside its range.
    """

    what: ClassVar[str] = 'planner'

    period: float = param(
        1.0e-3,
        'sample period T of the planner filter (eq 31)',
        unit='s',
        gt=0.0,
        constraints='a whole number of ns',
        rule=check_period,
    )
    v_max: float = param(
        30.0,
        'upper velocity bound v+ of the planned trajectory',
        unit='rad/s',
        gt=0.0,
        runtime=True,
    )
    v_min: float = param(
        -30.0,
        'lower velocity bound v- of the planned trajectory',
        unit='rad/s',
        lt=0.0,
        runtime=True,
    )
    a_max: float = param(
        40.0,
        'upper acceleration bound a+ of the planned trajectory',
        unit='rad/s^2',
        gt=0.0,
        runtime=True,
    )
    a_min: float = param(
        -40.0,
        'lower acceleration bound a- of the planned trajectory',
        unit='rad/s^2',
        lt=0.0,
        runtime=True,
    )
    law: str = param(
        'tanh',
        "control law: 'tanh' (eq 32, as published) or 'sat' (minimum-time original)",
        choices=LAWS,
        runtime=True,
    )
    tanh_gain: float = param(
        1.0e5, 'gain C of tanh(C*sigma) in eq 32 (law tanh only)', gt=0.0, runtime=True
    )
    clamp_reference_velocity: bool = param(
        True,
        'clip the reference velocity into [v_min, v_max] before the filter (beyond '
        'docs/spec.md §3.3; no effect while the reference velocity is inside the bounds)',
        runtime=True,
    )


class PlannedPoint(NamedTuple):
    """One sample of the planned trajectory: ``(x1d, ẋ1d, ẍ1d)`` of eq 31."""

    position: float
    """``x1d(k)`` [rad]."""
    velocity: float
    """``ẋ1d(k)`` [rad/s]."""
    acceleration: float
    """``ẍ1d(k) = u(k)`` [rad/s²], the input applied from ``t_k`` to ``t_(k+1)``."""


class TrajectoryPlanner:
    """The minimum-time second-order filter of docs/spec.md §3 (eqs 31-33) as a stepping core.

    Parameters
    ----------
    params : PlannerParams
        Bounds, law and nominal period.

    Notes
    -----
    ``step(r, r_dot, dt)`` uses the ``dt`` it is given as the sample time ``T`` of the whole
    algorithm (steps 1-7), so the filter's prediction always matches the update of eq 31 that
    follows it; ``params.period`` is only the nominal period (the node's timer, the default
    ``dt`` of callers). In lockstep both are equal; in real time the node may pass the
    measured period, and the bounds still hold sample by sample. The ``dt``-dependent
    products ``T·a⁺``, ``T·|a⁻|`` are cached and recomputed only when ``dt`` changes; they are
    the same floats as the inline products, so the output is bit-identical to a literal
    transcription of docs/spec.md §3.

    Reference velocity outside the bounds: docs/spec.md §3 clamps only the switching curve
    (``c⁺, c⁻ ≥ 0`` in step 3), so with ``|ṙ_k|`` beyond ``v⁺`` or ``v⁻`` (a fast sine, or the
    backward difference of a jump: ``amplitude/T``) the literal algorithm lets ``ẋ1d`` leave
    the velocity bounds (by 2.65 rad/s for ``r = sin(10·t)`` against ``v⁻ = −7 rad/s``). With
    ``params.clamp_reference_velocity`` (default) ``ṙ_k`` is first clipped into ``[v⁻, v⁺]``:
    the filter then follows the feasible part of the reference motion and the bounds hold.

    For law ``sat`` the output satisfies ``v⁻ ≤ ẋ1d ≤ v⁺`` and ``a⁻ ≤ ẍ1d ≤ a⁺`` (to
    rounding); a rest-to-rest step arrives, without overshoot, one sample after the
    continuous bang-bang / trapezoid minimum time at most. The ``tanh`` law of eq 32 with the
    paper's ``C = 1e5`` is effectively bang-bang around ``σ = 0``: it overshoots a π/8 step by
    about 6.6e-4 rad and then holds a 4e-5 rad peak-to-peak limit cycle at ``1/(4T)``; at a
    velocity bound it chatters the same way, exceeding the bound by up to ``T·max(a⁺, |a⁻|)``
    (one sample of acceleration). ``|ẍ1d| ≤ A`` holds for both laws.

    Examples
    --------
    >>> planner = TrajectoryPlanner(PlannerParams(law='sat'))
    >>> planner.step(0.39269908169872414, 0.0, 1.0e-3)
    PlannedPoint(position=0.0, velocity=0.0, acceleration=40.0)
    """

    __slots__ = (
        '_T',
        '_T_amax',
        '_T_amin',
        '_a_max',
        '_a_min_abs',
        '_clamp',
        '_gain',
        '_p',
        '_params',
        '_q',
        '_use_tanh',
        '_v_max',
        '_v_min',
    )

    def __init__(self, params: PlannerParams) -> None:
        if not isinstance(params, PlannerParams):
            raise ParameterError(f'params must be a PlannerParams, got {type(params).__name__}')
        self._params = params
        self._v_max = params.v_max
        self._v_min = params.v_min
        self._a_max = params.a_max
        self._a_min_abs = -params.a_min
        self._use_tanh = params.law == 'tanh'
        self._clamp = params.clamp_reference_velocity
        self._gain = params.tanh_gain
        self._set_period(params.period)
        self._p = 0.0
        self._q = 0.0

    @property
    def params(self) -> PlannerParams:
        """The parameters the planner was built with."""
        return self._params

    @property
    def state(self) -> tuple[float, float]:
        """The filter state ``(p, q)`` = ``(x1d, ẋ1d)`` of the *next* sample."""
        return self._p, self._q

    def reset(self, p: float = 0.0, q: float = 0.0) -> None:
        """Restart the filter at position ``p`` [rad] and velocity ``q`` [rad/s].

        The paper starts at 0 (Remark 3: the planned trajectory commences from the origin,
        which matches the plant's initial state). ``q`` should lie inside ``[v⁻, v⁺]``.
        """
        self._p = as_finite('p', p)
        self._q = as_finite('q', q)

    def _set_period(self, dt: float) -> None:
        if not 0.0 < dt < _INF:
            raise ParameterError(f'dt must be a finite time > 0 s, got {dt!r}')
        self._T = dt
        self._T_amax = dt * self._a_max
        self._T_amin = dt * self._a_min_abs

    def step(self, r: float, r_dot: float, dt: float) -> PlannedPoint:
        """Advance the filter by one sample (docs/spec.md §3 steps 1-7, eqs 31-33).

        Parameters
        ----------
        r : float
            Reference position ``r_k = x_r(t_k)`` [rad].
        r_dot : float
            Reference velocity ``ṙ_k`` [rad/s]: the analytic derivative where known, else a
            backward difference (0 for a step or a held setpoint); clipped into the velocity
            bounds first if ``params.clamp_reference_velocity``.
        dt : float
            Sample time ``T`` [s] used by every step of the filter (see the class notes).

        Returns
        -------
        PlannedPoint
            ``(x1d, ẋ1d, ẍ1d) = (p_k, q_k, u_k)``: the state *before* the update of eq 31 and
            the acceleration applied over ``[t_k, t_(k+1)]``.

        Raises
        ------
        ValueError
            If ``r`` or ``r_dot`` is not finite, or ``dt`` is not a finite positive time
            (ParameterError); the state is left unchanged.
        """
        if dt != self._T:
            self._set_period(dt)
        if not (math.isfinite(r) and math.isfinite(r_dot)):
            raise ValueError(f'reference must be finite, got r={r!r}, r_dot={r_dot!r}')
        if self._clamp:
            if r_dot > self._v_max:
                r_dot = self._v_max
            elif r_dot < self._v_min:
                r_dot = self._v_min
        T = self._T
        p = self._p
        q = self._q
        # 1. (eq 33 as read in docs/spec.md §3) y = p − r_k, ẏ = q − ṙ_k, w = y/T + ẏ/2
        y = p - r
        y_dot = q - r_dot
        w = y / T + y_dot / 2.0
        # 2. the braking acceleration b = a⁺ if w > 0 else |a⁻|; z = w/(T·b)
        if w > 0.0:
            b = self._a_max
            Tb = self._T_amax
        else:
            b = self._a_min_abs
            Tb = self._T_amin
        z = w / Tb
        # 3. velocity clamps Z(c⁺), Z(c⁻), γ = min(max(z, −Z(c⁺)), +Z(c⁻)) (velocity bounds)
        c = (self._v_max - r_dot) / self._T_amin
        if c > 0.0:
            n = math.ceil(c)
            z_up = n * (c - (n - 1) / 2.0)
            if z < -z_up:
                z = -z_up
        elif z < 0.0:
            z = 0.0
        c = (r_dot - self._v_min) / self._T_amax
        if c > 0.0:
            n = math.ceil(c)
            z_down = n * (c - (n - 1) / 2.0)
            if z > z_down:
                z = z_down
        elif z > 0.0:
            z = 0.0
        gamma = z
        # 4. braking samples m, ν and the switching-curve velocity v_c = T·b·ν
        if gamma > 0.0:
            m = math.floor((1.0 + math.sqrt(1.0 + 8.0 * gamma)) / 2.0)
            nu = -gamma / m - (m - 1) / 2.0
        elif gamma < 0.0:
            m = math.floor((1.0 + math.sqrt(1.0 - 8.0 * gamma)) / 2.0)
            nu = -gamma / m + (m - 1) / 2.0
        else:
            nu = 0.0
        v_c = T * b * nu
        # 5. Δ = ẏ − v_c, σ = Δ/(T·A): distance from the switching curve, in samples of A
        delta = y_dot - v_c
        if delta >= 0.0:
            A = self._a_min_abs
            sigma = delta / self._T_amin
        else:
            A = self._a_max
            sigma = delta / self._T_amax
        # 6. control law: u_k = −A·tanh(C·σ) (eq 32, law tanh) or −A·clip(σ, −1, 1) (sat)
        if self._use_tanh:
            u = -A * math.tanh(self._gain * sigma)
        elif sigma > 1.0:
            u = -A
        elif sigma < -1.0:
            u = A
        else:
            u = -A * sigma
        # 7. output (p_k, q_k, u_k), then the double integrator of eq 31
        self._p = p + T * q + T * T * u / 2.0
        self._q = q + T * u
        return PlannedPoint(p, q, u)
