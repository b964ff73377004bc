# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Linear extended state observer of the hydraulic subsystem (paper eq 24).

With ``x3`` measured (from the chamber pressures) and ``x̂2`` from the mechanical observer:

- ``x̂3' = f3(x̂2, x3) + g3(x3, u)·u + x̂e2 + 2·ω2·(x3 − x̂3)``
- ``x̂e2' = ω2²·(x3 − x̂3)``

``x̂e2`` estimates ``d2``; ``u`` is the valve command actually applied over the interval
(held, like the plant's zero-order hold). ``g3``'s root argument is clamped at the model's
``sqrt_floor`` (docs/spec.md §1); :attr:`Leso.clamp_count` counts the intervals in which that
happened.

Discretisation. The LESO alone is not stiff (error poles at −ω2, double), but it is driven by
the mechanical observer's ``x̂2``, so it is integrated on the same grid: ``substeps`` RK4 steps
over ``[t_(k−1), t_k]`` with ``x3`` linearly interpolated (or held) and, at each RK4 stage, the
``x̂2`` of the same stage of the mechanical observer (its ``stage_x2``). The cascade is then
exactly the RK4 solution of the joint observer, at the cost of the LESO's own arithmetic only.
``g3(x3, u)`` is evaluated at the start and the midpoint of each sub-step (the stage times).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from ehs_observers.params import ObserverParams
from ehs_observers.rk4 import rk4_sizes
from ehs_runtime.model import ModelParams

__all__ = ['Leso']


class Leso:
    """LESO of eq 24.

    Parameters
    ----------
    model : nominal model (``f3``, ``g3`` of eq 4).
    params : observer parameters (``omega2``, ``substeps``).

    Attributes
    ----------
    x3_hat, xe2_hat : the estimates of ``x3`` [rad/s²] and ``d2`` [rad/s³].
    clamp_count : intervals in which ``g3``'s root argument was clamped, since construction
        or :meth:`reset`.
    """

    __slots__ = ('_gains', '_n', '_pressure', 'clamp_count', 'x3_hat', 'xe2_hat')

    def __init__(self, model: ModelParams, params: ObserverParams) -> None:
        self._pressure = model.pressure_terms
        w = params.omega2
        self._gains = (2.0 * w, w * w)
        self._n = params.substeps
        self.reset(0.0)

    @property
    def gains(self) -> tuple[float, float]:
        """Gains ``(2·ω2, ω2²)`` on ``e3 = x3 − x̂3`` in eq 24."""
        return self._gains

    def reset(self, x3: float) -> None:
        """``x̂3 = x3``, ``x̂e2 = 0``, clamp counter cleared."""
        self.x3_hat = float(x3)
        self.xe2_hat = 0.0
        self.clamp_count = 0

    def derivative(
        self, x3: float, x2_hat: float, u: float, x3_hat: float, xe2_hat: float
    ) -> tuple[float, float]:
        """Right-hand side of eq 24 (``g3`` root clamped, not counted here).

        Returns
        -------
        tuple of float
            ``(x̂3', x̂e2')`` [rad/s³, rad/s⁴].
        """
        l1, l2 = self._gains
        c2, c3, g3_gain, inv_c, ps, floor = self._pressure
        arg = ps - x3 * inv_c if u >= 0.0 else ps + x3 * inv_c
        g3 = g3_gain * math.sqrt(max(arg, floor))
        e = x3 - x3_hat
        f3 = -c2 * x2_hat - c3 * x3
        return f3 + g3 * u + xe2_hat + l1 * e, l2 * e

    def advance(
        self, x3_0: float, x3_1: float, u: float, dt: float, stage_x2: Sequence[float]
    ) -> None:
        """Integrate eq 24 over one interval of length ``dt`` [s] (RK4, ``substeps`` steps).

        Parameters
        ----------
        x3_0, x3_1 : ``x3`` at the start and the end of the interval (linear in between;
            equal values hold it) [rad/s²].
        u : the command applied over the interval [V].
        dt : interval length [s].
        stage_x2 : ``x̂2`` at the ``4·substeps`` RK4 stages of the same grid [rad/s].
        """
        n = self._n
        h, h2, h6 = rk4_sizes(dt, n)
        l1, l2 = self._gains
        cx2, cx3, g3_gain, inv_c, ps, floor = self._pressure
        sqrt = math.sqrt
        gu = g3_gain * u
        sgn = inv_c if u >= 0.0 else -inv_c
        dx3 = (x3_1 - x3_0) / n
        hx3 = 0.5 * dx3
        clamped = False
        p3 = self.x3_hat
        pe = self.xe2_hat
        # known input w(x3) = g3(x3, u)·u − c3·x3 at the start of the first sub-step
        za = x3_0
        arg = ps - sgn * za
        if arg < floor:
            arg = floor
            clamped = True
        wa = gu * sqrt(arg) - cx3 * za
        j = 0
        # Kept unrolled for speed (bench/bench_hot_loops.py, docs/architecture.md).
        for i in range(n):
            zm = za + hx3
            ze = x3_0 + dx3 * (i + 1)
            arg = ps - sgn * zm
            if arg < floor:
                arg = floor
                clamped = True
            wm = gu * sqrt(arg) - cx3 * zm
            arg = ps - sgn * ze
            if arg < floor:
                arg = floor
                clamped = True
            we = gu * sqrt(arg) - cx3 * ze
            # stage 1
            e = za - p3
            a3 = wa - cx2 * stage_x2[j] + pe + l1 * e
            ae = l2 * e
            # stage 2
            q3 = p3 + h2 * a3
            qe = pe + h2 * ae
            e = zm - q3
            b3 = wm - cx2 * stage_x2[j + 1] + qe + l1 * e
            be = l2 * e
            # stage 3
            q3 = p3 + h2 * b3
            qe = pe + h2 * be
            e = zm - q3
            c3 = wm - cx2 * stage_x2[j + 2] + qe + l1 * e
            ce = l2 * e
            # stage 4
            q3 = p3 + h * c3
            qe = pe + h * ce
            e = ze - q3
            d3 = we - cx2 * stage_x2[j + 3] + qe + l1 * e
            de = l2 * e
            j += 4
            p3 += h6 * (a3 + 2.0 * (b3 + c3) + d3)
            pe += h6 * (ae + 2.0 * (be + ce) + de)
            za = ze
            wa = we
        self.x3_hat = p3
        self.xe2_hat = pe
        if clamped:
            self.clamp_count += 1
