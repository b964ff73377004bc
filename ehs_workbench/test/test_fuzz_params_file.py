# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Fuzzed ROS parameter files: our writer, our reader, and their round trip.

The nodes' ``--params-file`` is parsed by rcl (rclpy) alone; no ehs_ppc code reads it for a
node. What ehs_ppc writes and reads is tested here:

- :func:`ehs_workbench.node_params.write_params_file` of any parameters a node can have
  (floats with NaN, ±inf, subnormals and huge values, ints, bools, strings of any text,
  arrays) reads back with exactly the values written, node by node, and
  :func:`ehs_workbench.bag.format.plant_parameters` (the recorder and ``load_run`` read the
  plant's period and duration with it from the text a bag stores) gives the plant's;
- the parameters of real runs (case 1 and case 2, every controller, lockstep and real time)
  survive the round trip;
- :func:`plant_parameters` of any text (damaged files, random bytes decoded, deep nesting,
  mutated documents) is a mapping and never raises.

``EHS_FUZZ=thorough`` runs many more examples.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
import yaml
from fuzz_strategies import fuzz, mutated, mutated_bytes
from hypothesis import given
from hypothesis import strategies as st

from ehs_runtime.contract import NAMESPACE
from ehs_workbench.bag.format import plant_parameters
from ehs_workbench.node_params import node_parameters, write_params_file
from ehs_workbench.scenario import load_scenario

TEXT = st.text(alphabet=st.characters(exclude_categories=('Cs',)), max_size=30)
NAMES = st.from_regex(r'[a-z][a-z0-9_]{0,12}(\.[a-z][a-z0-9_]{0,8})?', fullmatch=True)
SCALARS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(2**63), 2**63 - 1),
    st.booleans(),
    TEXT,
)
VALUES = st.one_of(
    SCALARS,
    st.lists(st.floats(allow_nan=False), max_size=4),
    st.lists(st.integers(-(2**63), 2**63 - 1), max_size=4),
    st.lists(TEXT, min_size=1, max_size=3),
)
PARAMS = st.dictionaries(
    st.sampled_from(['plant', 'estimator', 'planner', 'controller', 'valve_driver']),
    st.dictionaries(NAMES, VALUES, max_size=6),
    min_size=1,
)


@pytest.fixture(scope='module')
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp('params_files')


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and a == b


def _round_trip(params: dict[str, dict[str, Any]], path: Path) -> None:
    write_params_file(params, path)
    text = path.read_text(encoding='utf-8')
    doc = yaml.safe_load(text)
    assert list(doc) == [f'{NAMESPACE}/{node}' for node in params]
    for node, values in params.items():
        back = doc[f'{NAMESPACE}/{node}']['ros__parameters']
        assert list(back) == list(values)
        for name, value in values.items():
            assert _same(back[name], list(value) if isinstance(value, tuple) else value), (
                name,
                value,
                back[name],
            )
    plant = plant_parameters(text)
    assert plant == ({} if 'plant' not in params else doc[f'{NAMESPACE}/plant']['ros__parameters'])


@fuzz(100)
@given(PARAMS)
def test_any_parameters_survive_the_params_file_round_trip(folder: Path, params):
    _round_trip(params, folder / 'params.yaml')


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
@pytest.mark.parametrize('scenario', ['case1', 'case2'])
@pytest.mark.parametrize('controller', ['proposed', 'deso_bc', 'seso_bc'])
def test_the_parameters_of_real_runs_survive_the_round_trip(
    folder: Path, scenario: str, controller: str, mode: str
):
    params = node_parameters(load_scenario(scenario), controller, mode)
    _round_trip(params, folder / f'{scenario}_{controller}_{mode}.yaml')


REAL = yaml.safe_load(
    yaml.safe_dump(
        {
            f'{NAMESPACE}/plant': {'ros__parameters': {'period': 1.0e-3, 'duration': 10.0}},
            f'{NAMESPACE}/controller': {'ros__parameters': {'k1': 350.0}},
        }
    )
)


@fuzz(60)
@given(
    st.one_of(
        st.builds(lambda d: yaml.safe_dump(d, sort_keys=False), mutated(REAL)),
        mutated_bytes(yaml.safe_dump(REAL).encode()).map(
            lambda b: b.decode('utf-8', errors='replace')
        ),
        TEXT,
        st.sampled_from([10, 3_000]).map(lambda n: 'a: ' + '[' * n + ']' * n),
    )
)
def test_plant_parameters_of_any_text_is_a_mapping(text: str):
    assert isinstance(plant_parameters(text), dict)
