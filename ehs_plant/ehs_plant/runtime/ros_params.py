# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""ROS parameters declared from frozen dataclasses: one schema, with descriptions and ranges.

Every ehs_ppc node keeps its settings in frozen dataclasses validated in ``__post_init__``.
This module declares one ROS parameter per dataclass field, named ``<prefix><field>``, with

- a ``ParameterDescriptor`` whose description is the field's ``metadata['description']``
  followed by its ``metadata['unit']`` in brackets;
- a ``FloatingPointRange`` / ``IntegerRange`` from ``metadata['range'] = (low, high)`` when
  given (inclusive; rclpy then rejects an out-of-range value at declare time);
- as default, the value of a ``defaults`` mapping (a section of the package's YAML) or else
  the dataclass default; the type follows the field's annotation, so a YAML ``500`` declares
  a double parameter 500.0;

then reads the values back and constructs the dataclass. Any failure, rclpy's own
exceptions included, becomes a :class:`~ehs_plant.errors.ParameterError` whose message is one
line naming the parameter; :func:`ehs_plant.runtime.node_runtime.run_node` prints it and exits 2.

Field metadata keys: ``description`` (str), ``unit`` (str), ``range`` ((low, high)),
``constraints`` (str: what the range cannot say, e.g. "> 0" or "a whole number of ns").
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import MISSING, Field, fields
from typing import Any, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.node import Node

from ehs_plant.config import load_model
from ehs_plant.errors import ConfigError, ParameterError
from ehs_plant.model import ModelParams

__all__ = [
    'declare_dataclass',
    'declare_overrides',
    'declare_value',
    'descriptor_for',
    'from_parameters',
    'model_from_parameters',
    'unused_overrides',
]

T = TypeVar('T')

_INT64_MAX = 2**63 - 1
_PY_TYPES = {'float': float, 'int': int, 'bool': bool, 'str': str}


def descriptor_for(
    description: str = '',
    unit: str = '',
    value_range: tuple[Any, Any] | None = None,
    constraints: str = '',
    kind: type = float,
) -> ParameterDescriptor:
    """A ``ParameterDescriptor`` with description, unit and an inclusive range."""
    text = description
    if unit:
        text = f'{text} [{unit}]' if text else f'[{unit}]'
    descriptor = ParameterDescriptor(description=text, additional_constraints=constraints)
    if value_range is not None:
        low, high = value_range
        if kind is int:
            descriptor.integer_range = [
                IntegerRange(
                    from_value=int(max(low, -_INT64_MAX)),
                    to_value=int(min(high, _INT64_MAX)),
                    step=1,
                )
            ]
        elif kind is float:
            descriptor.floating_point_range = [
                FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)
            ]
    return descriptor


def _type_name(value: Any) -> str:
    if isinstance(value, bool):
        return 'bool'
    if isinstance(value, int):
        return 'integer'
    if isinstance(value, float):
        return 'double'
    if isinstance(value, str):
        return 'string'
    return type(value).__name__


def _coerce(name: str, value: Any, kind: type) -> Any:
    """The default value in the field's type (YAML writes 500 for 500.0, .inf for inf)."""
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if kind is float and isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            pass
    wrong_bool = isinstance(value, bool) and kind is not bool
    if wrong_bool or not isinstance(value, kind):
        raise ParameterError(
            f'default of parameter {name!r} must be a {kind.__name__}, got {value!r}'
        )
    return value


def declare_value(
    node: Node,
    name: str,
    default: Any,
    *,
    description: str = '',
    unit: str = '',
    value_range: tuple[Any, Any] | None = None,
    constraints: str = '',
) -> Any:
    """Declare one parameter and return its effective value (the override or ``default``).

    Raises :class:`ParameterError` naming the parameter for a wrong type, an out-of-range
    value (rclpy checks the range at declare time) or a NaN where a range is given.
    """
    kind = type(default)
    descriptor = descriptor_for(description, unit, value_range, constraints, kind)
    try:
        value = node.declare_parameter(name, default, descriptor).value
    except ParameterException as exc:
        raise _declare_error(node, name, default, value_range, exc) from None
    except (TypeError, ValueError) as exc:
        raise ParameterError(f'parameter {name!r}: {exc}') from None
    if value_range is not None and isinstance(value, (int, float)) and kind is not bool:
        low, high = value_range
        if not (low <= value <= high):  # also catches NaN
            raise ParameterError(f'parameter {name!r} = {value!r} is out of range [{low}, {high}]')
    return value


def _declare_error(
    node: Node, name: str, default: Any, value_range: tuple[Any, Any] | None, exc: Exception
) -> ParameterError:
    override = _override_value(node, name)
    expected = _type_name(default)
    if override is not None and _type_name(override) != expected:
        hint = ''
        if expected == 'double' and _type_name(override) == 'integer':
            hint = f' (write {override}.0)'
        return ParameterError(
            f'parameter {name!r} must be a {expected}{hint}, got {_type_name(override)} '
            f'{override!r}'
        )
    if value_range is not None:
        low, high = value_range
        return ParameterError(f'parameter {name!r} = {override!r} is out of range [{low}, {high}]')
    return ParameterError(f'parameter {name!r}: {" ".join(str(exc).split())}')


