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
times per simulated second, where scalar float math is several times faster than tiny arrays.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

from ehs_plant.errors import ParameterError

__all__ = [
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


def _check_positive_finite(name: str, value: float) -> None:
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise ParameterError(f'{name} must be a number, got {value!r}')
    if not math.isfinite(value):
        raise ParameterError(f'{name} must be finite, got {value!r}')
    if value <= 0.0:
        raise ParameterError(f'{name} must be > 0, got {value!r}')


def _meta(description: str, unit: str) -> dict[str, Any]:
    """Field metadata read by ``ehs_plant.runtime.ros_params`` (descriptor text, unit, range)."""
    return {
        'description': description,
        'unit': unit,
        'range': (0.0, math.inf),
        'constraints': '> 0 and finite',
    }


@dataclass(frozen=True)
class ModelParams:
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
    functions do no divisions on the hot path.
    """

    J: float = field(metadata=_meta('load inertia', 'kg·m²'))
    B: float = field(metadata=_meta('viscous friction coefficient', 'N·m·s/rad'))
    Dm: float = field(metadata=_meta('radian displacement', 'm³/rad'))
    beta_e: float = field(metadata=_meta('effective bulk modulus', 'Pa'))
    kt: float = field(metadata=_meta('total flow gain, 1/sqrt(ρ) included', 'm³/(s·V·Pa^½)'))
    Ct: float = field(metadata=_meta('internal leakage coefficient', 'm³/(s·Pa)'))
    Ps: float = field(metadata=_meta('supply pressure', 'Pa'))
    Af: float = field(metadata=_meta('Coulomb friction magnitude', 'N·m'))
    Vt: float = field(metadata=_meta('total control volume', 'm³'))
    friction_gain: float = field(
        default=100.0, metadata=_meta('slope of S_f(x2) = tanh(friction_gain·x2)', 's/rad')
    )
    sqrt_floor: float = field(
        default=1.0e3,
        metadata=_meta('lower clamp of Ps − sgn(u)·P_L under the square root of g3', 'Pa'),
    )

    b_over_j: float = field(init=False, repr=False, compare=False)
    af_over_j: float = field(init=False, repr=False, compare=False)
    f3_x2: float = field(init=False, repr=False, compare=False)
    f3_x3: float = field(init=False, repr=False, compare=False)
    g3_gain: float = field(init=False, repr=False, compare=False)
    x3_per_pa: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.init:
                _check_positive_finite(f.name, getattr(self, f.name))
        if self.sqrt_floor >= self.Ps:
            raise ParameterError(
                f'sqrt_floor ({self.sqrt_floor} Pa) must be below Ps ({self.Ps} Pa)'
            )
        derived = {
            'b_over_j': self.B / self.J,
            'af_over_j': self.Af / self.J,
            'f3_x2': 4.0 * self.beta_e * self.Dm**2 / (self.J * self.Vt),
            'f3_x3': 4.0 * self.beta_e * self.Ct / self.Vt,
            'g3_gain': 4.0 * self.beta_e * self.Dm * self.kt / (self.J * self.Vt),
            'x3_per_pa': self.Dm / self.J,
        }
        for name, value in derived.items():
            object.__setattr__(self, name, value)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Names of the physical (constructor) parameters."""
        return tuple(f.name for f in fields(cls) if f.init)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> ModelParams:
        """Build from a mapping (a YAML section); unknown keys are an error."""
        unknown = set(values) - set(cls.field_names())
        if unknown:
            raise ParameterError(f'unknown model parameter(s): {", ".join(sorted(unknown))}')
        missing = [
            name
            for name in cls.field_names()
            if name not in values and name not in ('friction_gain', 'sqrt_floor')
        ]
        if missing:
            raise ParameterError(f'missing model parameter(s): {", ".join(missing)}')
        return cls(**{k: _as_float(k, v) for k, v in values.items()})

    def with_overrides(self, overrides: Mapping[str, Any]) -> ModelParams:
        """A copy with some parameters replaced (the true plant's ``true_*`` deviations)."""
        unknown = set(overrides) - set(self.field_names())
        if unknown:
            raise ParameterError(f'unknown model parameter(s): {", ".join(sorted(unknown))}')
        return replace(self, **{k: _as_float(k, v) for k, v in overrides.items()})

    def as_dict(self) -> dict[str, float]:
        """The constructor parameters as a plain dict (for metadata and YAML)."""
        return {name: getattr(self, name) for name in self.field_names()}

    @property
    def hydraulic_natural_frequency(self) -> float:
        """``sqrt(4βe·Dm²/(J·Vt))`` [rad/s]."""
        return math.sqrt(self.f3_x2)


def _as_float(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f'{name} must be a number, got {value!r}')
    return float(value)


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
