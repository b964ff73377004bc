# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Extended sliding-mode observer of the mechanical subsystem (paper eq 12, Remark 1).

With ``s = tanh((x1 − x̂1)/δ)`` (Remark 1 replaces ``sign`` by ``tanh``):

- ``x̂1' = x̂2 + ℓ1·s``
- ``x̂2' = x3 + f2(x̂2) + x̂e1 + 2·ω1·ℓ1·s``
- ``x̂e1' = ω1²·ℓ1·s``

``x̂e1`` estimates ``d1`` (eq 11); ``x1`` (encoder) and ``x3`` (pressures) are measured.

Discretisation. The observer ODE is integrated over each sample interval ``[t_(k−1), t_k]``
with ``substeps`` classical RK4 steps, ``x1`` and ``x3`` linearly interpolated between the two
samples (the caller passes equal end points to hold ``y_(k−1)`` instead). It is stiff: inside
the boundary layer the injection gain is ``L = ℓ1/δ`` (1e4 1/s), which puts an error pole near
−9000 1/s (−7700 ± 1900j near zero speed, where ``∂f2/∂x2`` reaches −5450 1/s); see
:mod:`ehs_observers.params` for the sub-step count. A held (staircase) ``x1`` is followed by
``x̂1`` within ~0.1 ms, so its jumps are injected into ``x̂2`` at every sample; interpolation
removes that ripple: on the true plant under ``u = 1 + 0.5·sin(2πt)`` V with the eq-60
disturbances (t in [1, 10] s), the RMS velocity error is 2.8e-3 rad/s interpolated against
0.36 rad/s held, the RMS ``d1`` error 3.8 against 84 rad/s².

Every RK4 stage value of ``x̂2`` is stored in :attr:`Esmo.stage_x2` (4 per sub-step) so that a
cascaded LESO integrated on the same grid (:meth:`ehs_observers.leso.Leso.advance`) gives
exactly the RK4 solution of the joint ESMO + LESO system.
"""

from __future__ import annotations

import math

from ehs_observers.params import ObserverParams
from ehs_plant.model import ModelParams

__all__ = ['Esmo']


class Esmo:
    """ESMO of eq 12 with the ``tanh`` boundary layer of Remark 1.

    Parameters
    ----------
    model : nominal model (``f2`` of eq 4).
    params : observer parameters (``omega1``, ``ell1``, ``delta``, ``substeps``).

    Attributes
    ----------
    x1_hat, x2_hat, xe1_hat : the estimates of ``x1`` [rad], ``x2`` [rad/s], ``d1`` [rad/s²].
    stage_x2 : the ``x̂2`` of every RK4 stage of the last :meth:`advance` (4 per sub-step).
    """

    __slots__ = (
        '_afj',
        '_bj',
        '_fg',
        '_inv_delta',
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
        w = params.omega1
        ell = params.ell1
        self._k1 = ell
        self._k2 = 2.0 * w * ell
        self._k3 = w * w * ell
        self._inv_delta = 1.0 / params.delta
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
        """Injection gains ``(ℓ1, 2·ω1·ℓ1, ω1²·ℓ1)`` multiplying ``s`` in eq 12."""
        return self._k1, self._k2, self._k3

    @property
    def linear_gains(self) -> tuple[float, float, float]:
        """Gains on ``e1 = x1 − x̂1`` of eq 12 linearised inside the boundary layer
        (``tanh(e1/δ) ≈ e1/δ``): ``(ℓ1/δ, 2·ω1·ℓ1/δ, ω1²·ℓ1/δ)``."""
        d = self._inv_delta
        return self._k1 * d, self._k2 * d, self._k3 * d

    def reset(self, x1: float) -> None:
        """``x̂1 = x1``, ``x̂2 = x̂e1 = 0``."""
        self.x1_hat = float(x1)
        self.x2_hat = 0.0
        self.xe1_hat = 0.0

    def derivative(
        self, x1: float, x3: float, x1_hat: float, x2_hat: float, xe1_hat: float
    ) -> tuple[float, float, float]:
        """Right-hand side of eq 12 (tanh form) at measurements ``x1``, ``x3``.

        Returns
        -------
        tuple of float
            ``(x̂1', x̂2', x̂e1')`` [rad/s, rad/s², rad/s³].
        """
        s = math.tanh((x1 - x1_hat) * self._inv_delta)
        f2 = -self._bj * x2_hat - self._afj * math.tanh(self._fg * x2_hat)
        return (
            x2_hat + self._k1 * s,
            x3 + f2 + xe1_hat + self._k2 * s,
            self._k3 * s,
        )

    def advance(self, x1_0: float, x1_1: float, x3_0: float, x3_1: float, dt: float) -> None:
        """Integrate eq 12 over one interval of length ``dt`` [s] (RK4, ``substeps`` steps).

        ``x1`` and ``x3`` are linear in time from ``(x1_0, x3_0)`` at the start to
        ``(x1_1, x3_1)`` at the end; pass ``x1_1 = x1_0``, ``x3_1 = x3_0`` to hold them.
        This is :meth:`derivative` under classical RK4, written out on locals (hot path).
        """
        n = self._n
        h = dt / n
        h2 = 0.5 * h
        h6 = h / 6.0
        k1 = self._k1
        k2 = self._k2
        k3 = self._k3
        inv_d = self._inv_delta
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
            s = tanh((ya - p1) * inv_d)
            a1 = p2 + k1 * s
            a2 = za - bj * p2 - afj * tanh(fg * p2) + pe + k2 * s
            ae = k3 * s
            buf[j] = p2
            # stage 2 at the midpoint
            q1 = p1 + h2 * a1
            q2 = p2 + h2 * a2
            qe = pe + h2 * ae
            s = tanh((ym - q1) * inv_d)
            b1 = q2 + k1 * s
            b2 = zm - bj * q2 - afj * tanh(fg * q2) + qe + k2 * s
            be = k3 * s
            buf[j + 1] = q2
            # stage 3 at the midpoint
            q1 = p1 + h2 * b1
            q2 = p2 + h2 * b2
            qe = pe + h2 * be
            s = tanh((ym - q1) * inv_d)
            c1 = q2 + k1 * s
            c2 = zm - bj * q2 - afj * tanh(fg * q2) + qe + k2 * s
            ce = k3 * s
            buf[j + 2] = q2
            # stage 4 at the sub-step end
            q1 = p1 + h * c1
            q2 = p2 + h * c2
            qe = pe + h * ce
            s = tanh((ye - q1) * inv_d)
            d1 = q2 + k1 * s
            d2 = ze - bj * q2 - afj * tanh(fg * q2) + qe + k2 * s
            de = k3 * s
            buf[j + 3] = q2
            j += 4
            p1 += h6 * (a1 + 2.0 * (b1 + c1) + d1)
            p2 += h6 * (a2 + 2.0 * (b2 + c2) + d2)
            pe += h6 * (ae + 2.0 * (be + ce) + de)
        self.x1_hat = p1
        self.x2_hat = p2
        self.xe1_hat = pe
