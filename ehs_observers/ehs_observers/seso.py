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

from ehs_observers.params import ObserverParams
from ehs_observers.rk4 import rk4_sizes
from ehs_runtime.model import ModelParams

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
        '_friction',
        '_gains',
        '_n',
        '_pressure',
        'clamp_count',
        'x1_hat',
        'x2_hat',
        'x3_hat',
        'x4_hat',
    )

    def __init__(self, model: ModelParams, params: ObserverParams) -> None:
        self._friction = model.friction_terms
        self._pressure = model.pressure_terms
        w = params.omega_seso
        self._gains = (4.0 * w, 6.0 * w * w, 4.0 * w * w * w, w * w * w * w)
        self._n = params.substeps
        self.reset(0.0, 0.0)

    @property
    def gains(self) -> tuple[float, float, float, float]:
        """Gains ``(4ω, 6ω², 4ω³, ω⁴)`` on ``e = x1 − x̂1``."""
        return self._gains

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
        k1, k2, k3, k4 = self._gains
        bj, afj, fg = self._friction
        c2, c3, g3_gain, inv_c, ps, floor = self._pressure
        e = x1 - x1_hat
        f2 = -bj * x2_hat - afj * math.tanh(fg * x2_hat)
        f3 = -c2 * x2_hat - c3 * x3_hat
        arg = ps - x3_hat * inv_c if u >= 0.0 else ps + x3_hat * inv_c
        g3 = g3_gain * math.sqrt(max(arg, floor))
        return x2_hat + k1 * e, x3_hat + f2 + k2 * e, f3 + g3 * u + x4_hat + k3 * e, k4 * e

    def advance(self, x1_0: float, x1_1: float, u: float, dt: float) -> None:
        """Integrate the ESO over one interval of length ``dt`` [s] (RK4, ``substeps`` steps).

        ``x1`` is linear in time from ``x1_0`` to ``x1_1`` (equal values hold it), ``u`` [V]
        is held. This is :meth:`derivative` under classical RK4, written out on locals (the
        hot loop of SESO-BC's estimator, docs/architecture.md, "Hot loops kept unrolled").
        """
        n = self._n
        h, h2, h6 = rk4_sizes(dt, n)
        k1, k2, k3, k4 = self._gains
        bj, afj, fg = self._friction
        cx2, cx3, g3_gain, inv_c, ps, floor = self._pressure
        gu = g3_gain * u
        sgn = inv_c if u >= 0.0 else -inv_c
        tanh = math.tanh
        sqrt = math.sqrt
        dx1 = (x1_1 - x1_0) / n
        hx1 = 0.5 * dx1
        clamped = False
        p1 = self.x1_hat
        p2 = self.x2_hat
        p3 = self.x3_hat
        p4 = self.x4_hat
        # Kept unrolled for speed (bench/bench_hot_loops.py, docs/architecture.md).
        for i in range(n):
            ya = x1_0 + dx1 * i
            ym = ya + hx1
            ye = ya + dx1
            # stage 1 at the sub-step start: the ESO of docs/spec.md §2.5 (f2, f3, g3 of eq 4)
            e = ya - p1  # e = x1 − x̂1
            arg = ps - sgn * p3  # g3's root Ps − sgn(u)·P_L, clamped at sqrt_floor
            if arg < floor:
                arg = floor
                clamped = True
            # x̂1' = x̂2 + 4ω·e, x̂2' = x̂3 + f2(x̂2) + 6ω²·e,
            # x̂3' = f3(x̂2, x̂3) + g3(x̂3, u)·u + x̂4 + 4ω³·e, x̂4' = ω⁴·e
            a1 = p2 + k1 * e
            a2 = p3 - bj * p2 - afj * tanh(fg * p2) + k2 * e
            a3 = gu * sqrt(arg) - cx2 * p2 - cx3 * p3 + p4 + k3 * e
            a4 = k4 * e
            # stage 2 at the midpoint (same right-hand side)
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
            # classical RK4 combination (docs/spec.md §2.6)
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
