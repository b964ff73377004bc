# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""A node's declarations stated once (ehs_runtime.node_parameters): the ``--help`` rows, the
defaults that depend on earlier declarations, and the checks of ``declare``, without a node
(the rows against a running node: test/test_node_help.py)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import pytest

from ehs_runtime.node_help import HelpRow
from ehs_runtime.node_parameters import (
    Declared,
    ModelFile,
    NodeParameters,
    Overrides,
    Settings,
    StringArray,
    Value,
)
from ehs_runtime.params import Params, Spec, param


@dataclass(frozen=True)
class Mode(Params):
    what: ClassVar[str] = 'mode'

    mode: str = param('slow', 'how fast', choices=('slow', 'fast'))
    rate: int = param(10, 'a rate', unit='Hz', ge=1, runtime=True)


@dataclass(frozen=True)
class Gains(Params):
    what: ClassVar[str] = 'gains'

    k: float = param(1.0, 'a gain', gt=0.0, runtime=True)
    tau: float = param(0.5, 'a time constant', unit='s', gt=0.0)


MODE = Settings(Mode, defaults=lambda _: {'rate': 20})


def _gains(done: Declared) -> dict[str, object]:
    return {'k': 2.0 if done[MODE].mode == 'slow' else 4.0}


GAINS = Settings(Gains, prefix='g.', writable=True, defaults=_gains)


def test_help_rows_come_from_the_items_with_the_defaults_of_the_earlier_ones() -> None:
    rows = NodeParameters(MODE, GAINS, ModelFile()).help()
    assert [r.name for r in rows] == ['mode', 'rate', 'g.k', 'g.tau', 'model_file']
    by_name = {r.name: r for r in rows}
    assert by_name['rate'].default == 20
    assert by_name['g.k'].default == 2.0  # from the default mode
    assert not by_name['g.k'].read_only  # writable and runtime
    assert by_name['g.tau'].read_only  # writable group, but not a runtime field
    assert by_name['rate'].read_only  # runtime field of a read-only group
    assert rows[:2] == [
        HelpRow('mode', 'string', 'slow', 'slow | fast', '', 'how fast', True),
        HelpRow('rate', 'integer', 20, '[1, inf)', 'Hz', 'a rate', True),
    ]
    assert by_name['model_file'].type == 'string'
    assert 'model.yaml' in by_name['model_file'].description


def test_the_other_items_rows() -> None:
    rows = NodeParameters(
        Value('names', ['a', 'b'], Spec('some names')),
        Value('level', 3, Spec('a level', low=0.0, low_open=False)),
        StringArray('fed', 'fed   topics'),
        Overrides(Gains, prefix='true_', what='true '),
    ).help()
    assert [(r.name, r.type, r.default) for r in rows] == [
        ('names', 'string_array', ['a', 'b']),
        ('level', 'integer', 3),
        ('fed', 'string_array', None),
        ('true_k', 'double', 0.0),
        ('true_tau', 'double', 0.0),
    ]
    assert rows[2].description == 'fed topics'
    assert rows[3].description == 'true a gain; 0 = nominal'


def test_a_default_can_only_read_an_earlier_item() -> None:
    early = Settings(Gains, defaults=lambda done: {'k': float(done[late].rate)})
    late = Settings(Mode)
    with pytest.raises(KeyError, match='not declared before'):
        NodeParameters(early, late).help()
    assert NodeParameters(late, early).help()[2].default == 10.0


def test_declare_refuses_missing_or_stray_change_handlers_before_declaring() -> None:
    params = NodeParameters(MODE, GAINS)
    node = object()  # never touched: the checks come first
    with pytest.raises(TypeError, match='on_change'):
        params.declare(node, object())  # type: ignore[arg-type]
    with pytest.raises(TypeError, match='on_change'):
        params.declare(node, object(), on_change={MODE: print, GAINS: print})  # type: ignore[arg-type]
    with pytest.raises(TypeError, match='RuntimeParameters'):
        params.declare(node, on_change={GAINS: print})  # type: ignore[arg-type]
    with pytest.raises(TypeError, match='twice'):
        NodeParameters(MODE, MODE)
