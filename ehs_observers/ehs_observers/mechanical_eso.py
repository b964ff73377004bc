# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Third-order extended state observer of the mechanical subsystem, with either injection.

The ESMO of eq 12 (:mod:`ehs_observers.esmo`) and DESO-BC's linear ESO
(:mod:`ehs_observers.deso`) share the structure

- ``x̂1' = x̂2 + k1·s``
- ``x̂2' = x3 + f2(x̂2) + x̂e1 + k2·s``
- ``x̂e1' = k3·s``

and differ only in the injection ``s`` of the output error ``e = x1 − x̂1``: sliding mode
with the boundary layer of Remark 1, ``s = tanh(e/δ)``, or linear, ``s = e``. This class
holds the structure and its discretisation once; the two observers only choose their gains
and the injection.

Discretisation. The observer ODE is integrated over each sample interval ``[t_(k−1), t_k]``
with ``substeps`` classical RK4 steps, ``x1`` and ``x3`` linearly interpolated between the two
samples (the caller passes equal end points to hold ``y_(k−1)`` instead). Every RK4 stage
value of ``x̂2`` is stored in :attr:`stage_x2` (4 per sub-step) so that a cascaded LESO
integrated on the same grid (:meth:`ehs_observers.leso.Leso.advance`) gives exactly the RK4
solution of the joint system.
"""

from __future__ import annotations

import math

from ehs_observers.params import ObserverParams
from ehs_observers.rk4 import rk4_sizes
from ehs_runtime.model import ModelParams

__all__ = ['MechanicalEso']


class MechanicalEso:
    """The mechanical ESO with gains ``(k1, k2, k3)`` and sliding (``delta``) or linear injection.

    Parameters
    ----------
    model : nominal model (``f2`` of eq 4).
    params : observer parameters (``substeps``).
    gains : ``(k1, k2, k3)`` multiplying ``s``.
    delta : boundary-layer width δ [rad] of ``s = tanh(e/δ)``; ``None`` for ``s = e``.

    Attributes
    ----------
    x1_hat, x2_hat, xe1_hat : the estimates of ``x1`` [rad], ``x2`` [rad/s], ``d1`` [rad/s²].
    stage_x2 : the ``x̂2`` of every RK4 stage of the last :meth:`advance` (4 per sub-step).
    """

    __slots__ = (
        '_friction',
        '_gains',
        '_inv_delta',
        '_n',
        '_sliding',
        'stage_x2',
        'x1_hat',
        'x2_hat',
        'xe1_hat',
    )

    def __init__(
        self,
        model: ModelParams,
        params: ObserverParams,
        gains: tuple[float, float, float],
        delta: float | None,
    ) -> None:
        self._gains = gains
        self._sliding = delta is not None
        self._inv_delta = 1.0 / delta if delta is not None else 1.0
        self._friction = model.friction_terms
        self._n = params.substeps
        self.stage_x2 = [0.0] * (4 * params.substeps)
        self.reset(0.0)

    @property
    def gains(self) -> tuple[float, float, float]:
        """The gains ``(k1, k2, k3)`` multiplying the injection ``s``."""
        return self._gains

    def reset(self, x1: float) -> None:
        """``x̂1 = x1``, ``x̂2 = x̂e1 = 0``."""
        self.x1_hat = float(x1)
        self.x2_hat = 0.0
        self.xe1_hat = 0.0

    def injection(self, e: float) -> float:
        """``s`` of the output error ``e``: ``tanh(e/δ)`` (sliding) or ``e`` (linear)."""
        return math.tanh(e * self._inv_delta) if self._sliding else e

    def derivative(
        self, x1: float, x3: float, x1_hat: float, x2_hat: float, xe1_hat: float
    ) -> tuple[float, float, float]:
        """Right-hand side of the observer at measurements ``x1``, ``x3``.

        Returns
        -------
        tuple of float
            ``(x̂1', x̂2', x̂e1')`` [rad/s, rad/s², rad/s³].
        """
        k1, k2, k3 = self._gains
        bj, afj, fg = self._friction
        s = self.injection(x1 - x1_hat)
        f2 = -bj * x2_hat - afj * math.tanh(fg * x2_hat)
        return x2_hat + k1 * s, x3 + f2 + xe1_hat + k2 * s, k3 * s

    def advance(self, x1_0: float, x1_1: float, x3_0: float, x3_1: float, dt: float) -> None:
        """Integrate the observer over one interval of length ``dt`` [s] (RK4, ``substeps``).

        ``x1`` and ``x3`` are linear in time from ``(x1_0, x3_0)`` at the start to
        ``(x1_1, x3_1)`` at the end; pass ``x1_1 = x1_0``, ``x3_1 = x3_0`` to hold them.
        This is :meth:`derivative` under classical RK4, written out on locals: the hot loop of
        the estimator (docs/architecture.md, "Hot loops kept unrolled").
        """
        n = self._n
        h, h2, h6 = rk4_sizes(dt, n)
        k1, k2, k3 = self._gains
        bj, afj, fg = self._friction
        inv_d = self._inv_delta
        sliding = self._sliding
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
        # Kept unrolled for speed (bench/bench_hot_loops.py, docs/architecture.md).
        for i in range(n):
            ya = x1_0 + dx1 * i
            ym = ya + hx1
            ye = ya + dx1
            za = x3_0 + dx3 * i
            zm = za + hx3
            ze = za + dx3
            # stage 1 at the sub-step start
            s = tanh((ya - p1) * inv_d) if sliding else ya - p1
            a1 = p2 + k1 * s
            a2 = za - bj * p2 - afj * tanh(fg * p2) + pe + k2 * s
            ae = k3 * s
            buf[j] = p2
            # stage 2 at the midpoint
            q1 = p1 + h2 * a1
            q2 = p2 + h2 * a2
            qe = pe + h2 * ae
            s = tanh((ym - q1) * inv_d) if sliding else ym - q1
            b1 = q2 + k1 * s
            b2 = zm - bj * q2 - afj * tanh(fg * q2) + qe + k2 * s
            be = k3 * s
            buf[j + 1] = q2
            # stage 3 at the midpoint
            q1 = p1 + h2 * b1
            q2 = p2 + h2 * b2
            qe = pe + h2 * be
            s = tanh((ym - q1) * inv_d) if sliding else ym - q1
            c1 = q2 + k1 * s
            c2 = zm - bj * q2 - afj * tanh(fg * q2) + qe + k2 * s
            ce = k3 * s
            buf[j + 2] = q2
            # stage 4 at the sub-step end
            q1 = p1 + h * c1
            q2 = p2 + h * c2
            qe = pe + h * ce
            s = tanh((ye - q1) * inv_d) if sliding else ye - q1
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
