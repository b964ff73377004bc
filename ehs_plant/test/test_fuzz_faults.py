# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Fuzzed fault YAML of the emulated board (:func:`ehs_plant.emulator.faults.load_fault_plan`).

A valid fault file (keys under ``faults:`` or at the top level) with mutated values (NaN,
inf, negative, huge, wrong types, missing and unknown keys, deep nesting) and as damaged
bytes (truncated, bit-flipped, random, non-UTF-8): either a
:class:`~ehs_runtime.errors.ConfigError` naming the file, or a plan that holds exactly the
values of the file (defaults for the rest) and rebuilds from them. ``EHS_FUZZ=thorough``
runs many more examples.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
import yaml
from fuzz_strategies import attempt, fuzz, mutated, mutated_bytes
from hypothesis import given
from hypothesis import strategies as st

from ehs_plant.emulator.faults import FaultPlan, load_fault_plan
from ehs_runtime.errors import ConfigError

VALID: dict[str, Any] = {
    'drop': 1.0,
    'corrupt': 0.1,
    'delay': 2.0,
    'delay_ms': 5.0,
    'freeze_at': 3.0,
    'freeze_for': 0.5,
    'reboot_at': math.inf,
    'seed': 7,
}
DOCS = st.sampled_from([{'faults': VALID}, dict(VALID)])


@pytest.fixture(scope='module')
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp('faults')


def test_the_valid_fault_file_loads_both_ways(folder: Path):
    for doc in ({'faults': VALID}, VALID):
        path = folder / 'valid.yaml'
        path.write_text(yaml.safe_dump(doc))
        plan = load_fault_plan(path, {})
        assert plan.as_dict() == {**FaultPlan().as_dict(), **VALID}


def _check(path: Path, plan: FaultPlan, doc: Any) -> None:
    assert FaultPlan.from_mapping(plan.as_dict()) == plan
    values = (doc['faults'] if 'faults' in doc else doc) or {}
    defaults = FaultPlan().as_dict()
    for name, value in plan.as_dict().items():
        given = values.get(name, defaults[name])
        # An integer given for a float field is stored as the nearest double.
        assert value == (float(given) if isinstance(value, float) else given), name


@fuzz(200)
@given(DOCS.flatmap(mutated))
def test_a_mutated_fault_file_is_refused_or_holds_its_values(folder: Path, doc: Any):
    path = folder / 'faults.yaml'
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')
    plan, error = attempt(load_fault_plan, path, {}, errors=(ConfigError,))
    if plan is None:
        assert str(path) in str(error)
        assert '\n' not in str(error)
        return
    _check(path, plan, doc)


@fuzz(150)
@given(st.one_of(mutated_bytes(yaml.safe_dump({'faults': VALID}).encode()), st.binary()))
def test_fault_file_bytes_damaged_are_refused_or_a_plan(folder: Path, data: bytes):
    path = folder / 'faults_bytes.yaml'
    path.write_bytes(data)
    plan, error = attempt(load_fault_plan, path, {}, errors=(ConfigError,))
    if plan is None:
        assert str(path) in str(error)
        return
    assert FaultPlan.from_mapping(plan.as_dict()) == plan
