# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The three estimators the controllers use, behind one API (docs/interfaces.md).

- :class:`EsmoLeso` (proposed controller): ESMO (eq 12) + LESO (eq 24).
- :class:`DesoLeso` (DESO-BC): linear third-order mechanical ESO + LESO (eq 24).
- :class:`SesoEstimator` (SESO-BC): one fourth-order ESO from ``x1`` only; ``d1_hat = 0``,
  ``x3_hat`` and ``d2_hat`` are its own estimates.

Every estimator is ``reset(x1, x3)`` once with the first sample ``y_0`` and then
``step(x1, x3, u_prev, dt)`` at each sample ``k ≥ 1`` with ``y_k`` and the command applied
over ``[t_(k−1), t_k]``. It keeps ``y_(k−1)`` itself and integrates its observer ODEs over the
interval with RK4 sub-steps (stiffness: see :mod:`ehs_observers.params`). With
``interpolate`` (default, docs/spec.md §2 convention) ``x1`` and ``x3`` are linear between
``y_(k−1)`` and ``y_k`` inside the interval; otherwise ``y_(k−1)`` is held. Measured on the
true plant under ``u = 1 + 0.5·sin(2πt)`` V with the eq-60 disturbances (t in [1, 10] s),
holding instead of interpolating multiplies the RMS velocity error by 129 (EsmoLeso:
2.8e-3 → 0.36 rad/s), 6.7 (DesoLeso: 8.3e-3 → 5.5e-2) and 4.2 (SESO: 2.6e-2 → 0.11); the
LESO's ``d2`` error changes by < 10 % (test_interpolation.py).

An interval longer than the installed period (``ehs_runtime.config.default_period``, 1 ms;
e.g. a missed real-time sample, ``dt = 2·T``) is integrated in :func:`pieces` equal parts of
``substeps`` RK4 steps each, so the RK4 step stays where the gains were made stable
(docs/spec.md §2.7). One step over ``2·T`` with the same 5 sub-steps (400 µs) multiplies the
ESMO's fast error mode by about 290
(docs/notes/2026-realtime-notebook.md). At ``dt ≤ T`` nothing changes.

The mechanical observer and the LESO are integrated as a cascade on the same RK4 grid: the LESO
reads the mechanical observer's stage values of ``x̂2``, which is exactly RK4 on the joint
system (the LESO does not feed back into the mechanical observer).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from ehs_observers.deso import Deso
from ehs_observers.esmo import Esmo
from ehs_observers.leso import Leso
from ehs_observers.params import ObserverParams
from ehs_observers.seso import Seso
from ehs_runtime.config import default_period
from ehs_runtime.errors import ParameterError
from ehs_runtime.model import ModelParams

__all__ = [
    'ESTIMATOR_KINDS',
    'DesoLeso',
    'EsmoLeso',
    'Estimate',
    'Estimator',
    'SesoEstimator',
    'make_estimator',
    'step_switched',
]

ESTIMATOR_KINDS: tuple[str, ...] = ('esmo_leso', 'deso', 'seso')

#: The interval [s] that ``substeps`` RK4 steps cover at most: the installed period, where
#: 5 sub-steps put the ESMO's fastest error pole (≈ −9000 1/s) at ``|R(hλ)| ≤ 0.29``
#: (docs/spec.md §2.7; 400 µs sub-steps give ≈ 3.1).
MAX_INTERVAL = default_period()


def pieces(dt: float) -> int:
    """Equal parts of an interval ``dt`` [s], each at most :data:`MAX_INTERVAL` long."""
    return max(1, math.ceil(dt / MAX_INTERVAL * (1.0 - 1e-9)))


class Estimate(NamedTuple):
    """Estimates at one sample: ``x̂1`` [rad], ``x̂2`` [rad/s], ``d̂1`` [rad/s²],
    ``x̂3`` [rad/s²], ``d̂2`` [rad/s³]."""

    x1_hat: float
    x2_hat: float
    d1_hat: float
    x3_hat: float
    d2_hat: float


def _check_step(x1: float, x3: float, u_prev: float, dt: float) -> None:
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ValueError(f'dt must be positive and finite, got {dt!r}')
    if not (math.isfinite(x1) and math.isfinite(x3) and math.isfinite(u_prev)):
        raise ValueError(f'non-finite estimator input: x1={x1!r}, x3={x3!r}, u={u_prev!r}')


