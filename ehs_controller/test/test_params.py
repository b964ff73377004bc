# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""ControllerParams validation, the YAML loader and run-time changes of the controller core."""

from __future__ import annotations

import math

import pytest

from ehs_controller.controller import BacksteppingController
from ehs_controller.params import ControllerParams, load_controller_params
from ehs_controller.variants import VARIANTS
from ehs_runtime.config import load_model
from ehs_runtime.errors import ConfigError, ParameterError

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


def test_the_low_end_is_open_and_named_with_the_range():
    with pytest.raises(
        ParameterError, match=r'^k1 must be a number in \(0, 1e\+06\] 1/s, got 0.0$'
    ):
        ControllerParams(k1=0.0)
    assert ControllerParams(k1=1.0e6).k1 == 1.0e6  # the closed high end


def test_rho_inf_must_be_below_rho0():
    with pytest.raises(ParameterError, match='rho_inf'):
        ControllerParams(rho0=0.002, rho_inf=0.002)


def test_from_mapping_rejects_unknown_keys():
    with pytest.raises(ParameterError, match='k4'):
        ControllerParams.from_mapping({'k1': 350.0, 'k4': 1.0})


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


def _run(ctrl: BacksteppingController, steps: range, dt: float = 1.0e-3) -> list[float]:
    """Track a 0.3 rad step from rest with a plant that never moves (large, known error)."""
    return [ctrl.step(k * dt, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, dt) for k in steps]


def test_set_params_takes_effect_at_the_next_step_and_keeps_the_state():
    model = load_model()
    ctrl = BacksteppingController(model, ControllerParams())
    before = _run(ctrl, range(5))
    assert max(abs(u) for u in before) > 1.0  # unclipped commands of several volts
    state = ctrl.state
    ctrl.set_params(ctrl.params.with_values({'u_limit': 0.5, 'k3': 100.0}))
    assert ctrl.state == state  # the filters and compensators carry over
    after = _run(ctrl, range(5, 10))
    assert all(abs(u) <= 0.5 for u in after)
    assert ctrl.output_clamps == sum(abs(u) == 0.5 for u in after) > 0
    assert ctrl.steps == 10


def test_set_params_refuses_the_funnel_and_the_policy():
    ctrl = BacksteppingController(load_model(), ControllerParams())
    for change in ({'rho0': 0.5}, {'funnel_policy': 'restart'}, {'ppc': False}):
        with pytest.raises(ParameterError, match=f'{next(iter(change))} cannot change'):
            ctrl.set_params(ctrl.params.with_values(change))
    assert ControllerParams.runtime_fields() == {
        'k1',
        'k2',
        'k3',
        'Tf',
        'u_limit',
        'restart_fill',
        'restart_threshold',
    }
