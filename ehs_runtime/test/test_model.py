# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The nominal model (docs/spec.md §1, paper eqs 1-4, Table 1) against numbers written here.

Every expectation is computed in this file from Table 1 as printed in the paper (and restated
in docs/spec.md §1), never read back from ``ehs_plant``: the code is only the thing under test.
"""

from __future__ import annotations

import math

import pytest

from ehs_runtime.config import load_model
from ehs_runtime.errors import ParameterError
from ehs_runtime.model import (
    ModelParams,
    chamber_pressures,
    f2,
    f3,
    g3,
    g3_clamped,
    load_pressure,
    x3_from_pressures,
)

# Table 1 of the paper, SI units, typed in from the paper (not from model.yaml).
J = 0.2  # kg·m²
B = 90.0  # N·m·s/rad
DM = 5.8e-5  # m³/rad
BETA_E = 7.0e8  # Pa
KT = 1.1969e-8  # m³/(s·V·Pa^½), 1/sqrt(ρ) included
CT = 1.0e-12  # m³/(s·Pa)
PS = 1.0e7  # Pa
AF = 10.0  # N·m
VT = 1.16e-4  # m³
FRICTION_GAIN = 100.0  # S_f = tanh(100·x2), docs/spec.md §1 default
SQRT_FLOOR = 1.0e3  # Pa, docs/spec.md §1 example floor

TABLE1 = {
    'J': J,
    'B': B,
    'Dm': DM,
    'beta_e': BETA_E,
    'kt': KT,
    'Ct': CT,
    'Ps': PS,
    'Af': AF,
    'Vt': VT,
}
OPTIONAL = {'friction_gain': FRICTION_GAIN, 'sqrt_floor': SQRT_FLOOR}

# Derived coefficients, computed here from the numbers above.
B_OVER_J = B / J
AF_OVER_J = AF / J
F3_X2 = 4.0 * BETA_E * DM**2 / (J * VT)
F3_X3 = 4.0 * BETA_E * CT / VT
G3_GAIN = 4.0 * BETA_E * DM * KT / (J * VT)  # g3 = G3_GAIN·sqrt(Ps − sgn(u)·P_L)
X3_PER_PA = DM / J


@pytest.fixture
def nominal() -> ModelParams:
    return ModelParams(**TABLE1)


# --- derived constants: docs/spec.md §1 "use as test expectations" -----------------------------


def test_table1_gives_the_derived_constants_stated_in_spec():
    assert B_OVER_J == pytest.approx(450.0, rel=1e-12)
    assert AF_OVER_J == pytest.approx(50.0, rel=1e-12)
    assert F3_X2 == pytest.approx(4.06e5, rel=1e-3)
    assert math.sqrt(F3_X2) == pytest.approx(637.0, rel=1e-3)
    assert F3_X3 == pytest.approx(24.1, rel=2e-3)
    assert G3_GAIN * math.sqrt(PS) == pytest.approx(2.649e5, rel=1e-3)


def test_model_params_derives_the_same_coefficients_as_table1(nominal):
    assert nominal.b_over_j == pytest.approx(B_OVER_J, rel=1e-14)
    assert nominal.af_over_j == pytest.approx(AF_OVER_J, rel=1e-14)
    assert nominal.f3_x2 == pytest.approx(F3_X2, rel=1e-14)
    assert nominal.f3_x3 == pytest.approx(F3_X3, rel=1e-14)
    assert nominal.g3_gain == pytest.approx(G3_GAIN, rel=1e-14)
    assert nominal.x3_per_pa == pytest.approx(X3_PER_PA, rel=1e-14)
    assert nominal.hydraulic_natural_frequency == pytest.approx(math.sqrt(F3_X2), rel=1e-14)


@pytest.mark.parametrize('x2', [-3.0, -0.01, -1e-4, 0.0, 2e-3, 0.05, 0.6, 5.0])
def test_f2_is_viscous_plus_tanh_coulomb_friction_over_inertia(nominal, x2):
    expected = -450.0 * x2 - 50.0 * math.tanh(100.0 * x2)
    assert f2(x2, nominal) == pytest.approx(expected, rel=1e-13, abs=1e-12)


@pytest.mark.parametrize(('x2', 'x3'), [(0.0, 0.0), (0.6, 318.0), (-2.0, -900.0), (1.0, -50.0)])
def test_f3_is_compressibility_plus_leakage(nominal, x2, x3):
    expected = -F3_X2 * x2 - F3_X3 * x3
    assert f3(x2, x3, nominal) == pytest.approx(expected, rel=1e-13, abs=1e-9)


def test_g3_at_zero_load_pressure_is_spec_value_for_both_signs(nominal):
    assert g3(0.0, 1.0, nominal) == pytest.approx(2.649e5, rel=1e-3)
    assert g3(0.0, -1.0, nominal) == pytest.approx(2.649e5, rel=1e-3)
    assert g3(0.0, 1.0, nominal) == pytest.approx(G3_GAIN * math.sqrt(PS), rel=1e-14)


# --- load model from YAML ---------------------------------------------------------------------


def test_load_model_yaml_equals_table1():
    model = load_model()
    assert model.as_dict() == {**TABLE1, **OPTIONAL}
    assert model == ModelParams(**TABLE1, **OPTIONAL)


def test_default_friction_shape_and_sqrt_floor_are_spec_defaults(nominal):
    assert nominal.friction_gain == FRICTION_GAIN
    assert nominal.sqrt_floor == SQRT_FLOOR


# --- g3 sign convention and clamp -------------------------------------------------------------


@pytest.mark.parametrize('load', [-6e6, -1.1e6, 0.0, 1.1e6, 6e6])
def test_g3_uses_ps_minus_load_for_positive_and_ps_plus_load_for_negative_command(nominal, load):
    x3 = X3_PER_PA * load
    assert g3(x3, 2.0, nominal) == pytest.approx(G3_GAIN * math.sqrt(PS - load), rel=1e-13)
    assert g3(x3, -2.0, nominal) == pytest.approx(G3_GAIN * math.sqrt(PS + load), rel=1e-13)


def test_g3_sign_convention_opening_against_the_load_has_less_flow(nominal):
    x3 = X3_PER_PA * 3e6  # P_L = +3 MPa
    assert g3(x3, 1.0, nominal) < g3(x3, -1.0, nominal)
    assert g3(x3, 1.0, nominal) / g3(x3, -1.0, nominal) == pytest.approx(
        math.sqrt(7e6 / 13e6), rel=1e-13
    )


@pytest.mark.parametrize(
    ('load', 'u'),
    [(1.5 * PS, 1.0), (PS, 1.0), (PS - 10.0, 0.3), (-1.5 * PS, -1.0), (-PS, -4.0)],
)
def test_g3_root_clamped_at_sqrt_floor_and_reported(nominal, load, u):
    gain, clamped = g3_clamped(X3_PER_PA * load, u, nominal)
    assert clamped is True
    assert gain == pytest.approx(G3_GAIN * math.sqrt(SQRT_FLOOR), rel=1e-13)
    assert g3(X3_PER_PA * load, u, nominal) == gain
    assert math.isfinite(gain)
    assert gain > 0.0


@pytest.mark.parametrize(('load', 'u'), [(1.5 * PS, -1.0), (-1.5 * PS, 1.0), (0.9 * PS, 1.0)])
def test_g3_not_clamped_while_root_argument_above_floor(nominal, load, u):
    gain, clamped = g3_clamped(X3_PER_PA * load, u, nominal)
    assert clamped is False
    sgn = 1.0 if u >= 0.0 else -1.0
    assert gain == pytest.approx(G3_GAIN * math.sqrt(PS - sgn * load), rel=1e-13)


def test_custom_sqrt_floor_is_the_clamp_value():
    model = ModelParams(**TABLE1, sqrt_floor=2.5e5)
    gain, clamped = g3_clamped(X3_PER_PA * 2 * PS, 1.0, model)
    assert clamped
    assert gain == pytest.approx(G3_GAIN * math.sqrt(2.5e5), rel=1e-13)


# --- chamber pressures and x3 reconstruction --------------------------------------------------


@pytest.mark.parametrize('load', [-1.2e7, -3e6, 0.0, 1.1e6, 9.99e6])
def test_chamber_pressures_sum_to_supply_and_differ_by_load_pressure(nominal, load):
    p1, p2 = chamber_pressures(load, nominal)
    assert p1 + p2 == pytest.approx(PS, rel=1e-15)
    assert p1 - p2 == pytest.approx(load, rel=1e-14, abs=1e-8)
    assert p1 == pytest.approx((PS + load) / 2, rel=1e-15)


@pytest.mark.parametrize('x3', [-2000.0, -1.0, 0.0, 318.5, 2899.0])
def test_x3_from_pressures_inverts_chamber_split(nominal, x3):
    load = load_pressure(x3, nominal)
    assert load == pytest.approx(J * x3 / DM, rel=1e-14)
    p1, p2 = chamber_pressures(load, nominal)
    assert x3_from_pressures(p1, p2, nominal) == pytest.approx(x3, rel=1e-9, abs=1e-9)


def test_x3_from_pressures_is_dm_times_pressure_difference_over_j(nominal):
    assert x3_from_pressures(6e6, 4e6, nominal) == pytest.approx(DM * 2e6 / J, rel=1e-14)


# --- parameter validation ---------------------------------------------------------------------

ALL_FIELDS = [*TABLE1, *OPTIONAL]


def _named(name: str) -> str:
    """Regex matching the parameter name as a whole word in an error message."""
    return rf'(?<![A-Za-z_]){name}(?![A-Za-z_])'


def test_negative_inertia_rejected_naming_j():
    with pytest.raises(ParameterError, match=_named('J')):
        ModelParams(**{**TABLE1, 'J': -0.2})


def test_zero_volume_rejected_naming_vt():
    with pytest.raises(ParameterError, match=_named('Vt')):
        ModelParams(**{**TABLE1, 'Vt': 0.0})


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize('name', ALL_FIELDS)
def test_non_finite_parameter_rejected_naming_it(name, bad):
    with pytest.raises(ParameterError, match=_named(name)):
        ModelParams(**{**TABLE1, **OPTIONAL, name: bad})


@pytest.mark.parametrize('bad', [True, False])
@pytest.mark.parametrize('name', ALL_FIELDS)
def test_boolean_parameter_rejected_naming_it(name, bad):
    with pytest.raises(ParameterError, match=_named(name)):
        ModelParams(**{**TABLE1, **OPTIONAL, name: bad})
    with pytest.raises(ParameterError, match=_named(name)):
        ModelParams.from_mapping({**TABLE1, name: bad})


@pytest.mark.parametrize('name', ALL_FIELDS)
def test_negative_parameter_rejected_naming_it(name):
    with pytest.raises(ParameterError, match=_named(name)):
        ModelParams(**{**TABLE1, **OPTIONAL, name: -1.0})


@pytest.mark.parametrize('bad', ['0.2', None, [0.2]])
def test_non_numeric_parameter_from_mapping_rejected_naming_it(bad):
    with pytest.raises(ParameterError, match=_named('J')):
        ModelParams.from_mapping({**TABLE1, 'J': bad})


def test_unknown_key_rejected_naming_it():
    with pytest.raises(ParameterError, match=_named('beta')):
        ModelParams.from_mapping({**TABLE1, 'beta': 7e8})


@pytest.mark.parametrize('name', list(TABLE1))
def test_missing_key_rejected_naming_it(name):
    values = {k: v for k, v in TABLE1.items() if k != name}
    with pytest.raises(ParameterError, match=_named(name)):
        ModelParams.from_mapping(values)


def test_optional_keys_may_be_omitted_from_mapping():
    assert ModelParams.from_mapping(TABLE1) == ModelParams(**TABLE1, **OPTIONAL)


def test_integer_values_from_yaml_are_accepted_as_floats():
    model = ModelParams.from_mapping({**TABLE1, 'B': 90, 'Af': 10})
    assert model.B == 90.0
    assert isinstance(model.B, float)


def test_sqrt_floor_at_or_above_supply_rejected():
    with pytest.raises(ParameterError, match='sqrt_floor'):
        ModelParams(**TABLE1, sqrt_floor=PS)


def test_override_recomputes_derived_coefficients(nominal):
    heavier = nominal.with_overrides({'J': 0.25})
    assert heavier.J == 0.25
    assert heavier.b_over_j == pytest.approx(B / 0.25, rel=1e-14)
    assert heavier.f3_x2 == pytest.approx(4 * BETA_E * DM**2 / (0.25 * VT), rel=1e-14)
    assert heavier.x3_per_pa == pytest.approx(DM / 0.25, rel=1e-14)
    assert nominal.J == J  # frozen original untouched


def test_invalid_override_rejected_naming_it(nominal):
    with pytest.raises(ParameterError, match=_named('J')):
        nominal.with_overrides({'J': -0.2})
    with pytest.raises(ParameterError, match=_named('Jx')):
        nominal.with_overrides({'Jx': 0.2})
    with pytest.raises(ParameterError, match=_named('Vt')):
        nominal.with_overrides({'Vt': True})


def test_model_params_is_frozen(nominal):
    with pytest.raises(AttributeError):
        nominal.J = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ('values', 'coefficient'),
    [
        ({'J': 1e-300, 'B': 1e300}, 'b_over_j'),  # 1e600 is beyond a double
        ({'Dm': 1e200}, 'overflow'),  # Dm**2 raises OverflowError
        ({'beta_e': 1e300, 'Ct': 1e300}, 'f3_x3'),
    ],
)
def test_values_whose_derived_coefficients_overflow_are_refused(values, coefficient):
    """Built directly (a campaign's draw, the true plant's deviations), not only from YAML."""
    with pytest.raises(ParameterError, match=coefficient):
        ModelParams(**{**TABLE1, **values})
    with pytest.raises(ParameterError, match=coefficient):
        ModelParams(**TABLE1).with_overrides(values)
