# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The one parameter mechanism of ehs_ppc: settings dataclasses described by their fields.

Every group of settings (the model, the simulator, the observers, the planner, the controller,
each node's own settings) is a frozen dataclass deriving from :class:`Params` whose fields are
made with :func:`param`::

    @dataclass(frozen=True)
    class Gains(Params):
        what: ClassVar[str] = 'controller'
        k1: float = param(350.0, 'gain of eq 45', unit='1/s', gt=0.0, le=1.0e6, runtime=True)
        law: str = param('tanh', 'control law', choices=('sat', 'tanh'))

Each field states its description, unit, range and allowed values once; from that

- ``__post_init__`` checks every value (type, range, choices) and then calls
  :meth:`Params.validate` for the checks that tie several fields together;
- :meth:`Params.from_mapping` builds the class from a YAML section (unknown keys refused, by
  name), :meth:`Params.with_values` copies it with some values replaced (the same checks);
- ``ehs_runtime.ros_params`` declares one ROS parameter per field with a descriptor built
  from the same :class:`Spec`, and validates run-time changes with the same checks.

Ranges: ``gt``/``ge`` give the low end, open or closed, ``lt``/``le`` the high end. An end
that is not given is open at infinity, so a float without ``le=math.inf`` must be finite, and
NaN never passes. ROS ranges are always closed: an open end is declared as the ROS bound and
the bound itself is refused by these checks (at start and at run time alike).

Type rules: a float field takes an int (stored as float) but never a bool; a string that YAML
left unparsed (``1e5``) is refused with a hint; an int field takes only ints.

Nothing here imports ROS.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Callable, Iterable, Mapping
from typing import Any, ClassVar, TypeVar

from ehs_runtime.errors import ParameterError
from ehs_runtime.timebase import period_ns

__all__ = [
    'LOOP_MODES',
    'FieldError',
    'Params',
    'Spec',
    'as_finite',
    'check_period',
    'field_specs',
    'key_list',
    'mode_param',
    'param',
    'period_param',
]

P = TypeVar('P', bound='Params')

#: The field types a parameter may have (the ROS parameter types).
KINDS: dict[str, type] = {'float': float, 'int': int, 'bool': bool, 'str': str}

#: The range of a ROS integer parameter, and the largest finite double.
_INT64 = (-(2**63), 2**63 - 1)
_FLOAT_MAX = sys.float_info.max
_YAML_HINT = ' (in YAML write floats with a dot and a signed exponent, e.g. 1.0e+5)'


class FieldError(ParameterError):
    """A value that breaks its field's rule: ``<name> <requirement>, got <value>``.

    ``ehs_runtime.ros_params`` re-words it with the ROS parameter's full name.
    """

    def __init__(self, name: str, requirement: str, value: Any) -> None:
        self.name = name
        self.requirement = requirement
        self.value = value
        super().__init__(f'{name} {requirement}, got {value!r}')


def key_list(keys: Iterable[Any]) -> str:
    """Keys of a YAML mapping for a one-line message: sorted, comma-separated, a key that
    is not a printable string (a newline in it, a number) in its ``repr``."""
    names = {k if isinstance(k, str) and k.isprintable() else repr(k) for k in keys}
    return ', '.join(sorted(names))


def _fmt(bound: float, kind: type) -> str:
    if kind is int and math.isfinite(bound):
        return str(int(bound))
    return f'{bound:g}'


@dataclasses.dataclass(frozen=True)
class Spec:
    """What a parameter is and what values it takes (made by :func:`param`).

    Attributes
    ----------
    description, unit : text for people (the ROS descriptor shows ``description [unit]``).
    low, high : the range ends (``±inf`` when not bounded).
    low_open, high_open : whether the end itself is excluded.
    choices : the allowed values of a str field (empty: any string).
    constraints : what the range cannot say (checked by ``rule`` or the class's ``validate``).
    rule : ``rule(name, value)`` raises :class:`FieldError` for what the range cannot say.
    runtime : whether a running node may take a new value (at its next sample).
    """

    description: str
    unit: str = ''
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = True
    high_open: bool = True
    choices: tuple[Any, ...] = ()
    constraints: str = ''
    rule: Callable[[str, Any], None] | None = None
    runtime: bool = False

    @property
    def bounded(self) -> bool:
        """Whether either end is finite."""
        return math.isfinite(self.low) or math.isfinite(self.high)

    def interval(self, kind: type = float) -> str:
        """The range in interval notation, e.g. ``(0, 1e+06]``."""
        left = '(' if self.low_open else '['
        right = ')' if self.high_open else ']'
        return f'{left}{_fmt(self.low, kind)}, {_fmt(self.high, kind)}{right}'

    def requirement(self, kind: type) -> str:
        """What a valid value is, as the end of a sentence starting with the name."""
        unit = f' {self.unit}' if self.unit else ''
        if kind is bool:
            return 'must be true or false'
        if kind is str:
            if self.choices:
                return f'must be one of {", ".join(map(str, self.choices))}'
            return 'must be a string'
        if not self.bounded and self.low_open and self.high_open:
            return 'must be an integer' if kind is int else 'must be a number and finite'
        noun = 'an integer' if kind is int else 'a number'
        return f'must be {noun} in {self.interval(kind)}{unit}'

    def contains(self, value: float) -> bool:
        """Whether a number lies in the range (NaN never does)."""
        low_ok = value > self.low if self.low_open else value >= self.low
        high_ok = value < self.high if self.high_open else value <= self.high
        return low_ok and high_ok

    def check(self, name: str, value: Any, kind: type) -> Any:
        """``value`` as the field stores it (an int becomes a float for a float field).

        Raises :class:`FieldError` naming ``name``, the value and the allowed range.
        """
        if not self._admits(value, kind):
            hint = _YAML_HINT if isinstance(value, str) and kind is float else ''
            raise FieldError(name, self.requirement(kind) + hint, value)
        if kind is int and not _INT64[0] <= value <= _INT64[1]:
            raise FieldError(name, 'must fit a 64-bit signed integer (a ROS integer)', value)
        if kind is float and isinstance(value, int) and not -_FLOAT_MAX <= value <= _FLOAT_MAX:
            raise FieldError(
                name, self.requirement(kind) + ' (beyond the range of a double)', value
            )
        if self.rule is not None:
            self.rule(name, value)
        return float(value) if kind is float else value

    def _admits(self, value: Any, kind: type) -> bool:
        if kind is bool:
            return isinstance(value, bool)
        if kind is str:
            return isinstance(value, str) and (not self.choices or value in self.choices)
        if isinstance(value, bool) or not isinstance(
            value, (float, int) if kind is float else int
        ):
            return False
        return self.contains(value)


def param(
    default: Any = dataclasses.MISSING,
    description: str = '',
    *,
    unit: str = '',
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    choices: tuple[Any, ...] = (),
    constraints: str = '',
    rule: Callable[[str, Any], None] | None = None,
    runtime: bool = False,
) -> Any:
    """A dataclass field that is a parameter (see the module docstring).

    Parameters
    ----------
    default : the default value (omit it for a required parameter).
    description, unit : what the parameter is, its SI unit.
    gt, ge : the low end, excluded (``gt``) or included (``ge``).
    lt, le : the high end, excluded (``lt``) or included (``le``); ``le=math.inf`` admits inf.
    choices : the allowed values of a str field.
    constraints : what the range cannot say, in words.
    rule : ``rule(name, value)`` checks that and raises :class:`FieldError`.
    runtime : a running node may change it (applied at its next sample).
    """
    if (gt is not None and ge is not None) or (lt is not None and le is not None):
        raise TypeError('give at most one of gt/ge and one of lt/le')
    spec = Spec(
        description=description,
        unit=unit,
        low=float(gt) if gt is not None else float(ge) if ge is not None else -math.inf,
        high=float(lt) if lt is not None else float(le) if le is not None else math.inf,
        low_open=ge is None,
        high_open=le is None,
        choices=tuple(choices),
        constraints=constraints,
        rule=rule,
        runtime=runtime,
    )
    return dataclasses.field(default=default, metadata={'param': spec})


def _kind(f: dataclasses.Field) -> type:
    annotation = f.type if isinstance(f.type, str) else getattr(f.type, '__name__', '')
    kind = KINDS.get(annotation.strip())
    if kind is None:
        raise TypeError(f'parameter {f.name} has type {annotation!r}, not one of {list(KINDS)}')
    return kind


_FIELD_SPECS: dict[type, tuple[tuple[str, type, Spec], ...]] = {}
_REQUIRED: dict[type, tuple[str, ...]] = {}


def field_specs(cls: type) -> tuple[tuple[str, type, Spec], ...]:
    """``(name, type, spec)`` of every parameter field of a :class:`Params` class, in order."""
    specs = _FIELD_SPECS.get(cls)
    if specs is None:
        specs = _FIELD_SPECS[cls] = tuple(
            (f.name, _kind(f), f.metadata['param'])
            for f in dataclasses.fields(cls)
            if f.init and 'param' in f.metadata
        )
    return specs


def _required(cls: type) -> tuple[str, ...]:
    required = _REQUIRED.get(cls)
    if required is None:
        required = _REQUIRED[cls] = tuple(
            f.name
            for f in dataclasses.fields(cls)
            if f.init
            and f.default is dataclasses.MISSING
            and f.default_factory is dataclasses.MISSING
        )
    return required


class Params:
    """Base of the settings dataclasses: checks, mapping and dict forms from :func:`param`.

    Subclasses are ``@dataclass(frozen=True)``, set :attr:`what` (the word in messages:
    ``unknown planner parameter(s)``) and override :meth:`validate` for checks that tie
    several fields together.
    """

    what: ClassVar[str] = 'settings'

    def __post_init__(self) -> None:
        for name, kind, spec in field_specs(type(self)):
            value = getattr(self, name)
            checked = spec.check(name, value, kind)
            if checked is not value:
                object.__setattr__(self, name, checked)
        self.validate()

    def validate(self) -> None:
        """Checks across fields, after each field passed its own (raise :class:`FieldError`)."""

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Names of the parameters, in declaration order."""
        return tuple(name for name, _, _ in field_specs(cls))

    @classmethod
    def runtime_fields(cls) -> frozenset[str]:
        """The parameters a running node may change."""
        return frozenset(name for name, _, spec in field_specs(cls) if spec.runtime)

    @classmethod
    def _refuse_unknown(cls, keys: Any) -> None:
        unknown = set(keys) - set(cls.field_names())
        if unknown:
            raise ParameterError(
                f'unknown {cls.what} parameter(s): {key_list(unknown)} '
                f'(known: {", ".join(cls.field_names())})'
            )

    @classmethod
    def from_mapping(cls: type[P], values: Mapping[str, Any]) -> P:
        """Build from a mapping (a YAML section): unknown keys are refused, absent ones take
        their defaults, a required one absent is an error."""
        if not isinstance(values, Mapping):
            raise ParameterError(f'{cls.what} parameters must be a mapping, got {values!r}')
        cls._refuse_unknown(values)
        missing = [name for name in _required(cls) if name not in values]
        if missing:
            raise ParameterError(f'missing {cls.what} parameter(s): {", ".join(missing)}')
        return cls(**dict(values))

    def with_values(self: P, values: Mapping[str, Any]) -> P:
        """A copy with some parameters replaced, checked like a new instance."""
        self._refuse_unknown(values)
        return dataclasses.replace(self, **dict(values))  # type: ignore[type-var]

    def as_dict(self) -> dict[str, Any]:
        """The parameters as a plain dict (YAML, ROS parameters, metadata)."""
        return {name: getattr(self, name) for name in self.field_names()}


def as_finite(name: str, value: Any) -> float:
    """``value`` as a finite float, or a :class:`FieldError` naming ``name``.

    For numbers that are not fields (reference signals, capability options): the same rules
    as an unbounded float field.
    """
    return _FINITE.check(name, value, float)


_FINITE = Spec('')


# -- fields every loop node has ------------------------------------------------------------

#: How a loop node is clocked: ``lockstep`` (the simulated plant is the time master, one
#: sample per message) or ``realtime`` (a steady clock).
LOOP_MODES: tuple[str, ...] = ('lockstep', 'realtime')


def mode_param(description: str) -> Any:
    """The ``mode`` field of a loop node (``lockstep`` by default; fixed for a run)."""
    return param('lockstep', description, choices=LOOP_MODES)


def check_period(name: str, value: float) -> None:
    """Raise :class:`FieldError` unless ``value`` [s] is a whole number of nanoseconds."""
    try:
        period_ns(value)
    except ValueError:
        raise FieldError(name, 'must be a whole number of nanoseconds', value) from None


def period_param(description: str) -> Any:
    """The ``period`` field of a loop node: T [s] in [1 µs, 1 s], a whole number of ns."""
    return param(
        1.0e-3,
        description,
        unit='s',
        ge=1.0e-6,
        le=1.0,
        constraints='a whole number of ns',
        rule=check_period,
    )
