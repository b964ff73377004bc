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

Discretisation: the ESMO's, shared in :class:`~ehs_observers.mechanical_eso.MechanicalEso`
(RK4, ``substeps`` steps per interval, ``x1`` and ``x3`` linearly interpolated or held, stage
values of ``x̂2`` kept for the cascaded LESO); only the gains and the linear injection differ.
The fastest pole (≈ −5300 1/s at ``a = −5450``) needs at least 2 RK4 sub-steps per 1 ms.
"""

from __future__ import annotations

from ehs_observers.mechanical_eso import MechanicalEso
from ehs_observers.params import ObserverParams
from ehs_runtime.model import ModelParams

__all__ = ['Deso']


class Deso(MechanicalEso):
    """Linear third-order ESO of the mechanical subsystem (DESO-BC baseline).

    Parameters
    ----------
    model : nominal model (``f2`` of eq 4).
    params : observer parameters (``omega_deso``, ``substeps``).

    Gains ``(3ω, 3ω², ω³)`` on ``e = x1 − x̂1``; the estimates, ``reset``, ``derivative`` and
    ``advance`` are :class:`~ehs_observers.mechanical_eso.MechanicalEso`'s.
    """

    __slots__ = ()

    def __init__(self, model: ModelParams, params: ObserverParams) -> None:
        w = params.omega_deso
        super().__init__(model, params, (3.0 * w, 3.0 * w * w, w * w * w), None)
