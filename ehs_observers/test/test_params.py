# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""ObserverParams: the paper's values, the YAML and validation."""

from __future__ import annotations

import math

import pytest

from ehs_observers.params import ObserverParams, load_observer_params
from ehs_runtime.errors import ParameterError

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
        ('omega1', math.nan, r'omega1 must be a number in \[1, 10000\] rad/s, got nan'),
        ('omega2', math.inf, r'omega2 .* got inf'),
        ('ell1', 0.0, r'ell1 must be a number in \[0.001, 1000\] rad/s, got 0.0'),
        ('delta', -1.0e-3, r'delta must be a number in \[1e-07, 1\] rad'),
        ('omega_deso', 1.0e9, r'omega_deso .* got 1000000000.0'),
        ('omega_seso', '4.5e2', 'omega_seso must be a number'),
        ('omega1', True, 'omega1 must be a number'),
        ('substeps', 0, r'substeps must be an integer in \[1, 1000\], got 0'),
        ('substeps', 2.0, 'substeps must be an integer'),
        ('substeps', True, 'substeps must be an integer'),
        ('interpolate', 1, 'interpolate must be true or false'),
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
