# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""PlannerParams validation, its parameter schema and the YAML loader."""

from __future__ import annotations

import math

import pytest

from ehs_planner.config import load_planner_params, planner_params_from_mapping
from ehs_planner.planner import PlannerParams, TrajectoryPlanner
from ehs_runtime.errors import ConfigError, ParameterError

# The paper's planner (section 4) and docs/spec.md §3, written out here.
PAPER = {
    'period': 1.0e-3,
    'v_max': 30.0,
    'v_min': -30.0,
    'a_max': 40.0,
    'a_min': -40.0,
    'law': 'tanh',
    'tanh_gain': 1.0e5,
}


def test_defaults_are_the_paper_values():
    params = PlannerParams()
    for key, value in PAPER.items():
        assert getattr(params, key) == value
    assert params.clamp_reference_velocity is True


@pytest.mark.parametrize(
    ('key', 'value', 'message'),
    [
        ('period', 0.0, 'period'),
        ('period', -1e-3, 'period'),
        ('period', 1.5e-10, 'nanoseconds'),
        ('v_max', 0.0, 'v_max'),
        ('v_max', -5.0, 'v_max'),
        ('v_min', 0.0, 'v_min'),
        ('v_min', 5.0, 'v_min'),
        ('a_max', 0.0, 'a_max'),
        ('a_min', 1.0, 'a_min'),
        ('tanh_gain', 0.0, 'tanh_gain'),
        ('v_max', math.nan, r'v_max must be a number in \(0, inf\) rad/s, got nan'),
        ('a_max', math.inf, r'a_max must be a number in \(0, inf\) rad/s\^2, got inf'),
        ('v_max', 0.0, r'v_max must be a number in \(0, inf\) rad/s, got 0.0'),
        ('v_max', True, 'number'),
        ('v_max', None, 'number'),
        ('tanh_gain', '1e5', 'signed exponent'),
        ('law', 'bang', 'law'),
        ('law', 1, 'law'),
        ('clamp_reference_velocity', 1, 'true or false'),
    ],
)
def test_bad_parameter_is_rejected_with_its_name(key, value, message):
    with pytest.raises(ParameterError, match=message):
        PlannerParams(**{key: value})


def test_from_mapping_rejects_unknown_keys():
    with pytest.raises(ParameterError, match=r'unknown planner parameter.*vmax'):
        PlannerParams.from_mapping({'vmax': 10.0})


def test_from_mapping_rejects_a_non_mapping():
    with pytest.raises(ParameterError, match='mapping'):
        PlannerParams.from_mapping([('v_max', 1.0)])


def test_integers_are_accepted_as_floats():
    params = PlannerParams.from_mapping({'v_max': 7, 'a_min': -25})
    assert isinstance(params.v_max, float)
    assert params.v_max == 7.0
    assert params.a_min == -25.0


def test_planner_requires_planner_params():
    with pytest.raises(ParameterError, match='PlannerParams'):
        TrajectoryPlanner({'law': 'sat'})  # type: ignore[arg-type]


def test_installed_yaml_holds_the_paper_values():
    assert load_planner_params() == PlannerParams(**PAPER)


def test_yaml_exponent_without_sign_is_reported(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('planner:\n  tanh_gain: 1e5\n', encoding='utf-8')
    with pytest.raises(ParameterError, match='tanh_gain must be a number'):
        load_planner_params(path)


def test_yaml_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError):
        load_planner_params(tmp_path / 'absent.yaml')


def test_yaml_unknown_key_is_rejected(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('planner:\n  law: sat\n  speed: 3.0\n', encoding='utf-8')
    with pytest.raises(ParameterError, match='speed'):
        load_planner_params(path)


def test_yaml_bounds_capability_replaces_the_paper_bounds(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text(
        'planner:\n  law: sat\n  bounds: capability\n'
        '  capability:\n    margin: 0.8\n    d1_peak: 500.0\n',
        encoding='utf-8',
    )
    params = load_planner_params(path)
    # eq C5 by hand from Table 1: v_top = (5.8e-5·1e7 − 10 − 0.2·500)/90 = 470/90
    v_max = 0.8 * 470.0 / 90.0
    a_max = 0.8 * (470.0 - 90.0 * v_max) / 0.2
    assert params.law == 'sat'
    assert params.v_max == pytest.approx(v_max, rel=1e-12)
    assert params.v_min == pytest.approx(-v_max, rel=1e-12)
    assert params.a_max == pytest.approx(a_max, rel=1e-12)
    assert params.a_min == pytest.approx(-a_max, rel=1e-12)


def test_bounds_capability_with_explicit_bounds_is_a_conflict():
    with pytest.raises(ParameterError, match='remove the explicit v_max'):
        planner_params_from_mapping({'bounds': 'capability', 'v_max': 30.0})


@pytest.mark.parametrize(
    ('section', 'message'),
    [
        ({'bounds': 'plant'}, 'bounds must be one of'),
        ({'bounds': 'capability', 'capability': {'margins': 0.5}}, 'unknown capability'),
        ({'bounds': 'capability', 'capability': [0.5]}, 'capability must be a mapping'),
        ({'bounds': 'capability', 'capability': {'margin': 1.5}}, 'margin'),
    ],
)
def test_bad_bounds_selection_is_rejected(section, message):
    with pytest.raises(ParameterError, match=message):
        planner_params_from_mapping(section)


def test_explicit_bounds_ignore_the_capability_options():
    params = planner_params_from_mapping(
        {'bounds': 'explicit', 'v_max': 5.0, 'capability': {'margin': 0.5}}
    )
    assert params.v_max == 5.0
    assert params.a_max == 40.0
