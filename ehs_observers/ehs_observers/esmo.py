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

The structure and its RK4 discretisation are shared with DESO-BC's linear ESO
(:class:`~ehs_observers.mechanical_eso.MechanicalEso`); this module chooses the gains and the
sliding injection.
"""

from __future__ import annotations

from ehs_observers.mechanical_eso import MechanicalEso
from ehs_observers.params import ObserverParams
from ehs_runtime.model import ModelParams

__all__ = ['Esmo']


class Esmo(MechanicalEso):
    """ESMO of eq 12 with the ``tanh`` boundary layer of Remark 1.

    Parameters
    ----------
    model : nominal model (``f2`` of eq 4).
    params : observer parameters (``omega1``, ``ell1``, ``delta``, ``substeps``).

    Gains ``(ℓ1, 2·ω1·ℓ1, ω1²·ℓ1)`` on ``s = tanh((x1 − x̂1)/δ)``; the estimates, ``reset``,
    ``derivative`` and ``advance`` are :class:`~ehs_observers.mechanical_eso.MechanicalEso`'s.
    """

    __slots__ = ()

    def __init__(self, model: ModelParams, params: ObserverParams) -> None:
        w = params.omega1
        ell = params.ell1
        super().__init__(model, params, (ell, 2.0 * w * ell, w * w * ell), params.delta)

    @property
    def linear_gains(self) -> tuple[float, float, float]:
        """Gains on ``e1 = x1 − x̂1`` of eq 12 linearised inside the boundary layer
        (``tanh(e1/δ) ≈ e1/δ``): ``(ℓ1/δ, 2·ω1·ℓ1/δ, ω1²·ℓ1/δ)``."""
        d = self._inv_delta
        k1, k2, k3 = self.gains
        return k1 * d, k2 * d, k3 * d
