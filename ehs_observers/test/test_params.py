# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""ObserverParams: the paper's values, the YAML, validation and the ROS-descriptor metadata."""

from __future__ import annotations

import math
from dataclasses import fields

import pytest

from ehs_observers.params import ObserverParams, load_observer_params
from ehs_plant.errors import ParameterError

# ω1, ω2 and the baselines' ω: the paper's section 4.1; ℓ1, δ (not in the paper): the
# defaults of docs/spec.md §2.2.
PAPER = {
    'omega1': 450.0,
    'ell1': 10.0,
    'delta': 1.0e-3,
    'omega2': 450.0,
    'omega_deso': 450.0,
    'omega_seso': 450.0,
}


def test_defaults_are_the_paper_and_spec_values():
    p = ObserverParams()
    for name, value in PAPER.items():
        assert getattr(p, name) == value
    assert p.substeps == 5
    assert p.interpolate is True


def test_yaml_holds_the_defaults_as_floats():
    p = load_observer_params()
    assert p == ObserverParams()
    for name in PAPER:
        assert type(getattr(p, name)) is float


def test_yaml_from_an_explicit_path(tmp_path):
    path = tmp_path / 'obs.yaml'
    path.write_text('observers:\n  omega1: 3.0e+2\n  substeps: 8\n  interpolate: false\n')
    p = load_observer_params(path)
    assert (p.omega1, p.substeps, p.interpolate) == (300.0, 8, False)
    assert p.omega2 == 450.0


@pytest.mark.parametrize(
    ('name', 'value', 'match'),
    [
        ('omega1', math.nan, 'finite'),
        ('omega2', math.inf, 'finite'),
        ('ell1', 0.0, '> 0'),
        ('delta', -1.0e-3, '> 0'),
        ('omega_deso', 1.0e9, 'in \\['),
        ('omega_seso', '4.5e2', 'number'),
        ('omega1', True, 'number'),
        ('substeps', 0, 'substeps'),
        ('substeps', 2.0, 'integer'),
        ('substeps', True, 'integer'),
        ('interpolate', 1, 'true or false'),
    ],
)
def test_bad_values_are_rejected(name, value, match):
    with pytest.raises(ParameterError, match=match):
        ObserverParams(**{name: value})


def test_unknown_keys_are_rejected():
    with pytest.raises(ParameterError, match='omega3'):
        ObserverParams.from_mapping({'omega1': 450.0, 'omega3': 1.0})


def test_yaml_string_exponent_is_rejected(tmp_path):
    path = tmp_path / 'obs.yaml'
    path.write_text('observers:\n  omega1: 4.5e2\n')  # PyYAML reads 4.5e2 as a string
    with pytest.raises(ParameterError, match='omega1 must be a number'):
        load_observer_params(path)


def test_every_field_has_a_descriptor_and_its_default_lies_in_range():
    p = ObserverParams()
    for f in fields(ObserverParams):
        meta = f.metadata
        assert {'description', 'unit', 'range'} <= set(meta)
        assert meta['description'].strip()
        if f.name == 'interpolate':
            assert meta['range'] is None
            continue
        lo, hi = meta['range']
        assert type(lo) is type(hi) is type(getattr(p, f.name))
        assert 0 < lo < hi
        assert lo <= getattr(p, f.name) <= hi


def test_as_dict_round_trips():
    p = ObserverParams(omega1=300.0, substeps=7, interpolate=False)
    assert ObserverParams.from_mapping(p.as_dict()) == p
