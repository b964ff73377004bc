# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""ROS parameters of every ehs_ppc node, from the fields of :mod:`ehs_runtime.params`.

Declaring (:func:`from_parameters`, :meth:`RuntimeParameters.declare`): one ROS parameter per
field of a :class:`~ehs_runtime.params.Params` class, named ``<prefix><field>``, with a
``ParameterDescriptor`` built from the field's :class:`~ehs_runtime.params.Spec`:

- ``description``: the field's description and ``[unit]``;
- ``additional_constraints``: the range in interval notation (which shows an open end, a
  thing ROS ranges cannot say), the allowed values and the field's own constraints;
- ``floating_point_range`` / ``integer_range``: the range's ends. ROS ranges are closed: an
  open float end is declared as the bound and the bound itself is refused by the field's
  check (at start and in the on-set callback alike); an open integer end is the next integer;
- ``read_only``: every parameter but the run-time ones of a :class:`RuntimeParameters` group;
- the default: a ``defaults`` mapping (a section of the package's YAML) or else the field's
  default, in the field's type (a YAML ``500`` declares the double 500.0).

The values read back are checked by the same :class:`~ehs_runtime.params.Spec` and the class is
constructed (its cross-field ``validate`` included). Any failure, rclpy's own exceptions
included, becomes a :class:`~ehs_runtime.errors.ParameterError` whose message is one line naming
the parameter, the value and what is allowed: ``parameter 'v_max' must be a number in
(0, inf) rad/s, got 0.0``; :func:`ehs_runtime.lifecycle.run_node` prints it and exits 2.

Run time (:class:`RuntimeParameters`): one on-set callback per node checks a
``set_parameters`` request with the same metadata and either refuses it with that reason
(``SetParametersResult(successful=False, reason=...)``; rclpy itself refuses a read-only
parameter, a wrong type or a value outside the closed ROS range) or accepts it and holds the
new settings. The node calls :meth:`RuntimeParameters.apply_pending` at its next sample
boundary (before it computes the sample, never during one), which hands the new settings to
the node's ``on_change`` and logs what changed. The ROS parameter shows the new value from
acceptance on; the node uses it from its next sample on.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Iterator, Mapping
from typing import Any, TypeVar

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter

from ehs_runtime.config import load_model
from ehs_runtime.errors import ConfigError, ParameterError
from ehs_runtime.model import ModelParams
from ehs_runtime.params import KINDS, FieldError, Params, Spec, field_specs

__all__ = [
    'MODEL_FILE_SPEC',
    'RuntimeParameters',
    'construct',
    'declare_overrides',
    'declare_string_array',
    'declare_value',
    'descriptor_for',
    'field_defaults',
    'from_parameters',
    'model_from_parameters',
    'override_specs',
    'unused_overrides',
]

P = TypeVar('P', bound=Params)

_INT64_MAX = 2**63 - 1
_TYPE_NAMES = {bool: 'bool', int: 'integer', float: 'double', str: 'string'}


def _int_bound(value: float, open_end: bool, inward: int) -> int:
    """A range end as a closed int64 bound (an open end moves one ``inward``)."""
    if math.isinf(value):
        return _INT64_MAX if value > 0 else -_INT64_MAX
    return int(value) + (inward if open_end else 0)


def descriptor_for(
    spec: Spec, kind: type | None, *, read_only: bool = True
) -> ParameterDescriptor:
    """The ``ParameterDescriptor`` of a field (see the module docstring)."""
    text = spec.description
    if spec.unit:
        text = f'{text} [{spec.unit}]' if text else f'[{spec.unit}]'
    notes = []
    if kind in (int, float) and spec.bounded:
        notes.append(f'in {spec.interval(kind)}')
    if spec.choices:
        notes.append(' | '.join(map(str, spec.choices)))
    if spec.constraints:
        notes.append(spec.constraints)
    descriptor = ParameterDescriptor(
        description=text, additional_constraints='; '.join(notes), read_only=read_only
    )
    if spec.bounded and kind is int:
        descriptor.integer_range = [
            IntegerRange(
                from_value=_int_bound(spec.low, spec.low_open, 1),
                to_value=_int_bound(spec.high, spec.high_open, -1),
                step=1,
            )
        ]
    elif spec.bounded and kind is float:
        descriptor.floating_point_range = [
            FloatingPointRange(from_value=spec.low, to_value=spec.high, step=0.0)
        ]
    return descriptor


def _type_name(value: Any) -> str:
    return _TYPE_NAMES.get(type(value), type(value).__name__)


def _field_message(name: str, exc: FieldError) -> str:
    return f'parameter {name!r} {exc.requirement}, got {exc.value!r}'


def _coerce(name: str, value: Any, kind: type | None) -> Any:
    """A default in the field's type (YAML writes 500 for 500.0 and may leave '.inf')."""
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if kind is float and isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            pass
    wrong_bool = isinstance(value, bool) and kind is not bool
    if kind is not None and (wrong_bool or not isinstance(value, kind)):
        raise ParameterError(
            f'default of parameter {name!r} must be a {kind.__name__}, got {value!r}'
        )
    return value


def _override_value(node: Node, name: str) -> Any:
    override = node._parameter_overrides.get(name)  # rclpy has no public accessor
    return None if override is None else override.value


def _declare_error(
    node: Node, name: str, default: Any, kind: type | None, spec: Spec, exc: Exception
) -> ParameterError:
    """rclpy refused an override at declare time: say why in the field's terms."""
    override = _override_value(node, name)
    expected = _type_name(default)
    if override is not None and _type_name(override) != expected:
        hint = (
            f' (write {override}.0)' if expected == 'double' and isinstance(override, int) else ''
        )
        return ParameterError(
            f'parameter {name!r} must be a {expected}{hint}, got {_type_name(override)} '
            f'{override!r}'
        )
    if kind is not None and override is not None:
        try:
            spec.check(name, override, kind)
        except FieldError as error:
            return ParameterError(_field_message(name, error))
    return ParameterError(f'parameter {name!r}: {" ".join(str(exc).split())}')


def declare_value(
    node: Node,
    name: str,
    default: Any,
    spec: Spec | None = None,
    *,
    description: str = '',
    read_only: bool = True,
) -> Any:
    """Declare one parameter and return its checked value (the override or ``default``).

    ``spec`` (default: only ``description``) gives the descriptor and the check; the type is
    that of ``default`` (a list is declared as an array and not checked further).
    """
    spec = spec if spec is not None else Spec(description)
    kind = type(default) if type(default) in KINDS.values() else None
    descriptor = descriptor_for(spec, kind, read_only=read_only)
    try:
        value = node.declare_parameter(name, default, descriptor).value
    except ParameterException as exc:
        raise _declare_error(node, name, default, kind, spec, exc) from None
    except (TypeError, ValueError) as exc:
        raise ParameterError(f'parameter {name!r}: {exc}') from None
    if kind is None:
        return value
    try:
        return spec.check(name, value, kind)
    except FieldError as exc:
        raise ParameterError(_field_message(name, exc)) from None


def declare_string_array(node: Node, name: str, description: str) -> list[str]:
    """Declare a read-only string array, unset unless overridden; return it (``[]`` unset).

    (:func:`declare_value` cannot give it an empty default: rclpy declares an empty list as
    a byte array, and then refuses a string array override.)
    """
    descriptor = ParameterDescriptor(description=description, read_only=True)
    try:
        value = node.declare_parameter(name, Parameter.Type.STRING_ARRAY, descriptor).value
    except ParameterException as exc:
        raise ParameterError(f'parameter {name!r}: {exc}') from None
    return list(value or ())


def _defaults(cls: type) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:
            out[f.name] = f.default
        elif f.default_factory is not dataclasses.MISSING:
            out[f.name] = f.default_factory()
    return out


def field_defaults(
    cls: type[Params],
    *,
    prefix: str = '',
    defaults: Mapping[str, Any] | None = None,
    exclude: Iterable[str] = (),
) -> Iterator[tuple[str, str, type, Spec, Any]]:
    """``(field, name, type, spec, default)`` of every parameter ``<prefix><field>`` of
    ``cls`` as it is declared, in order: the default from ``defaults`` (e.g. a YAML section)
    or else the field's, in the field's type.

    An unknown key in ``defaults`` (a typo in YAML), a field without a default or a default
    of the wrong type is a :class:`ParameterError`. What :func:`from_parameters` and
    :meth:`RuntimeParameters.declare` declare, and what ``--help`` lists
    (:mod:`ehs_runtime.node_parameters`).
    """
    excluded = set(exclude)
    given = dict(defaults or {})
    unknown = set(given) - set(cls.field_names()) - excluded
    if unknown:
        names = ', '.join(sorted(prefix + n for n in unknown))
        raise ParameterError(f'unknown {cls.what} default(s): {names}')
    own = _defaults(cls)
    for name, kind, spec in field_specs(cls):
        if name in excluded:
            continue
        full = prefix + name
        if name not in given and name not in own:
            raise ParameterError(f'parameter {full!r} has no default')
        yield name, full, kind, spec, _coerce(full, given.get(name, own.get(name)), kind)


def _declare_fields(
    node: Node,
    cls: type[Params],
    prefix: str,
    defaults: Mapping[str, Any] | None,
    exclude: Iterable[str],
    writable: bool,
) -> dict[str, Any]:
    """Declare ``<prefix><field>`` for each field of ``cls``; return {field: value}."""
    values: dict[str, Any] = {}
    fields = field_defaults(cls, prefix=prefix, defaults=defaults, exclude=exclude)
    for name, full, _kind, spec, default in fields:
        read_only = not (writable and spec.runtime)
        values[name] = declare_value(node, full, default, spec, read_only=read_only)
    return values


def construct(cls: type[P], values: Mapping[str, Any], prefix: str = '') -> P:
    """``cls(**values)``; a refused value as a one-line :class:`ParameterError` naming the
    parameter ``<prefix><field>``."""
    try:
        return cls(**values)
    except FieldError as exc:
        raise ParameterError(_field_message(prefix + exc.name, exc)) from None
    except (ValueError, TypeError) as exc:
        raise ParameterError(
            f'invalid {cls.what} parameters: {" ".join(str(exc).split())}'
        ) from None


def from_parameters(
    node: Node,
    cls: type[P],
    *,
    prefix: str = '',
    defaults: Mapping[str, Any] | None = None,
    exclude: Iterable[str] = (),
    extra: Mapping[str, Any] | None = None,
) -> P:
    """Declare the fields of ``cls`` as read-only parameters and construct it.

    ``defaults`` (e.g. a YAML section) wins over the field defaults; an unknown key in it is
    an error (a typo in YAML). ``extra`` supplies values for ``exclude``d fields that are not
    ROS parameters.
    """
    values = _declare_fields(node, cls, prefix, defaults, exclude, writable=False)
    values.update(extra or {})
    return construct(cls, values, prefix)


class _Group:
    """One Params instance a node runs with, and what it does with a new one."""

    __slots__ = ('check', 'current', 'on_change', 'pending', 'prefix')

    def __init__(
        self,
        prefix: str,
        current: Params,
        on_change: Callable[[Any], None],
        check: Callable[[Any], str | None] | None = None,
    ) -> None:
        self.prefix = prefix
        self.current = current
        self.pending: Params | None = None
        self.on_change = on_change
        self.check = check


class RuntimeParameters:
    """The parameters a running node may change, through one on-set callback.

    Parameters
    ----------
    node : the node; the callback is registered at once (before the node declares anything,
        so it sees the declarations too and lets them through).

    Attributes
    ----------
    pending : whether accepted changes wait for :meth:`apply_pending` (cheap to test in a
        sample's hot path).
    applied : how many changes were applied so far.
    """

    def __init__(self, node: Node) -> None:
        self.node = node
        self.pending = False
        self.applied = 0
        self._groups: list[_Group] = []
        self._fields: dict[str, tuple[_Group, str]] = {}
        node.add_on_set_parameters_callback(self._on_set)

    def declare(
        self,
        cls: type[P],
        *,
        on_change: Callable[[P], None],
        prefix: str = '',
        defaults: Mapping[str, Any] | None = None,
        check: Callable[[P], str | None] | None = None,
    ) -> P:
        """Like :func:`from_parameters`, with the fields marked ``runtime`` writable.

        ``on_change(new)`` receives the new settings at the sample boundary
        (:meth:`apply_pending`); it must apply them and not fail. ``check(new)``, when given,
        judges a valid change against the node's state when it is requested: a reason
        refuses it (e.g. an engagement stamp that has already passed).
        """
        values = _declare_fields(self.node, cls, prefix, defaults, (), writable=True)
        instance = construct(cls, values, prefix)
        group = _Group(prefix, instance, on_change, check)
        self._groups.append(group)
        for name in cls.runtime_fields():
            self._fields[prefix + name] = (group, name)
        return instance

    def _on_set(self, parameters: list[Parameter]) -> SetParametersResult:
        changes: dict[_Group, dict[str, Any]] = {}
        for parameter in parameters:
            entry = self._fields.get(parameter.name)
            if entry is not None:  # else being declared, or not ours (use_sim_time)
                group, name = entry
                changes.setdefault(group, {})[name] = parameter.value
        staged = []
        for group, values in changes.items():
            base = group.pending if group.pending is not None else group.current
            try:
                staged.append((group, base.with_values(values)))
            except FieldError as exc:
                return SetParametersResult(
                    successful=False, reason=_field_message(group.prefix + exc.name, exc)
                )
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        for group, new in staged:
            reason = group.check(new) if group.check is not None else None
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        for group, new in staged:
            group.pending = new
            self.pending = True
        return SetParametersResult(successful=True)

    def apply_pending(self) -> None:
        """Hand every accepted change to its ``on_change``; call it at a sample boundary."""
        self.pending = False
        for group in self._groups:
            new = group.pending
            if new is None:
                continue
            old = group.current.as_dict()
            changed = [
                f'{group.prefix}{name} = {value!r}'
                for name, value in new.as_dict().items()
                if value != old[name]
            ]
            group.pending = None
            group.current = new
            group.on_change(new)
            self.applied += 1
            self.node.get_logger().info(f'parameters applied: {", ".join(changed) or "none"}')


def declare_overrides(
    node: Node,
    cls: type[Params],
    *,
    prefix: str,
    what: str = '',
) -> dict[str, float]:
    """Declare ``<prefix><field> = 0.0`` for each float field of ``cls``; return the non-zero.

    The plant's ``true_*`` deviations: 0.0 keeps the nominal value, anything else replaces
    it. The range is [0, inf) (every physical parameter is positive), so a negative, NaN or
    infinite override is refused at declare time with a message naming it.
    """
    out: dict[str, float] = {}
    for name, override in override_specs(cls, what):
        value = declare_value(node, prefix + name, 0.0, override)
        if value != 0.0:
            out[name] = value
    return out


def override_specs(cls: type[Params], what: str = '') -> list[tuple[str, Spec]]:
    """``(field, spec)`` of the overrides :func:`declare_overrides` declares (default 0.0)."""
    return [
        (
            name,
            Spec(
                f'{what}{spec.description}; 0 = nominal', unit=spec.unit, low=0.0, low_open=False
            ),
        )
        for name, kind, spec in field_specs(cls)
        if kind is float
    ]


#: The ``model_file`` parameter (a string, read-only; '' = the installed model.yaml).
MODEL_FILE_SPEC = Spec(
    'YAML file with the nominal model (section "model"); empty = the installed '
    'ehs_runtime/config/model.yaml'
)


def model_from_parameters(node: Node, *, name: str = 'model_file') -> ModelParams:
    """Declare ``model_file`` (string, '' = the installed model.yaml) and load the model.

    The one way every node gets the nominal model (it lives once, in
    ehs_runtime/config/model.yaml). A missing file or an invalid model becomes a
    :class:`ParameterError` naming ``model_file`` and the offending field.
    """
    path = declare_value(node, name, '', MODEL_FILE_SPEC)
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