class _Estimator:
    """What every estimator keeps besides its observers: the interpolation switch, whether
    it was reset, ``x1`` of the last sample, and the observer whose ``g3`` clamps it
    reports (``clamping``)."""

    __slots__ = ('_clamping', '_interpolate', '_ready', '_x1')

    def __init__(self, params: ObserverParams, clamping: Leso | Seso) -> None:
        self._clamping = clamping
        self._interpolate = params.interpolate
        self._ready = False
        self._x1 = 0.0

    @property
    def clamp_count(self) -> int:
        """Intervals in which ``g3``'s root argument was clamped, since :meth:`reset`."""
        return self._clamping.clamp_count


class _MechanicalPlusLeso(_Estimator):
    """A mechanical observer (``x̂1, x̂2, d̂1``, of class ``mechanical``) cascaded into the
    LESO (``x̂3, d̂2``).

    Parameters
    ----------
    model : nominal model.
    params : observer parameters.
    """

    kind = ''
    mechanical: type[Esmo | Deso]
    __slots__ = ('_leso', '_mech', '_x3')

    def __init__(self, model: ModelParams, params: ObserverParams) -> None:
        self._mech = self.mechanical(model, params)
        self._leso = Leso(model, params)
        super().__init__(params, self._leso)
        self._x3 = 0.0

    def estimate(self) -> Estimate:
        """The current estimates (those returned by the last reset/step)."""
        m = self._mech
        q = self._leso
        return Estimate(m.x1_hat, m.x2_hat, m.xe1_hat, q.x3_hat, q.xe2_hat)

    def reset(self, x1: float, x3: float) -> Estimate:
        """Initialise from ``y_0``: ``x̂1 = x1``, ``x̂3 = x3``, velocity and disturbances 0."""
        if not (math.isfinite(x1) and math.isfinite(x3)):
            raise ValueError(f'non-finite estimator input: x1={x1!r}, x3={x3!r}')
        self._mech.reset(x1)
        self._leso.reset(x3)
        self._x1 = float(x1)
        self._x3 = float(x3)
        self._ready = True
        return self.estimate()

    def step(self, x1: float, x3: float, u_prev: float, dt: float) -> Estimate:
        """Advance from ``t_(k−1)`` to ``t_k``.

        Parameters
        ----------
        x1, x3 : measurements at ``t_k`` [rad, rad/s²].
        u_prev : command applied over ``[t_(k−1), t_k]`` [V].
        dt : ``t_k − t_(k−1)`` [s].

        Returns
        -------
        Estimate
            The estimates at ``t_k``.

        Raises
        ------
        ValueError
            On a non-finite input or ``dt`` (the state is left untouched).
        RuntimeError
            Before the first :meth:`reset`.
        """
        if not self._ready:
            raise RuntimeError('estimator.reset(x1, x3) must be called with the first sample')
        _check_step(x1, x3, u_prev, dt)
        n = pieces(dt)
        if n > 1:  # a long interval: n parts on the same linear measurements
            x1_0, x3_0 = self._x1, self._x3
            for i in range(1, n):
                f = i / n
                self._advance(x1_0 + f * (x1 - x1_0), x3_0 + f * (x3 - x3_0), u_prev, dt / n)
            return self._advance(x1, x3, u_prev, dt / n)
        return self._advance(x1, x3, u_prev, dt)

    def _advance(self, x1: float, x3: float, u_prev: float, dt: float) -> Estimate:
        x1_0 = self._x1
        x3_0 = self._x3
        if self._interpolate:
            x1_1 = x1
            x3_1 = x3
        else:
            x1_1 = x1_0
            x3_1 = x3_0
        m = self._mech
        q = self._leso
        m.advance(x1_0, x1_1, x3_0, x3_1, dt)
        q.advance(x3_0, x3_1, u_prev, dt, m.stage_x2)
        self._x1 = x1
        self._x3 = x3
        return Estimate(m.x1_hat, m.x2_hat, m.xe1_hat, q.x3_hat, q.xe2_hat)


class EsmoLeso(_MechanicalPlusLeso):
    """ESMO (eq 12, tanh of Remark 1) + LESO (eq 24): the proposed controller's estimator
    (``EsmoLeso(model, params)``)."""

    kind = 'esmo_leso'
    mechanical = Esmo
    __slots__ = ()


class DesoLeso(_MechanicalPlusLeso):
    """Linear third-order mechanical ESO + LESO (eq 24): DESO-BC's estimator
    (``DesoLeso(model, params)``)."""

    kind = 'deso'
    mechanical = Deso
    __slots__ = ()


