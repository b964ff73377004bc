# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""ControllerParams validation, metadata and the YAML loader."""

from __future__ import annotations

import dataclasses
import math

import pytest

from ehs_controller.params import ControllerParams, load_controller_params
from ehs_controller.variants import VARIANTS
from ehs_plant.errors import ConfigError, ParameterError

# The paper's section 4.1 (gains, Tf) and 4.2 (ρ(t), v̲, v̄), typed in from the paper.
PAPER = {
    'k1': 350.0,
    'k2': 250.0,
    'k3': 150.0,
    'Tf': 1e-3,
    'rho0': math.pi / 4.0,
    'rho_inf': 0.002,
    'phi': 10.0,
    'v_lower': 1.0,
    'v_upper': 1.0,
}


def test_defaults_are_the_papers_values():
    p = ControllerParams()
    for name, value in PAPER.items():
        assert getattr(p, name) == pytest.approx(value, rel=1e-15), name
    assert p.ppc is True
    assert p.funnel_policy == 'fixed'
    assert p.u_limit == math.inf


@pytest.mark.parametrize('variant', ['proposed', 'deso_bc', 'seso_bc'])
def test_yaml_variant_holds_the_papers_values_as_floats(variant):
    p = load_controller_params(variant)
    for name, value in PAPER.items():
        assert type(getattr(p, name)) is float, name
        assert getattr(p, name) == pytest.approx(value, rel=1e-15), name
    assert p.funnel_policy == 'fixed'
    assert p.u_limit == math.inf


@pytest.mark.parametrize('variant', ['proposed', 'deso_bc', 'seso_bc'])
def test_yaml_ppc_flag_agrees_with_variant_table(variant):
    assert load_controller_params(variant).ppc is VARIANTS[variant].ppc


def test_every_field_has_description_unit_and_range():
    for f in dataclasses.fields(ControllerParams):
        assert set(f.metadata) == {'description', 'unit', 'range'}, f.name
        assert len(f.metadata['description']) > 10, f.name
        assert isinstance(f.metadata['unit'], str), f.name
        assert isinstance(f.metadata['range'], tuple), f.name
        assert len(f.metadata['range']) >= 2, f.name


def test_default_values_lie_inside_declared_ranges():
    p = ControllerParams()
    for f in dataclasses.fields(ControllerParams):
        value, allowed = getattr(p, f.name), f.metadata['range']
        if isinstance(value, (bool, str)):
            assert value in allowed, f.name
        else:
            assert allowed[0] < value <= allowed[1], f.name


def test_integers_become_floats():
    p = ControllerParams(k1=300, phi=5)
    assert type(p.k1) is float
    assert type(p.phi) is float


@pytest.mark.parametrize(
    ('field', 'value'),
    [
        ('k1', 0.0),
        ('k2', -250.0),
        ('k3', math.nan),
        ('k1', '350'),
        ('k1', True),
        ('Tf', 0.0),
        ('Tf', math.inf),
        ('rho0', -1.0),
        ('rho_inf', 0.0),
        ('phi', 0.0),
        ('v_lower', 0.0),
        ('v_upper', -1.0),
        ('lambda_margin', 0.0),
        ('lambda_margin', 0.5),
        ('u_limit', 0.0),
        ('u_limit', -10.0),
        ('restart_fill', 1.0),
        ('funnel_policy', 'bogus'),
        ('ppc', 'yes'),
        ('ppc', 1),
    ],
)
def test_bad_params_rejected_naming_field(field, value):
    with pytest.raises(ParameterError, match=field):
        ControllerParams(**{field: value})


def test_rho_inf_must_be_below_rho0():
    with pytest.raises(ParameterError, match='rho_inf'):
        ControllerParams(rho0=0.002, rho_inf=0.002)


def test_from_mapping_rejects_unknown_keys():
    with pytest.raises(ParameterError, match='k4'):
        ControllerParams.from_mapping({'k1': 350.0, 'k4': 1.0})


def test_from_mapping_round_trips_as_dict():
    p = ControllerParams(funnel_policy='restart', u_limit=10.0, ppc=False)
    assert ControllerParams.from_mapping(p.as_dict()) == p


def test_unknown_variant_is_a_config_error():
    with pytest.raises(ConfigError, match='nonesuch'):
        load_controller_params('nonesuch')
    with pytest.raises(ConfigError, match='common'):
        load_controller_params('common')


def test_variant_section_overrides_common(tmp_path):
    path = tmp_path / 'c.yaml'
    path.write_text(
        'controller:\n  common:\n    k1: 1.0e+2\n    k2: 2.0e+2\n  fast:\n    k1: 5.0e+2\n'
    )
    p = load_controller_params('fast', path)
    assert p.k1 == 500.0
    assert p.k2 == 200.0


def test_yaml_string_float_is_rejected(tmp_path):
    """PyYAML reads ``1e-3`` (no dot, unsigned exponent) as a string: caught, not coerced."""
    path = tmp_path / 'c.yaml'
    path.write_text('controller:\n  v:\n    Tf: 1e-3\n')
    with pytest.raises(ParameterError, match='Tf'):
        load_controller_params('v', path)


def test_unknown_key_in_yaml_is_rejected(tmp_path):
    path = tmp_path / 'c.yaml'
    path.write_text('controller:\n  common:\n    gain: 1.0\n  v: {}\n')
    with pytest.raises(ParameterError, match='gain'):
        load_controller_params('v', path)
