# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""``--help`` of a node process: every parameter a node declares, without creating it.

Each node class has a ``parameter_help()`` hook returning :class:`HelpRow` rows: the
``help()`` of its :class:`~ehs_runtime.node_parameters.NodeParameters`, the very items its
``__init__`` declares (or, until a node adopts those, :func:`help_rows` of its settings
classes as ``from_parameters`` / ``RuntimeParameters`` declare them);
:func:`print_parameter_help` prints them for :func:`~ehs_runtime.lifecycle.run_nodes`.
No DDS participant is created.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

from rclpy.node import Node
from rclpy.parameter import Parameter

from ehs_runtime.params import Params, Spec
from ehs_runtime.ros_params import MODEL_FILE_SPEC, field_defaults


class HelpRow(NamedTuple):
    """One parameter as ``--help`` prints it (what its ROS descriptor says)."""

    name: str
    type: str
    default: Any
    range: str
    unit: str
    description: str
    read_only: bool


_HELP_TYPES = {bool: 'bool', int: 'integer', float: 'double', str: 'string'}


def _help_range(spec: Spec, kind: type) -> str:
    if spec.choices:
        return ' | '.join(map(str, spec.choices))
    if kind in (int, float) and (spec.bounded or kind is float):
        return spec.interval(kind) if spec.bounded else 'finite'
    return ''


def help_rows(
    cls: type[Params],
    *,
    prefix: str = '',
    defaults: Mapping[str, Any] | None = None,
    writable: bool = False,
) -> list[HelpRow]:
    """The rows of a settings class declared as ``from_parameters`` / ``RuntimeParameters``
    would (``writable``: its ``runtime`` fields may change while the node runs)."""
    return [
        help_row(name, kind, default, spec, writable=writable)
        for _field, name, kind, spec, default in field_defaults(
            cls, prefix=prefix, defaults=defaults
        )
    ]


def help_row(
    name: str, kind: type, default: Any, spec: Spec, *, writable: bool = False
) -> HelpRow:
    """One row: a field (or a lone value declared with ``declare_value``)."""
    return HelpRow(
        name,
        _HELP_TYPES.get(kind, kind.__name__),
        float(default) if kind is float and isinstance(default, int) else default,
        _help_range(spec, kind),
        spec.unit,
        ' '.join(spec.description.split()),
        not (writable and spec.runtime),
    )


def value_row(name: str, default: Any, spec: Spec, *, read_only: bool = True) -> HelpRow:
    """A lone value as ``ros_params.declare_value`` declares it; an array's type is the ROS
    parameter type of ``default`` (e.g. ``string_array``)."""
    kind = type(default)
    if kind in _HELP_TYPES:
        return help_row(name, kind, default, spec)._replace(read_only=read_only)
    type_name = Parameter.Type.from_parameter_value(default).name.lower()
    return HelpRow(
        name, type_name, default, '', spec.unit, ' '.join(spec.description.split()), read_only
    )


def string_array_row(name: str, description: str) -> HelpRow:
    """A string array as ``ros_params.declare_string_array`` declares it (unset)."""
    return HelpRow(name, 'string_array', None, '', '', ' '.join(description.split()), True)


def model_file_row(name: str = 'model_file') -> HelpRow:
    """``model_file`` as ``ros_params.model_from_parameters`` declares it."""
    return help_row(name, str, '', MODEL_FILE_SPEC)


def print_parameter_help(factories: Sequence[tuple[str, Callable[[], Node]]], label: str) -> int:
    """``--help``: every node's parameters from its settings classes; no node, no DDS.

    Returns 0. A factory without ``parameter_help`` is named as not describing its
    parameters (the ROS parameter services still do once it runs).
    """
    print(f'usage: {label} [--help] [--version] [--ros-args -p NAME:=VALUE | --params-file FILE]')
    for name, factory in factories:
        describe = getattr(factory, 'parameter_help', None)
        print(f'\n{name} parameters (name  type  default  range  unit  access  description):')
        if describe is None:
            print(
                '  (this node does not describe its parameters before it runs: use '
                '`ros2 param describe` on the running node)'
            )
            continue
        for row in describe():
            access = 'read-only' if row.read_only else 'runtime'
            print(
                f'  {row.name}  {row.type}  {row.default!r}  {row.range or "-"}  '
                f'{row.unit or "-"}  {access}  {row.description}'
            )
    return 0
