# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Command-filtered backstepping with prescribed performance (paper section 3.3, docs/spec.md §4).

One core serves the three controllers of the paper (:mod:`ehs_controller.variants`); only
``ControllerParams.ppc`` and what the caller feeds in differ. Per sample ``t_k``:

- ``ε1 = x1 − x1d``.
- PPC (eqs 34-45): ``ρ``, ``ρ'`` (eq 34), ``λ = ε1/ρ``, ``z1 = ½·ln((λ + v̲)/(v̄ − λ))``
  (eq 39), ``ζ = (1/(2ρ))·(1/(v̄ − λ) + 1/(λ + v̲))`` (eq 41), ``s1 = z1``,
  ``α1 = ẋ1d + ε1·ρ'/ρ − k1·z1/ζ`` (eq 45).
  Without PPC: ``s1 = ε1``, ``ζ = 1``, ``α1 = ẋ1d − k1·ε1``.
- ``v1 = s1 − ξ1`` (eq 42); ``x2c' = (α1 − x2c)/Tf``;
  ``α2 = −f2(x̂2) − d̂1 + x2c' − ζ·v1 − k2·(x̂2 − x2c)`` (eq 51); ``x3c' = (α2 − x3c)/Tf``.
- ``e3 = x3 − x3c`` (eq 53);
  ``N = −f3(x̂2, x3) − d̂2 + x3c' − (x̂2 − x2c − ξ2) − k3·e3``; ``u = N/g3(x3, sgn N)``
  (eq 58; ``g3 > 0`` so ``sgn u = sgn N`` resolves the implicit sign).
- ``ξ1' = −k1·ξ1 + ζ·(x2c − α1) + ζ·ξ2`` (eq 43), ``ξ2' = −k2·ξ2 + (x3c − α2) + ξ3`` (eq 47),
  ``ξ3 ≡ 0`` (eq 55 with ``ξ3(0) = 0``).

Initial conditions: ``ξ1 = ξ2 = 0``, ``x2c = α1`` and ``x3c = α2`` at the first sample after
:meth:`~BacksteppingController.reset` (so ``x2c'(0) = x3c'(0) = 0``, as in the paper).

Discretisation: the states run over ``[t_(k−1), t_k]`` with the ``α1``, ``α2`` and ``ζ`` of
sample ``k−1`` held, by the exact solution of the linear filter/compensator system
(:mod:`ehs_controller.discretisation`): ``x_c ← α + (x_c − α)·e^(−dt/Tf)``, and the ξ's
with the exponentially decaying filter errors as inputs. Forward Euler with ``Tf = dt`` would
make each filter a one-sample delay (docs/spec.md §4). ``x_c'`` in ``α2`` and ``N`` is the filter
equation evaluated at ``t_k``. The advance is made when sample ``k`` arrives, over ``dt =
t_k − t_(k−1)``, the interval that really passed: a real-time loop does not know when its
next sample will come (after a gap of several periods the next one normally comes after
one), so advancing at the end of a step over a guessed interval would leave the states at
the wrong instant around every gap. With ``dt = T`` throughout (lockstep, offline) the
numbers are the same either way.

