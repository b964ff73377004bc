# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""SESO-BC's observer: one fourth-order ESO from the encoder only (docs/spec.md §2).

With ``e = x1 − x̂1`` and the bandwidth parametrisation (chain-of-integrator error poles at
−ω, quadruple):

- ``x̂1' = x̂2 + 4ω·e``
- ``x̂2' = x̂3 + f2(x̂2) + 6ω²·e``
- ``x̂3' = f3(x̂2, x̂3) + g3(x̂3, u)·u + x̂4 + 4ω³·e``
- ``x̂4' = ω⁴·e``

``x̂4`` estimates ``d2``; there is no ``d1`` state, so ``d1`` is absorbed by ``x̂3`` (in steady
state ``x̂3 ≈ x3 + d1``) and, through ``f3`` and ``g3``, biases ``x̂4``. The pressures are not
used (only the first ``x3`` sample initialises ``x̂3``). ``g3``'s root argument is clamped at
the model's ``sqrt_floor``; :attr:`Seso.clamp_count` counts the intervals where that happened.

Discretisation: RK4, ``substeps`` steps per interval, ``x1`` linearly interpolated (or held),
``u`` held. The friction slope (down to −5450 1/s) and the hydraulic coupling
``∂f3/∂x2 = −4.06e5 1/s²`` move the error poles (fastest ≈ −5000 1/s near zero speed), which
needs at least 2 RK4 sub-steps per 1 ms.
"""

from __future__ import annotations

import math

from ehs_observers.leso import pressure_terms
from ehs_observers.params import ObserverParams
from ehs_plant.model import ModelParams

__all__ = ['Seso']


class Seso:
    """Fourth-order ESO of the whole actuator from ``x1`` only (SESO-BC baseline).

    Parameters
    ----------
    model : nominal model (``f2``, ``f3``, ``g3`` of eq 4).
    params : observer parameters (``omega_seso``, ``substeps``).

    Attributes
    ----------
    x1_hat, x2_hat, x3_hat, x4_hat : estimates of ``x1`` [rad], ``x2`` [rad/s],
        ``x3`` [rad/s²] and ``d2`` [rad/s³].
    clamp_count : intervals in which ``g3``'s root argument was clamped.
    """

    __slots__ = (
        '_afj',
        '_bj',
        '_c2',
        '_c3',
        '_fg',
        '_floor',
        '_g3',
        '_inv_c',
        '_k1',
        '_k2',
        '_k3',
        '_k4',
        '_n',
        '_ps',
        'clamp_count',
        'x1_hat',
        'x2_hat',
        'x3_hat',
        'x4_hat',
    )

    def __init__(self, model: ModelParams, params: ObserverParams) -> None:
        w = params.omega_seso
        self._k1 = 4.0 * w
        self._k2 = 6.0 * w * w
        self._k3 = 4.0 * w * w * w
        self._k4 = w * w * w * w
        self._bj = model.b_over_j
        self._afj = model.af_over_j
        self._fg = model.friction_gain
        self._c2, self._c3, self._g3, self._inv_c, self._ps, self._floor = pressure_terms(model)
        self._n = params.substeps
        self.x1_hat = 0.0
        self.x2_hat = 0.0
        self.x3_hat = 0.0
        self.x4_hat = 0.0
        self.clamp_count = 0

    @property
    def gains(self) -> tuple[float, float, float, float]:
        """Gains ``(4ω, 6ω², 4ω³, ω⁴)`` on ``e = x1 − x̂1``."""
        return self._k1, self._k2, self._k3, self._k4

    def reset(self, x1: float, x3: float) -> None:
        """``x̂1 = x1``, ``x̂3 = x3``, ``x̂2 = x̂4 = 0``, clamp counter cleared."""
        self.x1_hat = float(x1)
        self.x2_hat = 0.0
        self.x3_hat = float(x3)
        self.x4_hat = 0.0
        self.clamp_count = 0

    def derivative(
        self, x1: float, u: float, x1_hat: float, x2_hat: float, x3_hat: float, x4_hat: float
    ) -> tuple[float, float, float, float]:
        """Right-hand side of the ESO at measurement ``x1`` (``g3`` clamped, not counted).

        Returns
        -------
        tuple of float
            ``(x̂1', x̂2', x̂3', x̂4')`` [rad/s, rad/s², rad/s³, rad/s⁴].
        """
        e = x1 - x1_hat
        f2 = -self._bj * x2_hat - self._afj * math.tanh(self._fg * x2_hat)
        f3 = -self._c2 * x2_hat - self._c3 * x3_hat
        arg = self._ps - x3_hat * self._inv_c if u >= 0.0 else self._ps + x3_hat * self._inv_c
        g3 = self._g3 * math.sqrt(max(arg, self._floor))
        return (
            x2_hat + self._k1 * e,
            x3_hat + f2 + self._k2 * e,
            f3 + g3 * u + x4_hat + self._k3 * e,
            self._k4 * e,
        )

    def advance(self, x1_0: float, x1_1: float, u: float, dt: float) -> None:
        """Integrate the ESO over one interval of length ``dt`` [s] (RK4, ``substeps`` steps).

        ``x1`` is linear in time from ``x1_0`` to ``x1_1`` (equal values hold it), ``u`` [V]
        is held. This is :meth:`derivative` under classical RK4, written out on locals.
        """
        n = self._n
        h = dt / n
        h2 = 0.5 * h
        h6 = h / 6.0
        k1 = self._k1
        k2 = self._k2
        k3 = self._k3
        k4 = self._k4
        bj = self._bj
        afj = self._afj
        fg = self._fg
        cx2 = self._c2
        cx3 = self._c3
        ps = self._ps
        floor = self._floor
        gu = self._g3 * u
        sgn = self._inv_c if u >= 0.0 else -self._inv_c
        tanh = math.tanh
        sqrt = math.sqrt
        dx1 = (x1_1 - x1_0) / n
        hx1 = 0.5 * dx1
        clamped = False
        p1 = self.x1_hat
        p2 = self.x2_hat
        p3 = self.x3_hat
        p4 = self.x4_hat
        for i in range(n):
            ya = x1_0 + dx1 * i
            ym = ya + hx1
            ye = ya + dx1
            # stage 1 at the sub-step start
            e = ya - p1
            arg = ps - sgn * p3
            if arg < floor:
                arg = floor
                clamped = True
            a1 = p2 + k1 * e
            a2 = p3 - bj * p2 - afj * tanh(fg * p2) + k2 * e
            a3 = gu * sqrt(arg) - cx2 * p2 - cx3 * p3 + p4 + k3 * e
            a4 = k4 * e
            # stage 2 at the midpoint
            q1 = p1 + h2 * a1
            q2 = p2 + h2 * a2
            q3 = p3 + h2 * a3
            q4 = p4 + h2 * a4
            e = ym - q1
            arg = ps - sgn * q3
            if arg < floor:
                arg = floor
                clamped = True
            b1 = q2 + k1 * e
            b2 = q3 - bj * q2 - afj * tanh(fg * q2) + k2 * e
            b3 = gu * sqrt(arg) - cx2 * q2 - cx3 * q3 + q4 + k3 * e
            b4 = k4 * e
            # stage 3 at the midpoint
            q1 = p1 + h2 * b1
            q2 = p2 + h2 * b2
            q3 = p3 + h2 * b3
            q4 = p4 + h2 * b4
            e = ym - q1
            arg = ps - sgn * q3
            if arg < floor:
                arg = floor
                clamped = True
            c1 = q2 + k1 * e
            c2 = q3 - bj * q2 - afj * tanh(fg * q2) + k2 * e
            c3 = gu * sqrt(arg) - cx2 * q2 - cx3 * q3 + q4 + k3 * e
            c4 = k4 * e
            # stage 4 at the sub-step end
            q1 = p1 + h * c1
            q2 = p2 + h * c2
            q3 = p3 + h * c3
            q4 = p4 + h * c4
            e = ye - q1
            arg = ps - sgn * q3
            if arg < floor:
                arg = floor
                clamped = True
            d1 = q2 + k1 * e
            d2 = q3 - bj * q2 - afj * tanh(fg * q2) + k2 * e
            d3 = gu * sqrt(arg) - cx2 * q2 - cx3 * q3 + q4 + k3 * e
            d4 = k4 * e
            p1 += h6 * (a1 + 2.0 * (b1 + c1) + d1)
            p2 += h6 * (a2 + 2.0 * (b2 + c2) + d2)
            p3 += h6 * (a3 + 2.0 * (b3 + c3) + d3)
            p4 += h6 * (a4 + 2.0 * (b4 + c4) + d4)
        self.x1_hat = p1
        self.x2_hat = p2
        self.x3_hat = p3
        self.x4_hat = p4
        if clamped:
            self.clamp_count += 1