def _override_value(node: Node, name: str) -> Any:
    override = node._parameter_overrides.get(name)  # rclpy has no public accessor
    return None if override is None else override.value


def _field_kind(f: Field) -> type | None:
    annotation = f.type if isinstance(f.type, str) else getattr(f.type, '__name__', '')
    return _PY_TYPES.get(annotation.strip())


def _field_default(f: Field) -> Any:
    if f.default is not MISSING:
        return f.default
    if f.default_factory is not MISSING:
        return f.default_factory()
    return MISSING


def declare_dataclass(
    node: Node,
    cls: type,
    *,
    prefix: str = '',
    defaults: Mapping[str, Any] | None = None,
    exclude: Iterable[str] = (),
) -> dict[str, Any]:
    """Declare ``<prefix><field>`` for each init field of ``cls``; return {field: value}.

    ``defaults`` (e.g. a YAML section) wins over the dataclass defaults; a field with
    neither is an error. Unknown keys in ``defaults`` are an error too (a typo in YAML).
    """
    excluded = set(exclude)
    init_fields = [f for f in fields(cls) if f.init and f.name not in excluded]
    given = dict(defaults or {})
    unknown = set(given) - {f.name for f in init_fields} - excluded
    if unknown:
        names = ', '.join(sorted(prefix + n for n in unknown))
        raise ParameterError(f'unknown {cls.__name__} default(s): {names}')
    values: dict[str, Any] = {}
    for f in init_fields:
        name = prefix + f.name
        default = given.get(f.name, _field_default(f))
        if default is MISSING:
            raise ParameterError(f'parameter {name!r} has no default')
        kind = _field_kind(f)
        default = _coerce(name, default, kind) if kind is not None else default
        meta = f.metadata
        values[f.name] = declare_value(
            node,
            name,
            default,
            description=meta.get('description', ''),
            unit=meta.get('unit', ''),
            value_range=meta.get('range'),
            constraints=meta.get('constraints', ''),
        )
    return values


def _named_error(exc: Exception, names: Iterable[str], prefix: str, what: str) -> ParameterError:
    """Name the parameter that the dataclass's message starts with (its field name)."""
    message = ' '.join(str(exc).split())
    for field_name in sorted(names, key=len, reverse=True):
        if message.startswith(field_name + ' ') or message.startswith(f'{field_name}:'):
            return ParameterError(f'parameter {prefix + field_name!r}: {message}')
    return ParameterError(f'invalid {what} parameters: {message}')


def from_parameters(
    node: Node,
    cls: type[T],
    *,
    prefix: str = '',
    defaults: Mapping[str, Any] | None = None,
    exclude: Iterable[str] = (),
    extra: Mapping[str, Any] | None = None,
) -> T:
    """Declare the fields of ``cls`` (see :func:`declare_dataclass`) and construct it.

    ``extra`` supplies values for ``exclude``d fields that are not ROS parameters.
    The dataclass's own validation errors are re-raised as a :class:`ParameterError`
    naming ``<prefix><field>``.
    """
    values = declare_dataclass(node, cls, prefix=prefix, defaults=defaults, exclude=exclude)
    values.update(extra or {})
    try:
        return cls(**values)
    except (ValueError, TypeError) as exc:
        raise _named_error(exc, values, prefix, cls.__name__) from None


def declare_overrides(
    node: Node,
    cls: type,
    *,
    prefix: str,
    what: str = '',
) -> dict[str, float]:
    """Declare ``<prefix><field> = 0.0`` for each float field of ``cls``; return the non-zero.

    The plant's ``true_*`` deviations: 0.0 keeps the nominal value, anything else replaces
    it. The range is [0, inf] (every physical parameter is positive), so a negative or NaN
    override is rejected at declare time with a message naming it.
    """
    out: dict[str, float] = {}
    for f in fields(cls):
        if not f.init or _field_kind(f) is not float:
            continue
        meta = f.metadata
        description = meta.get('description', f.name)
        value = declare_value(
            node,
            prefix + f.name,
            0.0,
            description=f'{what}{description}; 0 = nominal',
            unit=meta.get('unit', ''),
            value_range=(0.0, math.inf),
        )
        if value != 0.0:
            out[f.name] = value
    return out


def model_from_parameters(node: Node, *, name: str = 'model_file') -> ModelParams:
    """Declare ``model_file`` (string, '' = the installed model.yaml) and load the model.

    The one way every node gets the nominal model (docs/spec.md §6: it lives once, in ehs_plant).
    A missing file or an invalid model becomes a :class:`ParameterError` naming
    ``model_file`` and the offending field.
    """
    path = declare_value(
        node,
        name,
        '',
        description='YAML file with the nominal model (section "model"); empty = the '
        'installed ehs_plant/config/model.yaml',
    )
    try:
        return load_model(path or None)
    except ConfigError as exc:
        raise ParameterError(f'parameter {name!r}: {" ".join(str(exc).split())}') from None
    except ValueError as exc:
        where = path or 'the installed model.yaml'
        message = ' '.join(str(exc).split())
        raise ParameterError(f'parameter {name!r} ({where}): {message}') from None


def unused_overrides(node: Node) -> list[str]:
    """Parameter overrides given to the node that it never declared (likely typos)."""
    overrides = node._parameter_overrides  # rclpy has no public accessor
    return sorted(name for name in overrides if not node.has_parameter(name))
