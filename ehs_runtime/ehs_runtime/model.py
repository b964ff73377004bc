# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Nominal model of the hydraulic rotary actuator (paper eqs 1-4, Table 1).

States (SI units): ``x1 = θ`` [rad], ``x2 = θ'`` [rad/s], ``x3 = Dm·P_L/J`` [rad/s²]
with ``P_L = P1 − P2`` the load pressure [Pa].

- ``x1' = x2``
- ``x2' = x3 + f2(x2) + d1(t)``, ``f2 = −(B/J)·x2 − (Af/J)·S_f(x2)``
- ``x3' = f3(x2, x3) + g3(x3, u)·u + d2(t)``,
  ``f3 = −(4βe·Dm²/(J·Vt))·x2 − (4βe·Ct/Vt)·x3``
- ``g3 = (4βe·Dm·kt/(J·Vt))·sqrt(Ps − sgn(u)·P_L)``

``kt`` already contains ``1/sqrt(ρ)`` (docs/spec.md §1), and the square-root argument is clamped at
``sqrt_floor`` so that ``g3`` stays real and positive when Assumption 1 (``|P_L| < Ps``) is
violated. The Coulomb shape ``S_f`` is not given by the paper: ``tanh(friction_gain·x2)``.

Everything here is plain Python on floats: the functions are called hundreds of thousands of
times per simulated second, where scalar float math beats tiny arrays.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field
from typing import Any, ClassVar

from ehs_runtime.errors import ParameterError
from ehs_runtime.params import FieldError, Params, param

__all__ = [
    'DerivedOverflowError',
    'ModelParams',
    'chamber_pressures',
    'f2',
    'f3',
    'friction_shape',
    'g3',
    'g3_clamped',
    'load_pressure',
    'x3_from_pressures',
]


def _positive(description: str, unit: str, default: Any = MISSING) -> Any:
    """A physical parameter: > 0 and finite."""
    return param(default, description, unit=unit, gt=0.0)


class DerivedOverflowError(ParameterError):
    """Model values whose derived coefficients (``b_over_j`` …) overflow a double."""


@dataclass(frozen=True)
class ModelParams(Params):
    """Physical parameters of the actuator (Table 1), validated at construction.

    Parameters
    ----------
    J : load inertia [kg·m²].
    B : viscous friction coefficient [N·m·s/rad].
    Dm : radian displacement [m³/rad].
    beta_e : effective bulk modulus [Pa].
    kt : total flow gain, ``1/sqrt(ρ)`` included [m³/(s·V·Pa^½)].
    Ct : internal leakage coefficient [m³/(s·Pa)].
    Ps : supply pressure [Pa].
    Af : Coulomb friction magnitude [N·m].
    Vt : total control volume [m³].
    friction_gain : slope of ``S_f(x2) = tanh(friction_gain·x2)`` [s/rad].
    sqrt_floor : lower clamp of ``Ps − sgn(u)·P_L`` under the square root of ``g3`` [Pa].

    The derived coefficients (``b_over_j`` …) are computed once here, so the model
    functions do no divisions on the hot path; values whose coefficients overflow a double
    are refused (:class:`DerivedOverflowError`).
    """

    what: ClassVar[str] = 'model'

    J: float = _positive('load inertia', 'kg·m²')
    B: float = _positive('viscous friction coefficient', 'N·m·s/rad')
    Dm: float = _positive('radian displacement', 'm³/rad')
    beta_e: float = _positive('effective bulk modulus', 'Pa')
    kt: float = _positive('total flow gain, 1/sqrt(ρ) included', 'm³/(s·V·Pa^½)')
    Ct: float = _positive('internal leakage coefficient', 'm³/(s·Pa)')
    Ps: float = _positive('supply pressure', 'Pa')
    Af: float = _positive('Coulomb friction magnitude', 'N·m')
    Vt: float = _positive('total control volume', 'm³')
    friction_gain: float = _positive('slope of S_f(x2) = tanh(friction_gain·x2)', 's/rad', 100.0)
    sqrt_floor: float = param(
        1.0e3,
        'lower clamp of Ps − sgn(u)·P_L under the square root of g3',
        unit='Pa',
        gt=0.0,
        constraints='< Ps',
    )

    b_over_j: float = field(init=False, repr=False, compare=False)
    af_over_j: float = field(init=False, repr=False, compare=False)
    f3_x2: float = field(init=False, repr=False, compare=False)
    f3_x3: float = field(init=False, repr=False, compare=False)
    g3_gain: float = field(init=False, repr=False, compare=False)
    x3_per_pa: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        try:
            derived = {
                'b_over_j': self.B / self.J,
                'af_over_j': self.Af / self.J,
                'f3_x2': 4.0 * self.beta_e * self.Dm**2 / (self.J * self.Vt),
                'f3_x3': 4.0 * self.beta_e * self.Ct / self.Vt,
                'g3_gain': 4.0 * self.beta_e * self.Dm * self.kt / (self.J * self.Vt),
                'x3_per_pa': self.Dm / self.J,
            }
        except ArithmeticError as exc:  # Dm**2 of a huge Dm, …
            why = f"the model's derived coefficients overflow ({exc})"
            raise DerivedOverflowError(why) from None
        for name, value in derived.items():
            if not math.isfinite(value):
                raise DerivedOverflowError(
                    f"the model's derived coefficient {name} is {value}: the values are too "
                    'far apart for a double'
                )
            object.__setattr__(self, name, value)

    def validate(self) -> None:
        if self.sqrt_floor >= self.Ps:
            raise FieldError('sqrt_floor', f'must be below Ps ({self.Ps} Pa)', self.sqrt_floor)

    def with_overrides(self, overrides: Mapping[str, Any]) -> ModelParams:
        """A copy with some parameters replaced (the true plant's ``true_*`` deviations)."""
        return self.with_values(overrides)

    @property
    def hydraulic_natural_frequency(self) -> float:
        """``sqrt(4βe·Dm²/(J·Vt))`` [rad/s]."""
        return math.sqrt(self.f3_x2)

    @property
    def friction_terms(self) -> tuple[float, float, float]:
        """The constants of ``f2`` that the RK4 loops copy to locals:
        ``(B/J, Af/J, friction_gain)``."""
        return self.b_over_j, self.af_over_j, self.friction_gain

    @property
    def pressure_terms(self) -> tuple[float, float, float, float, float, float]:
        """The constants of ``f3`` and ``g3`` (eqs 3-4) that the RK4 loops copy to locals:
        ``(∂f3/∂x2, ∂f3/∂x3, g3 gain, 1/(x3 per Pa), Ps, square-root floor)``."""
        return (
            self.f3_x2,
            self.f3_x3,
            self.g3_gain,
            1.0 / self.x3_per_pa,
            self.Ps,
            self.sqrt_floor,
        )


