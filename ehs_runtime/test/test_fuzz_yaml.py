# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Fuzzed YAML readers of ehs_runtime: :func:`load_yaml`, :func:`load_model`, ``Params``.

- :func:`load_yaml` on any bytes (random, non-UTF-8, a valid file damaged, deep nesting):
  a mapping or a :class:`ConfigError`, nothing else;
- :func:`load_model` on the installed model.yaml with mutated values (NaN, inf, huge, an int
  beyond the float range, wrong types, missing and unknown keys) and as damaged bytes: an
  :class:`EhsError`, or a model whose every value, derived coefficients included, is finite
  and which rebuilds from its own values;
- ``Params.from_mapping`` of any mapping: the settings or a :class:`ParameterError`.

``EHS_FUZZ=thorough`` runs many more examples.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, ClassVar

import pytest
import yaml
from fuzz_strategies import GARBAGE, attempt, fuzz, mutated, mutated_bytes
from hypothesis import given
from hypothesis import strategies as st

from ehs_runtime.config import config_path, load_model, load_yaml
from ehs_runtime.errors import ConfigError, EhsError, ParameterError
from ehs_runtime.model import ModelParams
from ehs_runtime.params import Params, field_specs, param

MODEL_YAML = config_path('ehs_runtime', 'model.yaml')
DOC: dict[str, Any] = load_yaml(MODEL_YAML)


@pytest.fixture(scope='module')
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp('runtime_yaml')


def _check_model(model: ModelParams) -> None:
    for f in dataclasses.fields(model):
        assert math.isfinite(getattr(model, f.name)), f.name
    assert ModelParams.from_mapping(model.as_dict()) == model


@fuzz(200)
@given(st.one_of(mutated_bytes(MODEL_YAML.read_bytes()), st.binary(max_size=300)))
def test_load_yaml_of_any_bytes_is_a_mapping_or_a_config_error(folder: Path, data: bytes):
    path = folder / 'any.yaml'
    path.write_bytes(data)
    doc, error = attempt(load_yaml, path, errors=(ConfigError,))
    if error is not None:
        assert '\n' not in str(error)
        assert str(path) in str(error)
        return
    assert isinstance(doc, dict)


@pytest.mark.parametrize('depth', [10, 2_000])
def test_load_yaml_of_deep_nesting_is_a_mapping_or_a_config_error(folder: Path, depth: int):
    path = folder / 'deep.yaml'
    path.write_text('a: ' + '[' * depth + ']' * depth + '\n')
    doc, error = attempt(load_yaml, path, errors=(ConfigError,))
    if error is not None:
        assert 'nested too deeply' in str(error) or 'larger than' in str(error)
    else:
        assert isinstance(doc, dict)


@fuzz(200)
@given(mutated(DOC))
def test_a_mutated_model_yaml_is_refused_or_a_finite_model(folder: Path, doc: Any):
    path = folder / 'model.yaml'
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')
    model, error = attempt(load_model, path, errors=(EhsError,))
    if model is None:
        assert '\n' not in str(error)
        return
    _check_model(model)
    for name, value in doc['model'].items():
        assert getattr(model, name) == float(value)


@fuzz(100)
@given(mutated_bytes(MODEL_YAML.read_bytes()))
def test_model_yaml_bytes_damaged_are_refused_or_a_finite_model(folder: Path, data: bytes):
    path = folder / 'model_bytes.yaml'
    path.write_bytes(data)
    try:
        model = load_model(path)
    except EhsError:
        return
    _check_model(model)


@dataclasses.dataclass(frozen=True)
class Sample(Params):
    """One field of each kind and range form, for the generic checks."""

    what: ClassVar[str] = 'sample'

    gain: float = param(1.0, 'a positive finite float', gt=0.0)
    limit: float = param(math.inf, 'a float that may be inf', ge=0.0, le=math.inf)
    ratio: float = param(0.5, 'a closed interval', ge=0.0, le=1.0)
    count: int = param(3, 'a bounded int', ge=1, le=1000)
    seed: int = param(0, 'an int without a high end', ge=0)
    enabled: bool = param(True, 'a bool')
    law: str = param('sat', 'a choice', choices=('sat', 'tanh'))


_KEYS = st.one_of(
    st.sampled_from(Sample.field_names()), st.text(max_size=4), st.integers(), st.none()
)


@fuzz(400)
@given(st.dictionaries(_KEYS, GARBAGE, max_size=4))
def test_params_from_any_mapping_is_the_settings_or_a_parameter_error(values: dict[Any, Any]):
    sample, error = attempt(Sample.from_mapping, values, errors=(ParameterError,))
    if sample is None:
        assert '\n' not in str(error)
        return
    for name, kind, spec in field_specs(Sample):
        value = getattr(sample, name)
        assert type(value) is kind
        assert kind not in (int, float) or spec.contains(value)
        if name in values:
            assert value == (float(values[name]) if kind is float else values[name])
    assert Sample.from_mapping(sample.as_dict()) == sample
