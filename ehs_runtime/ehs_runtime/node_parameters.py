# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""A node's ROS parameters stated once: what its ``__init__`` declares and ``--help`` lists.

A node class lists its declarations, in declaration order, in one :class:`NodeParameters`
of items (:class:`Settings`, :class:`ModelFile`, :class:`Value`, :class:`StringArray`,
:class:`Overrides`)::

    SETTINGS = Settings(PlannerNodeSettings, writable=True)
    MODEL = ModelFile()
    FILTER = Settings(
        PlannerParams,
        writable=True,
        defaults=lambda done: load_planner_params(model=done[MODEL]).as_dict(),
    )

    class PlannerNode(Node):
        PARAMETERS = NodeParameters(SETTINGS, MODEL, FILTER)

        @classmethod
        def parameter_help(cls) -> list[HelpRow]:
            return cls.PARAMETERS.help()

        def __init__(self) -> None:
            super().__init__('planner')
            self.live_params = RuntimeParameters(self)
            declared = self.PARAMETERS.declare(
                self,
                self.live_params,
                on_change={SETTINGS: self._set_settings, FILTER: self._set_params},
            )
            self.settings = declared[SETTINGS]  # a PlannerNodeSettings

- :meth:`NodeParameters.declare` declares every item on the node, in order, through
  :mod:`ehs_runtime.ros_params` (a ``writable`` :class:`Settings` on the node's
  :class:`~ehs_runtime.ros_params.RuntimeParameters`, with its ``on_change`` and optional
  ``check``), and returns the values by item (:class:`Declared`);
- :meth:`NodeParameters.help` builds the :class:`~ehs_runtime.node_help.HelpRow` of the same
  items without a node.

