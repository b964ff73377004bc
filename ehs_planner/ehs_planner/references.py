# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Reference signals ``x_r(t)`` with analytic derivatives (planner input, docs/spec.md §3, §5).

Each signal has ``at(t) -> ReferencePoint(position, velocity, acceleration)`` = ``(r, ṙ, r̈)``
at time ``t`` [s]. The planner uses ``r`` and ``ṙ`` (docs/spec.md §3: "the analytic derivative
where known"); the baselines of docs/spec.md §5 track ``r`` and ``ṙ`` directly.

- :class:`Constant` – ``r = value``.
- :class:`Step` – ``r = initial`` for ``t < time``, ``initial + amplitude`` from ``time`` on
  (case 1 of the paper: ``Step(5.0, π/8)``).
- :class:`Sine` – ``r = offset + amplitude·sin(frequency·t + phase)`` (case 2:
  ``Sine(π/4, π/2)``).
- :class:`Sequence` – piecewise-constant setpoints ``[(t_0, r_0), (t_1, r_1), …]``.
- :class:`SetpointHold` – the latest value a user sent on the ``setpoint`` topic.
- the excitations of :mod:`ehs_planner.excitation` (``chirp``, ``multisine``, ``aprbs``),
  for identifying a rig's model.

Piecewise-constant signals (step, sequence, setpoint) report ``ṙ = r̈ = 0`` everywhere,
including at their jumps: the derivative there is a Dirac impulse, which no sampled system can
use; the jump itself is what the planner smooths into a feasible trajectory.

:func:`reference_from_mapping` builds any of them from a YAML mapping with a ``type`` key.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Mapping
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol, runtime_checkable

from ehs_runtime.errors import ParameterError
from ehs_runtime.params import as_finite, key_list

__all__ = [
    'REFERENCE_TYPES',
    'Constant',
    'Reference',
    'ReferencePoint',
    'Sequence',
    'SetpointHold',
    'Sine',
    'Step',
    'reference_from_mapping',
]


class ReferencePoint(NamedTuple):
    """A reference sample ``(r, ṙ, r̈)``."""

    position: float
    """``x_r(t)`` [rad]."""
    velocity: float
    """``ẋ_r(t)`` [rad/s]."""
    acceleration: float
    """``ẍ_r(t)`` [rad/s²]."""


@runtime_checkable
class Reference(Protocol):
    """Anything with ``at(t) -> ReferencePoint``."""

    def at(self, t: float) -> ReferencePoint:
        """The reference at time ``t`` [s]."""
        ...


@dataclass(frozen=True, slots=True)
class Constant:
    """A constant reference ``r(t) = value`` [rad], ``ṙ = r̈ = 0``."""

    value: float

    def __post_init__(self) -> None:
        object.__setattr__(self, 'value', as_finite('constant value', self.value))

    def at(self, t: float) -> ReferencePoint:
        """``(value, 0, 0)``."""
        return ReferencePoint(self.value, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class Step:
    """A step ``r(t) = initial`` for ``t < time``, ``initial + amplitude`` for ``t ≥ time``.

    Parameters
    ----------
    time : float
        Switching time [s]; the new value holds *at* ``time`` already.
    amplitude : float
        Height of the step [rad].
    initial : float
        Value before the step [rad].

    Notes
    -----
    The velocity and acceleration are 0 everywhere, at the jump too: the derivative of a step
    is an impulse, which the planner does not need (it smooths the jump itself).
    """

    time: float
    amplitude: float
    initial: float = 0.0

    def __post_init__(self) -> None:
        for name in ('time', 'amplitude', 'initial'):
            object.__setattr__(self, name, as_finite(f'step {name}', getattr(self, name)))

    def at(self, t: float) -> ReferencePoint:
        """``(initial or initial + amplitude, 0, 0)``."""
        if t < self.time:
            return ReferencePoint(self.initial, 0.0, 0.0)
        return ReferencePoint(self.initial + self.amplitude, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class Sine:
    """A sinusoid ``r(t) = offset + amplitude·sin(frequency·t + phase)``.

    Parameters
    ----------
    amplitude : float
        Amplitude ``A`` [rad].
    frequency : float
        Angular frequency ``ω > 0`` [rad/s] (not Hz: case 2 of the paper is ``ω = π/2``).
    phase : float
        Phase ``φ`` [rad].
    offset : float
        Offset [rad].

    Notes
    -----
    Exact derivatives: ``ṙ = A·ω·cos(ω·t + φ)``, ``r̈ = −A·ω²·sin(ω·t + φ)``.
    """

    amplitude: float
    frequency: float
    phase: float = 0.0
    offset: float = 0.0

    def __post_init__(self) -> None:
        for name in ('amplitude', 'frequency', 'phase', 'offset'):
            object.__setattr__(self, name, as_finite(f'sine {name}', getattr(self, name)))
        if self.frequency <= 0.0:
            raise ParameterError(
                f'sine frequency must be > 0 rad/s, got {self.frequency!r} '
                '(use type constant for a constant reference)'
            )

    def at(self, t: float) -> ReferencePoint:
        """``(offset + A·sin(ωt + φ), A·ω·cos(ωt + φ), −A·ω²·sin(ωt + φ))``."""
        w = self.frequency
        angle = w * t + self.phase
        s = self.amplitude * math.sin(angle)
        return ReferencePoint(self.offset + s, self.amplitude * w * math.cos(angle), -w * w * s)


@dataclass(frozen=True, slots=True)
class Sequence:
    """Piecewise-constant setpoints: ``r(t) = r_i`` for ``t_i ≤ t < t_(i+1)``.

    Parameters
    ----------
    setpoints : sequence of (float, float)
        ``(time [s], value [rad])`` pairs with strictly increasing times.
    initial : float
        Value before the first setpoint time [rad].

    Notes
    -----
    ``ṙ = r̈ = 0`` everywhere (see :class:`Step`).
    """

    setpoints: tuple[tuple[float, float], ...]
    initial: float = 0.0
    _times: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _values: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        raw = self.setpoints
        if isinstance(raw, (str, bytes)) or not isinstance(raw, SequenceABC) or not raw:
            raise ParameterError(
                f'sequence setpoints must be a non-empty list of [time, value] pairs, got {raw!r}'
            )
        pairs: list[tuple[float, float]] = []
        for i, item in enumerate(raw):
            if not _is_pair(item):
                raise ParameterError(
                    f'sequence setpoint {i} must be a [time, value] pair, got {item!r}'
                )
            t = as_finite(f'sequence setpoint {i} time', item[0])
            v = as_finite(f'sequence setpoint {i} value', item[1])
            if pairs and t <= pairs[-1][0]:
                raise ParameterError(
                    f'sequence setpoint times must increase strictly: setpoint {i} at {t} s '
                    f'follows {pairs[-1][0]} s'
                )
            pairs.append((t, v))
        object.__setattr__(self, 'setpoints', tuple(pairs))
        object.__setattr__(self, 'initial', as_finite('sequence initial', self.initial))
        object.__setattr__(self, '_times', tuple(t for t, _ in pairs))
        object.__setattr__(self, '_values', tuple(v for _, v in pairs))

    def at(self, t: float) -> ReferencePoint:
        """``(r_i, 0, 0)`` with ``i`` the last setpoint whose time is ``≤ t``."""
        i = bisect.bisect_right(self._times, t) - 1
        return ReferencePoint(self._values[i] if i >= 0 else self.initial, 0.0, 0.0)


class SetpointHold:
    """A setpoint changed at run time (the planner node's ``setpoint`` topic).

    ``at(t)`` returns the latest value set, whatever ``t``; ``ṙ = r̈ = 0`` (see
    :class:`Step`). Replacing a float attribute is atomic in CPython, so a subscription
    callback may call :meth:`set` while a timer callback calls :meth:`at`.

    Parameters
    ----------
    initial : float
        Value until the first :meth:`set` [rad].
    """

    __slots__ = ('_point',)

    def __init__(self, initial: float = 0.0) -> None:
        self._point = ReferencePoint(as_finite('setpoint initial', initial), 0.0, 0.0)

    @property
    def value(self) -> float:
        """The setpoint held now [rad]."""
        return self._point.position

    def set(self, value: float) -> None:
        """Hold ``value`` [rad] from now on.

        Raises
        ------
        ParameterError
            If ``value`` is not a finite number (the held value is kept).
        """
        self._point = ReferencePoint(as_finite('setpoint', value), 0.0, 0.0)

    def at(self, t: float) -> ReferencePoint:
        """``(latest value, 0, 0)``."""
        return self._point

    def __repr__(self) -> str:
        return f'SetpointHold(initial={self.value!r})'


def _is_pair(item: Any) -> bool:
    return isinstance(item, SequenceABC) and not isinstance(item, (str, bytes)) and len(item) == 2


_KEYS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    # type: (required keys, optional keys)
    'constant': (('value',), ()),
    'step': (('time', 'amplitude'), ('initial',)),
    'sine': (('amplitude', 'frequency'), ('phase', 'offset')),
    'sequence': (('setpoints',), ('initial',)),
    'setpoint': ((), ('initial',)),
    # the excitations of ehs_planner.excitation
    'chirp': (
        ('amplitude', 'f_start', 'f_end', 'duration'),
        ('start', 'offset', 'sweep', 'fade', 'travel'),
    ),
    'multisine': (
        ('amplitude', 'f_min', 'f_max', 'period', 'duration'),
        ('start', 'offset', 'fade', 'travel'),
    ),
    'aprbs': (
        ('low', 'high', 'min_hold', 'duration'),
        ('max_hold', 'start', 'offset', 'fade', 'seed', 'binary', 'travel'),
    ),
    'sum': (('terms',), ('travel',)),
}

#: The ``type`` values :func:`reference_from_mapping` accepts.
REFERENCE_TYPES: tuple[str, ...] = tuple(sorted(_KEYS))

_CLASSES: dict[str, Any] = {
    'constant': Constant,
    'step': Step,
    'sine': Sine,
    'sequence': Sequence,
    'setpoint': SetpointHold,
}


def reference_from_mapping(values: Mapping[str, Any]) -> Reference:
    """Build a reference signal from a mapping (a YAML scenario entry).

    Parameters
    ----------
    values : mapping
        ``type`` (one of :data:`REFERENCE_TYPES`) and that type's keys, e.g.
        ``{type: step, time: 5.0, amplitude: 0.3927}``,
        ``{type: sine, amplitude: 0.785398, frequency: 1.570796}``,
        ``{type: sequence, setpoints: [[0.0, 0.0], [2.0, 0.5]]}``,
        ``{type: constant, value: 0.1}``, ``{type: setpoint, initial: 0.0}``.

    Returns
    -------
    Reference
        A :class:`Constant`, :class:`Step`, :class:`Sine`, :class:`Sequence` or
        :class:`SetpointHold`.

    Raises
    ------
    ParameterError
        On a missing or unknown ``type``, a missing or unknown key, or a bad value.
    """
    if not isinstance(values, Mapping):
        raise ParameterError(f'a reference must be a mapping with a type key, got {values!r}')
    kind = values.get('type')
    if not isinstance(kind, str) or kind not in _KEYS:
        raise ParameterError(
            f'reference type must be one of {", ".join(REFERENCE_TYPES)}, got {kind!r}'
        )
    required, optional = _KEYS[kind]
    given = set(values) - {'type'}
    missing = [key for key in required if key not in given]
    if missing:
        raise ParameterError(f'{kind} reference: missing key(s) {", ".join(missing)}')
    unknown = given - set(required) - set(optional)
    if unknown:
        raise ParameterError(
            f'{kind} reference: unknown key(s) {key_list(unknown)} '
            f'(allowed: {", ".join(required + optional)})'
        )
    if kind in _CLASSES:
        cls = _CLASSES[kind]
    else:  # imported here: the excitations build on this module's ReferencePoint
        from ehs_planner import excitation

        cls = {
            'chirp': excitation.Chirp,
            'multisine': excitation.Multisine,
            'sum': excitation.Sum,
        }.get(kind, excitation.Aprbs)
    try:
        reference: Reference = cls(**{key: values[key] for key in given})
    except TypeError as exc:  # a value of the wrong kind where arithmetic needs a number
        raise ParameterError(f'{kind} reference: {exc}') from None
    return reference
