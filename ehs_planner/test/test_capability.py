# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Plant-capability bounds against the numbers of docs/spec.md §1 (Table 1 worked by hand)."""

from __future__ import annotations

import math

import pytest

from ehs_planner.capability import (
    available_acceleration,
    capability_bounds,
    plant_capability,
)
from ehs_planner.planner import PlannerParams
from ehs_runtime.errors import ParameterError
from ehs_runtime.model import ModelParams

# Table 1 (docs/spec.md §1), written out here
TABLE_1 = {
    'J': 0.2,
    'B': 90.0,
    'Dm': 5.8e-5,
    'beta_e': 7.0e8,
    'kt': 1.1969e-8,
    'Ct': 1.0e-12,
    'Ps': 1.0e7,
    'Af': 10.0,
    'Vt': 1.16e-4,
}


@pytest.fixture(scope='module')
def model() -> ModelParams:
    return ModelParams(**TABLE_1)


def test_top_speed_is_dm_ps_minus_af_over_b(model):
    # docs/spec.md §1: (Dm·Ps − Af)/B ≈ 6.3 rad/s
    assert plant_capability(model).top_speed == pytest.approx(570.0 / 90.0, rel=1e-12)
    assert plant_capability(model).top_speed == pytest.approx(6.3, abs=0.05)


def test_top_speed_against_the_peak_of_d1_is_about_5_2(model):
    cap = plant_capability(model, d1_peak=500.0)
    # eq C3 (docs/spec.md §1.9): (Dm·Ps − Af − J·d̄1)/B
    assert cap.top_speed == pytest.approx((580.0 - 10.0 - 0.2 * 500.0) / 90.0, rel=1e-12)
    assert cap.top_speed == pytest.approx(5.2, abs=0.05)


def test_peak_acceleration_is_dm_ps_over_j_minus_friction_and_disturbance(model):
    # eq C4 (docs/spec.md §1.9): Dm·Ps/J = 2900, Af/J = 50 rad/s²
    assert plant_capability(model).peak_acceleration == pytest.approx(2900.0 - 50.0)
    assert plant_capability(model, 500.0).peak_acceleration == pytest.approx(2350.0)


def test_flow_limited_top_speed_at_1_volt_matches_spec(model):
    # docs/spec.md §1: with u = 1 V the speed settles near 0.60 rad/s at P_L ≈ 1.1 MPa
    cap = plant_capability(model, u_max=1.0)
    assert cap.top_speed == pytest.approx(0.60, abs=0.01)
    load = (90.0 * cap.top_speed + 10.0) / 5.8e-5
    assert load == pytest.approx(1.1e6, rel=0.05)
    # steady flow balance kt·u·sqrt(Ps − P_L) = Dm·ω + Ct·P_L at that speed
    flow_in = 1.1969e-8 * 1.0 * math.sqrt(1.0e7 - load)
    assert flow_in == pytest.approx(5.8e-5 * cap.top_speed + 1.0e-12 * load, rel=1e-9)


def test_valve_saturation_lowers_the_top_speed(model):
    assert plant_capability(model, u_max=10.0).top_speed < plant_capability(model).top_speed


@pytest.mark.parametrize('d1_peak', [0.0, 250.0, 500.0])
@pytest.mark.parametrize('u_max', [None, 10.0, 2.0])
def test_bounds_corner_is_feasible_with_margin(model, d1_peak, u_max):
    bounds = capability_bounds(model, d1_peak, 0.8, u_max=u_max)
    v, a = bounds['v_max'], bounds['a_max']
    assert bounds['v_min'] == -v
    assert bounds['a_min'] == -a
    # torque balance at the corner of the trapezoid: J·a + B·v + Af + J·d1 < Dm·Ps
    assert 0.2 * a + 90.0 * v + 10.0 + 0.2 * d1_peak < 5.8e-5 * 1.0e7
    # and the plant still has acceleration to spare there
    assert available_acceleration(v, model, d1_peak, u_max) > a
    PlannerParams(**bounds)  # valid planner parameters


def test_bounds_are_far_below_the_paper_planner(model):
    bounds = capability_bounds(model, d1_peak=500.0)
    assert bounds['v_max'] < 30.0 / 5.0


def test_available_acceleration_falls_with_speed(model):
    values = [available_acceleration(v, model, 500.0, 10.0) for v in (0.0, 1.0, 2.0, 3.0, 4.0)]
    assert values == sorted(values, reverse=True)
    assert values[-1] < 0.0  # 4 rad/s is beyond the ±10 V top speed


@pytest.mark.parametrize(
    ('kwargs', 'message'),
    [
        ({'margin': 0.0}, 'margin'),
        ({'margin': 1.0}, 'margin'),
        ({'margin': math.nan}, 'finite'),
        ({'d1_peak': -1.0}, 'd1_peak'),
        ({'d1_peak': 3000.0}, 'cannot accelerate'),
        ({'u_max': 0.0}, 'u_max'),
    ],
)
def test_bad_capability_inputs_are_rejected(model, kwargs, message):
    with pytest.raises(ParameterError, match=message):
        capability_bounds(model, **kwargs)


def test_capability_needs_model_params():
    with pytest.raises(ParameterError, match='ModelParams'):
        capability_bounds(TABLE_1)  # type: ignore[arg-type]