Time origin: ``ρ(t)`` is evaluated at ``t − t_first``, ``t_first`` the time of the first step
after reset (0 in the paper's scenarios), so wall-clock stamps work as well.

The funnel arithmetic is that of :mod:`ehs_controller.funnel`, written out inline in
:meth:`~BacksteppingController.step` (``test_funnel.py`` checks they agree bit for bit).

Funnel (docs/spec.md §4): λ is saturated ``lambda_margin·(v̲ + v̄)`` inside ``(−v̲, v̄)`` and each
sample that needed it is counted in ``funnel_violations``. With PPC, ``ε1·ρ'/ρ`` in ``α1``
uses the saturated ``λ·ρ'`` (the error as the saturated funnel sees it), so every PPC term is
bounded. Policy ``'restart'`` (see :class:`~ehs_controller.params.ControllerParams`) restarts
``ρ`` instead, as soon as ``|λ|`` passes ``restart_threshold`` of the funnel. Without PPC the
same funnel (the paper's ``ρ(t)``, never restarted) is only monitored: λ, violations and the
maximum ratio are reported for comparison.

Safety: if any input is NaN/inf (or ``dt ≤ 0``) :meth:`step` returns 0.0, counts it in
``invalid_inputs`` and leaves the state untouched (finiteness is checked on the sum of the
inputs, so finite inputs whose sum overflows, > 1e308, also count as invalid). A non-finite
result from finite inputs returns 0.0, counts ``nonfinite_outputs`` and keeps the old state.
The output is therefore always a finite float.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from ehs_controller.discretisation import CompensatorCoefficients, compensator_coefficients
from ehs_controller.funnel import funnel_bounds
from ehs_controller.params import ControllerParams
from ehs_runtime.errors import ParameterError
from ehs_runtime.model import ModelParams, f2, f3, g3_clamped

__all__ = ['BacksteppingController', 'ControllerDiagnostics']

_exp = math.exp
_log = math.log
_isfinite = math.isfinite


@dataclass(frozen=True)
class ControllerDiagnostics:
    """Snapshot of the controller's counters and last values (for /diagnostics).

    Attributes
    ----------
    steps : int
        Samples that produced a command from valid inputs.
    funnel_violations : int
        Samples whose ``λ = ε1/ρ`` was outside the saturation interval (saturated under PPC,
        only monitored without PPC).
    funnel_restarts : int
        Funnel restarts (policy ``'restart'``).
    invalid_inputs : int
        Steps with NaN/inf inputs or ``dt ≤ 0`` (returned 0.0).
    nonfinite_outputs : int
        Steps whose result was not finite despite finite inputs (returned 0.0).
    g3_clamps : int
        Samples where the square-root argument of ``g3`` hit the model's floor.
    output_clamps : int
        Samples where ``|u|`` was clipped to ``u_limit``.
    max_funnel_ratio : float
        Maximum of ``ε1/(v̄ρ)`` (``ε1 ≥ 0``) or ``−ε1/(v̲ρ)`` (``ε1 < 0``) so far.
    epsilon1, rho, rho_dot, lambda_, z1, zeta : float
        Last ``ε1`` [rad], ``ρ`` [rad], ``ρ'`` [rad/s], λ (saturated under PPC), ``z1`` and
        ``ζ`` [1/rad] (``z1 = ε1``, ``ζ = 1`` without PPC).
    x2c, x3c, xi1, xi2 : float
        Filter and compensator states at the last sample.
    u : float
        Last output [V].
    """

    steps: int
    funnel_violations: int
    funnel_restarts: int
    invalid_inputs: int
    nonfinite_outputs: int
    g3_clamps: int
    output_clamps: int
    max_funnel_ratio: float
    epsilon1: float
    rho: float
    rho_dot: float
    lambda_: float
    z1: float
    zeta: float
    x2c: float
    x3c: float
    xi1: float
    xi2: float
    u: float


#: The :class:`ControllerDiagnostics` fields the controller keeps as public attributes (the
#: filter and compensator states come from :attr:`BacksteppingController.state`).
_KEPT_AS_ATTRIBUTES = tuple(
    f.name for f in fields(ControllerDiagnostics) if f.name not in ('x2c', 'x3c', 'xi1', 'xi2')
)


class BacksteppingController:
    """PPC command-filtered backstepping controller (eqs 34-58) and its no-PPC baselines.

    Parameters
    ----------
    model : ModelParams
        Nominal model (Table 1) for ``f2``, ``f3`` and ``g3``.
    params : ControllerParams
        Gains, filter and funnel.

    Notes
    -----
    Counters and last values are public attributes (read them, do not write them); see
    :class:`ControllerDiagnostics` for their meaning, or call :meth:`diagnostics`.
    """

    def __init__(self, model: ModelParams, params: ControllerParams) -> None:
        if not isinstance(model, ModelParams):
            raise ParameterError(f'model must be a ModelParams, got {type(model).__name__}')
        if not isinstance(params, ControllerParams):
            raise ParameterError(f'params must be a ControllerParams, got {type(params).__name__}')
        self.model = model
        self._configure(params)
        self.reset()

    def _configure(self, params: ControllerParams) -> None:
        self.params = params
        self._lam_low, self._lam_high = funnel_bounds(
            params.v_lower, params.v_upper, params.lambda_margin
        )
        self._restart = params.ppc and params.funnel_policy == 'restart'
        # Restart before the edge (the saturation interval, if that is narrower).
        self._restart_low = max(self._lam_low, -params.restart_threshold * params.v_lower)
        self._restart_high = min(self._lam_high, params.restart_threshold * params.v_upper)
        self._inv_tf = 1.0 / params.Tf
        self._coeff: CompensatorCoefficients | None = None

    def set_params(self, params: ControllerParams) -> None:
        """Use new gains from the next :meth:`step` on (its advance from the last sample
        included), keeping every state and counter.

        Only the fields of :meth:`ControllerParams.runtime_fields` may differ (the gains,
        ``Tf``, ``u_limit``, the restart fractions); the funnel and the policy are fixed for
        a run. The filter states carry over, so the command stays continuous in them.

        Raises
        ------
        ParameterError
            If another field differs.
        """
        if not isinstance(params, ControllerParams):
            raise ParameterError(f'params must be a ControllerParams, got {type(params).__name__}')
        old = self.params.as_dict()
        fixed = [
            name
            for name, value in params.as_dict().items()
            if value != old[name] and name not in ControllerParams.runtime_fields()
        ]
        if fixed:
            raise ParameterError(f'{", ".join(fixed)} cannot change while the controller runs')
        self._configure(params)

    def reset(self) -> None:
        """Forget all state: the next :meth:`step` is sample 0 (ξ = 0, x_c = α, ρ = ρ0)."""
        self._started = False
        self._t_origin = 0.0
        self._rho_start = self.params.rho0
        self._restart_requested = False
        self._x2c = self._x3c = self._xi1 = self._xi2 = 0.0
        self._alpha1 = self._alpha2 = 0.0
        self._zeta_held = 1.0
        self.steps = self.funnel_violations = self.funnel_restarts = 0
        self.invalid_inputs = self.nonfinite_outputs = self.g3_clamps = self.output_clamps = 0
        self.max_funnel_ratio = 0.0
        self.epsilon1, self.rho, self.rho_dot, self.lambda_ = 0.0, self.params.rho0, 0.0, 0.0
        self.z1, self.zeta, self.u = 0.0, 1.0, 0.0

    def request_funnel_restart(self) -> bool:
        """Announce a new setpoint: under policy ``'restart'`` (with PPC) the funnel restarts
        at the next :meth:`step`, from ``max(ρ0, |ε1|/(restart_fill·v))`` at its time.

        Returns
        -------
        bool
            Whether the request will have an effect (False for ``'fixed'`` or without PPC).
        """
        if self._restart:
            self._restart_requested = True
        return self._restart

    @property
    def state(self) -> tuple[float, float, float, float]:
        """``(x2c, x3c, ξ1, ξ2)`` at the last sample (all 0 before the first step); the next
        :meth:`step` advances them over its ``dt`` before it uses them."""
        return self._x2c, self._x3c, self._xi1, self._xi2

    def coefficients(self, dt: float) -> CompensatorCoefficients:
        """Exact one-period transition coefficients for period ``dt`` (cached)."""
        coeff = self._coeff
        if coeff is None or coeff.dt != dt:
            p = self.params
            coeff = compensator_coefficients(p.k1, p.k2, p.Tf, dt)
            self._coeff = coeff
        return coeff

    def step(
        self,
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
        """Advance the internal states from the previous sample over ``dt``, then the valve
        command for sample ``t_k``.

        Parameters
        ----------
        t : float
            Sample time ``t_k`` [s].
        x1d, x1d_dot : float
            Tracked position [rad] and velocity [rad/s] (planner output or raw reference).
        x1 : float
            Measured position [rad].
        x2_hat : float
            Estimated velocity [rad/s].
        x3 : float
            ``Dm·P_L/J`` [rad/s²], measured (or ``x̂3`` for SESO-BC).
        d1_hat, d2_hat : float
            Estimated lumped disturbances [rad/s², rad/s³].
        dt : float
            Time since the previous sample, ``t_k − t_(k−1)`` [s] (the states advance over
            it first; not used at the first sample after :meth:`reset`, but checked).

        Returns
        -------
        float
            ``u`` [V] (eq 58), always finite; 0.0 for invalid inputs.
        """
        # Safety (docs/spec.md §4): NaN/inf inputs or dt ≤ 0 leave the state untouched, u = 0.
        if not (
            _isfinite(t + x1d + x1d_dot + x1 + x2_hat + x3 + d1_hat + d2_hat + dt) and dt > 0.0
        ):
            self.invalid_inputs += 1
            self.u = 0.0
            return 0.0
        p = self.params
        started = self._started
        if not started:
            self._t_origin = t

        # ε1 = x1 − x1d; ρ, ρ' of eq 34 at τ = time since the origin or the last restart (≥ 0).
        # Eqs 34, 39, 41 are ehs_controller.funnel's, inline for speed (test_funnel.py: bit-equal).
        e1 = x1 - x1d
        tau = t - self._t_origin
        if tau < 0.0:
            tau = 0.0
        rho_inf = p.rho_inf
        decay = (self._rho_start - rho_inf) * _exp(-p.phi * tau)
        rho = decay + rho_inf
        rho_dot = -p.phi * decay
        lam = e1 / rho
        low = self._lam_low
        high = self._lam_high
        if self._restart and (
            self._restart_requested or lam > self._restart_high or lam < self._restart_low
        ):
            rho, rho_dot, lam = self._restart_funnel(t, e1)
        ratio = lam / p.v_upper if lam >= 0.0 else -lam / p.v_lower
        if ratio > self.max_funnel_ratio:
            self.max_funnel_ratio = ratio
        ppc = p.ppc
        # Funnel, eq 36: λ saturated inside (−v̲, v̄) under PPC, counted (docs/spec.md §4).
        if lam > high or lam < low:
            self.funnel_violations += 1
            if ppc:
                lam = high if lam > high else low

        k1 = p.k1
        if ppc:
            vl = p.v_lower
            vu = p.v_upper
            z1 = 0.5 * _log((lam + vl) / (vu - lam))  # eq 39
            zeta = (0.5 / rho) * (1.0 / (vu - lam) + 1.0 / (lam + vl))  # eq 41
            s1 = z1
            alpha1 = x1d_dot + lam * rho_dot - k1 * z1 / zeta  # eq 45, ε1·ρ'/ρ = λ·ρ'
        else:  # no PPC: s1 = ε1, ζ = 1, α1 = ẋ1d − k1·ε1
            z1 = e1
            zeta = 1.0
            s1 = e1
            alpha1 = x1d_dot - k1 * e1

        if started:
            # Exact transition over [t_(k-1), t_k], α1, α2, ζ of sample k−1 held: ξ1 (eq 43), ξ2
            # (eq 47, ξ3 ≡ 0 by eq 55), filters Tf·x_c' + x_c = α (ehs_controller.discretisation).
            c = self._coeff
            if c is None or c.dt != dt:
                c = self.coefficients(dt)
            held_alpha1 = self._alpha1
            held_alpha2 = self._alpha2
            w1 = self._x2c - held_alpha1
            w2 = self._x3c - held_alpha2
            xi2_prev = self._xi2
            xi1 = c.xi1_decay * self._xi1 + self._zeta_held * (
                c.xi1_from_xi2 * xi2_prev + c.xi1_from_w1 * w1 + c.xi1_from_w2 * w2
            )
            xi2 = c.xi2_decay * xi2_prev + c.xi2_from_w2 * w2
            decay_f = c.filter_decay
            x2c = held_alpha1 + decay_f * w1
            x3c_advanced = held_alpha2 + decay_f * w2
        else:  # sample 0: ξ = 0, x2c = α1, x3c = α2
            xi1 = xi2 = 0.0
            x2c = alpha1
            x3c_advanced = 0.0

        # α2 (eq 51) with v1 = s1 − ξ1 (eq 42) and the filter equation x2c' = (α1 − x2c)/Tf.
        inv_tf = self._inv_tf
        model = self.model
        x2c_dot = (alpha1 - x2c) * inv_tf
        e2 = x2_hat - x2c
        alpha2 = -f2(x2_hat, model) - d1_hat + x2c_dot - zeta * (s1 - xi1) - p.k2 * e2  # eq 51
        x3c = x3c_advanced if started else alpha2
        x3c_dot = (alpha2 - x3c) * inv_tf
        # u = N/g3(x3, sgn N) (eq 58) with e3 = x3 − x3c (eq 53), x3c' = (α2 − x3c)/Tf.
        n = (
            -f3(x2_hat, x3, model) - d2_hat + x3c_dot - (e2 - xi2) - p.k3 * (x3 - x3c)
        )  # eq 58, numerator
        g, clamped = g3_clamped(x3, n, model)
        u = n / g
        limit = p.u_limit  # symmetric clip of u (inf: none)
        clipped = False
        if u > limit:
            u = limit
            clipped = True
        elif u < -limit:
            u = -limit
            clipped = True

        # Safety (docs/spec.md §4): a non-finite result keeps the old state and returns 0.
        if not _isfinite(u + xi1 + xi2 + x2c + x3c + alpha1 + alpha2 + zeta + z1):
            self.nonfinite_outputs += 1
            self.u = 0.0
            return 0.0

        # The states at t_k and what is held until the next sample.
        self._started = True
        self._xi1 = xi1
        self._xi2 = xi2
        self._x2c = x2c
        self._x3c = x3c
        self._alpha1 = alpha1
        self._alpha2 = alpha2
        self._zeta_held = zeta
        self.epsilon1 = e1  # the last values (plain stores, for speed)
        self.rho = rho
        self.rho_dot = rho_dot
        self.lambda_ = lam
        self.steps += 1
        if clamped:
            self.g3_clamps += 1
        if clipped:
            self.output_clamps += 1
        self.z1 = z1
        self.zeta = zeta
        self.u = u
        return u

    def _restart_funnel(self, t: float, e1: float) -> tuple[float, float, float]:
        """Restart ρ at ``t`` so that ``ε1`` fills ``restart_fill`` of the funnel."""
        p = self.params
        side = p.v_upper if e1 >= 0.0 else p.v_lower
        rho_start = max(p.rho0, abs(e1) / (p.restart_fill * side))
        self._t_origin = t
        self._rho_start = rho_start
        self._restart_requested = False
        self.funnel_restarts += 1
        return rho_start, -p.phi * (rho_start - p.rho_inf), e1 / rho_start

    def diagnostics(self) -> ControllerDiagnostics:
        """Counters and the last sample's values."""
        x2c, x3c, xi1, xi2 = self.state
        kept = {name: getattr(self, name) for name in _KEPT_AS_ATTRIBUTES}
        return ControllerDiagnostics(**kept, x2c=x2c, x3c=x3c, xi1=xi1, xi2=xi2)