A ``defaults`` factory receives the values declared before it (``done[ITEM]``; a later item
is a ``KeyError``). For ``--help`` those are the values a node started without overrides
would get, so a default that depends on an earlier declaration (the planner's filter on the
model, the controller's gains on its variant) is the same in both.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from rclpy.node import Node
from rclpy.parameter import Parameter

from ehs_runtime.config import load_model
from ehs_runtime.model import ModelParams
from ehs_runtime.node_help import HelpRow
from ehs_runtime.params import Params, Spec
from ehs_runtime.ros_params import (
    MODEL_FILE_SPEC,
    RuntimeParameters,
    construct,
    declare_overrides,
    declare_string_array,
    declare_value,
    field_defaults,
    from_parameters,
    model_from_parameters,
    override_specs,
)

__all__ = [
    'Declaration',
    'Declared',
    'ModelFile',
    'NodeParameters',
    'Overrides',
    'Settings',
    'StringArray',
    'Value',
]

T = TypeVar('T')
P = TypeVar('P', bound=Params)

#: A writable item's run-time changes: ``(live_params, on_change(new), check(new) -> reason)``.
_Change = tuple[RuntimeParameters, Callable[[Any], None], Callable[[Any], str | None] | None]

_HELP_TYPES = {bool: 'bool', int: 'integer', float: 'double', str: 'string'}


def _help_range(spec: Spec, kind: type) -> str:
    if spec.choices:
        return ' | '.join(map(str, spec.choices))
    if kind in (int, float) and (spec.bounded or kind is float):
        return spec.interval(kind) if spec.bounded else 'finite'
    return ''


def _row(name: str, kind: type, default: Any, spec: Spec, *, read_only: bool = True) -> HelpRow:
    """The row of a ``bool``/``int``/``float``/``str`` parameter checked by ``spec``."""
    return HelpRow(
        name,
        _HELP_TYPES.get(kind, kind.__name__),
        float(default) if kind is float and isinstance(default, int) else default,
        _help_range(spec, kind),
        spec.unit,
        ' '.join(spec.description.split()),
        read_only,
    )


class Declaration(Generic[T]):
    """One item of a :class:`NodeParameters`: some parameters and the value they give."""

    #: Whether the item has run-time parameters (it needs an ``on_change``).
    writable: bool = False

    def declare(self, node: Node, done: Declared, change: _Change | None) -> T:
        """Declare the parameters on ``node``; the value (``change``: when ``writable``)."""
        raise NotImplementedError

    def rows(self, done: Declared) -> list[HelpRow]:
        """The ``--help`` rows of what :meth:`declare` declares."""
        raise NotImplementedError

    def default(self, done: Declared) -> T:
        """The value :meth:`declare` gives without overrides."""
        raise NotImplementedError


@dataclass(frozen=True, eq=False)
class Settings(Declaration[P]):
    """The fields of a settings class as parameters ``<prefix><field>``.

    ``writable``: declared on the node's :class:`~ehs_runtime.ros_params.RuntimeParameters`
    (its ``runtime`` fields may change while the node runs), else read-only
    (:func:`~ehs_runtime.ros_params.from_parameters`). ``defaults(done)``: the defaults
    that win over the field defaults (e.g. a YAML section), from the earlier values.
    """

    cls: type[P]
    prefix: str = ''
    writable: bool = False
    defaults: Callable[[Declared], Mapping[str, Any]] | None = None

    def _defaults(self, done: Declared) -> Mapping[str, Any] | None:
        return None if self.defaults is None else self.defaults(done)

    def _fields(self, done: Declared) -> Iterator[tuple[str, str, type, Spec, Any]]:
        return field_defaults(self.cls, prefix=self.prefix, defaults=self._defaults(done))

    def declare(self, node: Node, done: Declared, change: _Change | None) -> P:
        defaults = self._defaults(done)
        if change is None:
            return from_parameters(node, self.cls, prefix=self.prefix, defaults=defaults)
        live, on_change, check = change
        return live.declare(
            self.cls, on_change=on_change, prefix=self.prefix, defaults=defaults, check=check
        )

    def rows(self, done: Declared) -> list[HelpRow]:
        return [
            _row(name, kind, default, spec, read_only=not (self.writable and spec.runtime))
            for _field, name, kind, spec, default in self._fields(done)
        ]

    def default(self, done: Declared) -> P:
        values = {
            field: spec.check(name, default, kind)
            for field, name, kind, spec, default in self._fields(done)
        }
        return construct(self.cls, values, self.prefix)


@dataclass(frozen=True, eq=False)
class ModelFile(Declaration[ModelParams]):
    """``model_file`` and the nominal model it names
    (:func:`~ehs_runtime.ros_params.model_from_parameters`)."""

    name: str = 'model_file'

    def declare(self, node: Node, done: Declared, change: _Change | None) -> ModelParams:
        return model_from_parameters(node, name=self.name)

    def rows(self, done: Declared) -> list[HelpRow]:
        return [_row(self.name, str, '', MODEL_FILE_SPEC)]

    def default(self, done: Declared) -> ModelParams:
        return load_model(None)


@dataclass(frozen=True, eq=False)
class Value(Declaration[Any]):
    """One read-only value (:func:`~ehs_runtime.ros_params.declare_value`): a
    ``bool``/``int``/``float``/``str`` checked by ``spec``, or an array."""

    name: str
    value: Any
    spec: Spec

    def declare(self, node: Node, done: Declared, change: _Change | None) -> Any:
        return declare_value(node, self.name, self.value, self.spec)

    def rows(self, done: Declared) -> list[HelpRow]:
        kind = type(self.value)
        if kind in _HELP_TYPES:
            return [_row(self.name, kind, self.value, self.spec)]
        kind_name = Parameter.Type.from_parameter_value(self.value).name.lower()  # an array
        description = ' '.join(self.spec.description.split())
        return [HelpRow(self.name, kind_name, self.value, '', self.spec.unit, description, True)]

    def default(self, done: Declared) -> Any:
        return self.value


@dataclass(frozen=True, eq=False)
class StringArray(Declaration[list[str]]):
    """A read-only string array, unset unless overridden
    (:func:`~ehs_runtime.ros_params.declare_string_array`; ``[]`` unset)."""

    name: str
    description: str

    def declare(self, node: Node, done: Declared, change: _Change | None) -> list[str]:
        return declare_string_array(node, self.name, self.description)

    def rows(self, done: Declared) -> list[HelpRow]:
        description = ' '.join(self.description.split())
        return [HelpRow(self.name, 'string_array', None, '', '', description, True)]

    def default(self, done: Declared) -> list[str]:
        return []


@dataclass(frozen=True, eq=False)
class Overrides(Declaration[dict[str, float]]):
    """``<prefix><field> = 0.0`` for each float field of ``cls``; the non-zero ones
    (:func:`~ehs_runtime.ros_params.declare_overrides`)."""

    cls: type[Params]
    prefix: str
    what: str = ''

    def declare(self, node: Node, done: Declared, change: _Change | None) -> dict[str, float]:
        return declare_overrides(node, self.cls, prefix=self.prefix, what=self.what)

    def rows(self, done: Declared) -> list[HelpRow]:
        return [
            _row(self.prefix + name, float, 0.0, spec)
            for name, spec in override_specs(self.cls, self.what)
        ]

    def default(self, done: Declared) -> dict[str, float]:
        return {}


class Declared:
    """The values of a node's declarations, by item: ``declared[ITEM]``.

    Only the items before the one being declared can be read (all of them once
    :meth:`NodeParameters.declare` returns). For ``--help`` an item's value is its
    :meth:`Declaration.default`, computed when first read.
    """

    def __init__(self, items: tuple[Declaration[Any], ...], *, defaults: bool) -> None:
        self._index = {item: i for i, item in enumerate(items)}
        self._values: dict[Declaration[Any], Any] = {}
        self._defaults = defaults
        self._upto = 0  # the items before this position can be read

    def __getitem__(self, item: Declaration[T]) -> T:
        position = self._index.get(item)
        if position is None or position >= self._upto:
            raise KeyError(f'{item!r} is not declared before this point')
        if item not in self._values:  # --help: the value without overrides
            upto, self._upto = self._upto, position
            try:
                self._values[item] = item.default(self)
            finally:
                self._upto = upto
        value: T = self._values[item]
        return value

    def _done(self, item: Declaration[Any], value: Any = None) -> None:
        """``item`` is declared (with ``value``, unless for ``--help``)."""
        if not self._defaults:
            self._values[item] = value
        self._upto = self._index[item] + 1


class NodeParameters:
    """Every ROS parameter of a node: its declaration items, in declaration order."""

    def __init__(self, *items: Declaration[Any]) -> None:
        if len(set(items)) != len(items):
            raise TypeError('an item is listed twice')
        self.items = items

    def declare(
        self,
        node: Node,
        live: RuntimeParameters | None = None,
        *,
        on_change: Mapping[Declaration[Any], Callable[[Any], None]] | None = None,
        check: Mapping[Declaration[Any], Callable[[Any], str | None]] | None = None,
    ) -> Declared:
        """Declare every item on ``node``, in order; their values.

        ``live``: the node's :class:`~ehs_runtime.ros_params.RuntimeParameters`, needed by
        ``writable`` items; ``on_change[item](new)`` takes a run-time change of each of them
        (at the sample boundary), ``check[item](new)`` may refuse one with a reason. Raises
        :class:`~ehs_runtime.errors.ParameterError` for a bad override.
        """
        handlers = dict(on_change or {})
        checks = dict(check or {})
        writable = {item for item in self.items if item.writable}
        if set(handlers) != writable or not set(checks) <= writable:
            raise TypeError('on_change must name every writable item, check only those')
        if writable and live is None:
            raise TypeError("writable items need the node's RuntimeParameters")
        done = Declared(self.items, defaults=False)
        for item in self.items:
            change = None
            if item.writable and live is not None:
                change = (live, handlers[item], checks.get(item))
            done._done(item, item.declare(node, done, change))
        return done

    def help(self) -> list[HelpRow]:
        """The ``--help`` rows of every item, in order (no node is created)."""
        done = Declared(self.items, defaults=True)
        rows: list[HelpRow] = []
        for item in self.items:
            rows += item.rows(done)
            done._done(item)
        return rows