def friction_shape(x2: float, p: ModelParams) -> float:
    """Coulomb friction shape ``S_f(x2) = tanh(friction_gain·x2)`` (dimensionless)."""
    return math.tanh(p.friction_gain * x2)


def f2(x2: float, p: ModelParams) -> float:
    """Mechanical drift ``f2 = −(B/J)·x2 − (Af/J)·S_f(x2)`` [rad/s²] (eq 4)."""
    return -p.b_over_j * x2 - p.af_over_j * math.tanh(p.friction_gain * x2)


def f3(x2: float, x3: float, p: ModelParams) -> float:
    """Hydraulic drift ``f3 = −(4βe·Dm²/(J·Vt))·x2 − (4βe·Ct/Vt)·x3`` [rad/s³] (eq 4)."""
    return -p.f3_x2 * x2 - p.f3_x3 * x3


def g3_clamped(x3: float, u: float, p: ModelParams) -> tuple[float, bool]:
    """Input gain ``g3(x3, u)`` [rad/(s³·V)] (eq 4) and whether its root was clamped.

    ``sgn(0)`` is taken as +1 (the product ``g3·u`` is 0 there anyway).
    """
    load = x3 / p.x3_per_pa
    arg = p.Ps - load if u >= 0.0 else p.Ps + load
    if arg < p.sqrt_floor:
        return p.g3_gain * math.sqrt(p.sqrt_floor), True
    return p.g3_gain * math.sqrt(arg), False


def g3(x3: float, u: float, p: ModelParams) -> float:
    """Input gain ``g3(x3, u)`` [rad/(s³·V)] (eq 4), root argument clamped at sqrt_floor."""
    return g3_clamped(x3, u, p)[0]


def load_pressure(x3: float, p: ModelParams) -> float:
    """``P_L = J·x3/Dm`` [Pa]."""
    return x3 / p.x3_per_pa


def chamber_pressures(load: float, p: ModelParams) -> tuple[float, float]:
    """Chamber pressures ``(P1, P2) = ((Ps + P_L)/2, (Ps − P_L)/2)`` [Pa].

    Symmetric actuator with tank pressure 0 (docs/spec.md §1).
    """
    return 0.5 * (p.Ps + load), 0.5 * (p.Ps - load)


def x3_from_pressures(p1: float, p2: float, p: ModelParams) -> float:
    """``x3 = Dm·(P1 − P2)/J`` [rad/s²], what the observers rebuild from the sensors."""
    return p.x3_per_pa * (p1 - p2)
