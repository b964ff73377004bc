# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""DESO-BC's mechanical observer: a standard linear third-order ESO (docs/spec.md §2).

It replaces the ESMO of eq 12 by linear injection of ``e = x1 − x̂1`` with the bandwidth
parametrisation (error poles of the chain of integrators at −ω, triple):

- ``x̂1' = x̂2 + 3ω·e``
- ``x̂2' = x3 + f2(x̂2) + x̂e1 + 3ω²·e``
- ``x̂e1' = ω³·e``

``x3`` (measured) and ``f2(x̂2)`` are known inputs; ``x̂e1`` estimates ``d1``. The friction
slope ``∂f2/∂x2`` (down to −5450 1/s near zero speed) moves the poles: the error
characteristic polynomial is ``s³ + (3ω − a)·s² + 3ω·(ω − a)·s + ω³`` with ``a = ∂f2/∂x2``.

Discretisation: as :mod:`ehs_observers.esmo` (RK4, ``substeps`` steps per interval, ``x1``
and ``x3`` linearly interpolated or held, stage values of ``x̂2`` kept for the cascaded LESO).
The fastest pole (≈ −5300 1/s at ``a = −5450``) needs at least 2 RK4 sub-steps per 1 ms.
"""

from __future__ import annotations

import math

from ehs_observers.params import ObserverParams
from ehs_plant.model import ModelParams

__all__ = ['Deso']


class Deso:
    """Linear third-order ESO of the mechanical subsystem (DESO-BC baseline).

    Parameters
    ----------
    model : nominal model (``f2`` of eq 4).
    params : observer parameters (``omega_deso``, ``substeps``).

    Attributes
    ----------
    x1_hat, x2_hat, xe1_hat : the estimates of ``x1`` [rad], ``x2`` [rad/s], ``d1`` [rad/s²].
    stage_x2 : the ``x̂2`` of every RK4 stage of the last :meth:`advance` (4 per sub-step).
    """

    __slots__ = (
        '_afj',
        '_bj',
        '_fg',
        '_k1',
        '_k2',
        '_k3',
        '_n',
        'stage_x2',
        'x1_hat',
        'x2_hat',
        'xe1_hat',
    )

    def __init__(self, model: ModelParams, params: ObserverParams) -> None:
        w = params.omega_deso
        self._k1 = 3.0 * w
        self._k2 = 3.0 * w * w
        self._k3 = w * w * w
        self._bj = model.b_over_j
        self._afj = model.af_over_j
        self._fg = model.friction_gain
        self._n = params.substeps
        self.stage_x2 = [0.0] * (4 * params.substeps)
        self.x1_hat = 0.0
        self.x2_hat = 0.0
        self.xe1_hat = 0.0

    @property
    def gains(self) -> tuple[float, float, float]:
        """Gains ``(3ω, 3ω², ω³)`` on ``e = x1 − x̂1``."""
        return self._k1, self._k2, self._k3

    def reset(self, x1: float) -> None:
        """``x̂1 = x1``, ``x̂2 = x̂e1 = 0``."""
        self.x1_hat = float(x1)
        self.x2_hat = 0.0
        self.xe1_hat = 0.0

    def derivative(
        self, x1: float, x3: float, x1_hat: float, x2_hat: float, xe1_hat: float
    ) -> tuple[float, float, float]:
        """Right-hand side of the linear ESO at measurements ``x1``, ``x3``.

        Returns
        -------
        tuple of float
            ``(x̂1', x̂2', x̂e1')`` [rad/s, rad/s², rad/s³].
        """
        e = x1 - x1_hat
        f2 = -self._bj * x2_hat - self._afj * math.tanh(self._fg * x2_hat)
        return x2_hat + self._k1 * e, x3 + f2 + xe1_hat + self._k2 * e, self._k3 * e

    def advance(self, x1_0: float, x1_1: float, x3_0: float, x3_1: float, dt: float) -> None:
        """Integrate the ESO over one interval of length ``dt`` [s] (RK4, ``substeps`` steps).

        ``x1`` and ``x3`` are linear in time between the given end points (equal end points
        hold them). This is :meth:`derivative` under classical RK4, written out on locals.
        """
        n = self._n
        h = dt / n
        h2 = 0.5 * h
        h6 = h / 6.0
        k1 = self._k1
        k2 = self._k2
        k3 = self._k3
        bj = self._bj
        afj = self._afj
        fg = self._fg
        tanh = math.tanh
        buf = self.stage_x2
        dx1 = (x1_1 - x1_0) / n
        dx3 = (x3_1 - x3_0) / n
        hx1 = 0.5 * dx1
        hx3 = 0.5 * dx3
        p1 = self.x1_hat
        p2 = self.x2_hat
        pe = self.xe1_hat
        j = 0
        for i in range(n):
            ya = x1_0 + dx1 * i
            ym = ya + hx1
            ye = ya + dx1
            za = x3_0 + dx3 * i
            zm = za + hx3
            ze = za + dx3
            # stage 1 at the sub-step start
            e = ya - p1
            a1 = p2 + k1 * e
            a2 = za - bj * p2 - afj * tanh(fg * p2) + pe + k2 * e
            ae = k3 * e
            buf[j] = p2
            # stage 2 at the midpoint
            q1 = p1 + h2 * a1
            q2 = p2 + h2 * a2
            qe = pe + h2 * ae
            e = ym - q1
            b1 = q2 + k1 * e
            b2 = zm - bj * q2 - afj * tanh(fg * q2) + qe + k2 * e
            be = k3 * e
            buf[j + 1] = q2
            # stage 3 at the midpoint
            q1 = p1 + h2 * b1
            q2 = p2 + h2 * b2
            qe = pe + h2 * be
            e = ym - q1
            c1 = q2 + k1 * e
            c2 = zm - bj * q2 - afj * tanh(fg * q2) + qe + k2 * e
            ce = k3 * e
            buf[j + 2] = q2
            # stage 4 at the sub-step end
            q1 = p1 + h * c1
            q2 = p2 + h * c2
            qe = pe + h * ce
            e = ye - q1
            d1 = q2 + k1 * e
            d2 = ze - bj * q2 - afj * tanh(fg * q2) + qe + k2 * e
            de = k3 * e
            buf[j + 3] = q2
            j += 4
            p1 += h6 * (a1 + 2.0 * (b1 + c1) + d1)
            p2 += h6 * (a2 + 2.0 * (b2 + c2) + d2)
            pe += h6 * (ae + 2.0 * (be + ce) + de)
        self.x1_hat = p1
        self.x2_hat = p2
        self.xe1_hat = pe