class SesoEstimator(_Estimator):
    """Fourth-order ESO from ``x1`` only: SESO-BC's estimator.

    ``x3`` is used only by :meth:`reset` (initial ``x̂3``); :meth:`step` ignores it.

    Parameters
    ----------
    model : nominal model.
    params : observer parameters.
    """

    kind = 'seso'
    __slots__ = ('_seso',)

    def __init__(self, model: ModelParams, params: ObserverParams) -> None:
        self._seso = Seso(model, params)
        super().__init__(params, self._seso)

    def estimate(self) -> Estimate:
        """The current estimates (``d1_hat = 0``, ``d2_hat = x̂4``)."""
        s = self._seso
        return Estimate(s.x1_hat, s.x2_hat, 0.0, s.x3_hat, s.x4_hat)

    def reset(self, x1: float, x3: float) -> Estimate:
        """Initialise from ``y_0``: ``x̂1 = x1``, ``x̂3 = x3``, ``x̂2 = x̂4 = 0``."""
        if not (math.isfinite(x1) and math.isfinite(x3)):
            raise ValueError(f'non-finite estimator input: x1={x1!r}, x3={x3!r}')
        self._seso.reset(x1, x3)
        self._x1 = float(x1)
        self._ready = True
        return self.estimate()

    def step(self, x1: float, x3: float, u_prev: float, dt: float) -> Estimate:
        """Advance from ``t_(k−1)`` to ``t_k`` (same contract as :meth:`EsmoLeso.step`)."""
        if not self._ready:
            raise RuntimeError('estimator.reset(x1, x3) must be called with the first sample')
        _check_step(x1, x3, u_prev, dt)
        s = self._seso
        n = pieces(dt)
        x1_0 = self._x1
        for i in range(1, n + 1):
            x1_i = x1 if i == n else x1_0 + i / n * (x1 - x1_0)
            x1_a = self._x1
            s.advance(x1_a, x1_i if self._interpolate else x1_a, u_prev, dt / n)
            self._x1 = x1_i
        return Estimate(s.x1_hat, s.x2_hat, 0.0, s.x3_hat, s.x4_hat)


Estimator = EsmoLeso | DesoLeso | SesoEstimator

_KINDS: dict[str, type[EsmoLeso] | type[DesoLeso] | type[SesoEstimator]] = {
    'esmo_leso': EsmoLeso,
    'deso': DesoLeso,
    'seso': SesoEstimator,
}


def make_estimator(kind: str, model: ModelParams, params: ObserverParams) -> Estimator:
    """The estimator of a controller variant.

    Parameters
    ----------
    kind : one of :data:`ESTIMATOR_KINDS` (``'esmo_leso'``, ``'deso'``, ``'seso'``).
    model : nominal model (ehs_plant).
    params : observer parameters.

    Raises
    ------
    ParameterError
        On an unknown ``kind``.
    """
    try:
        cls = _KINDS[kind]
    except (KeyError, TypeError):
        raise ParameterError(
            f'unknown estimator kind {kind!r}; expected one of {", ".join(ESTIMATOR_KINDS)}'
        ) from None
    return cls(model, params)


def step_switched(
    estimator: Estimator,
    previous: tuple[float, float],
    x1: float,
    x3: float,
    switch: tuple[float, float, float],
    dt: float,
) -> Estimate:
    """Advance over a period whose valve input switched inside it (``dac_update:
    immediate``): the two constant pieces one after the other.

    Parameters
    ----------
    estimator : the estimator (already reset).
    previous : ``(x1, x3)`` measured at the start of the period.
    x1, x3 : measurements at its end.
    switch : ``(before, after, offset)``: the input [V] before and after the switch and the
        switch's offset [s] after the period's start, in ``(0, dt)``.
    dt : the period [s].

    The measurements at the switch are interpolated linearly, as :meth:`EsmoLeso.step`
    interpolates them inside a step.
    """
    before, after, offset = switch
    if not (math.isfinite(before) and math.isfinite(after)):
        raise ValueError(f'non-finite valve input around a switch: {before!r}, {after!r}')
    if not 0.0 < offset < dt:
        raise ValueError(f'switch offset {offset!r} s lies outside (0, {dt!r})')
    f = offset / dt
    x1_0, x3_0 = previous
    estimator.step(x1_0 + f * (x1 - x1_0), x3_0 + f * (x3 - x3_0), before, offset)
    return estimator.step(x1, x3, after, dt - offset)
