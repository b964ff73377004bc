# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Exactness and API: rest stays exactly at rest, the hot loops are RK4 of the equations,
clamps are counted, bad inputs are rejected."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ehs_observers.deso import Deso
from ehs_observers.esmo import Esmo
from ehs_observers.estimators import (
    ESTIMATOR_KINDS,
    DesoLeso,
    EsmoLeso,
    Estimate,
    SesoEstimator,
    make_estimator,
)
from ehs_observers.leso import Leso
from ehs_observers.params import ObserverParams
from ehs_observers.seso import Seso
from ehs_plant.simulator import PlantSimulator
from ehs_runtime.errors import ParameterError
from ehs_runtime.model import x3_from_pressures

T = 1.0e-3
PARAMS = ObserverParams()


@pytest.mark.parametrize('kind', ESTIMATOR_KINDS)
def test_estimates_stay_exactly_zero_with_zero_input_at_rest(kind, model):
    plant = PlantSimulator(model)  # at rest at 0, no disturbance
    estimator = make_estimator(kind, model, PARAMS)
    y = plant.measure()
    assert estimator.reset(y.theta, x3_from_pressures(y.p_a, y.p_b, model)) == (0.0,) * 5
    u = plant.step(0.0, T)
    for _ in range(2000):
        y = plant.measure()
        est = estimator.step(y.theta, x3_from_pressures(y.p_a, y.p_b, model), u, T)
        assert est == (0.0,) * 5
        u = plant.step(0.0, T)


@pytest.mark.parametrize('kind', ESTIMATOR_KINDS)
@pytest.mark.parametrize('interpolate', [True, False])
def test_a_constant_position_is_held_exactly(kind, interpolate, model):
    estimator = make_estimator(kind, model, ObserverParams(interpolate=interpolate))
    estimator.reset(0.7, 0.0)
    for _ in range(500):
        est = estimator.step(0.7, 0.0, 0.0, T)
    assert est == Estimate(0.7, 0.0, 0.0, 0.0, 0.0)


def _joint_derivative(kind, model):
    """The observer equations as one ODE, from the classes' reference ``derivative``."""
    if kind == 'seso':
        seso = Seso(model, PARAMS)

        def f(x1, x3, u, s):
            return seso.derivative(x1, u, *s)

        return f
    mech = (Esmo if kind == 'esmo_leso' else Deso)(model, PARAMS)
    leso = Leso(model, PARAMS)

    def f(x1, x3, u, s):
        return (*mech.derivative(x1, x3, s[0], s[1], s[2]), *leso.derivative(x3, s[1], u, *s[3:]))

    return f


def _rk4_interval(f, s, y0, y1, u, dt, n):
    """Textbook RK4 with ``n`` sub-steps, measurements linear in time across the interval."""
    s = np.array(s, dtype=float)
    h = dt / n

    def g(tau, state):
        frac = tau / dt
        x1 = y0[0] + (y1[0] - y0[0]) * frac
        x3 = y0[1] + (y1[1] - y0[1]) * frac
        return np.array(f(x1, x3, u, tuple(state)))

    for i in range(n):
        t = i * h
        k1 = g(t, s)
        k2 = g(t + h / 2, s + h / 2 * k1)
        k3 = g(t + h / 2, s + h / 2 * k2)
        k4 = g(t + h, s + h * k3)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s


@pytest.mark.parametrize('kind', ESTIMATOR_KINDS)
def test_step_is_rk4_of_the_observer_equations_with_interpolated_measurements(
    kind, model, open_loop
):
    """The hand-written loops (and the ESMO/DESO → LESO cascade) equal RK4 on the joint ODE."""
    rec = open_loop(1.0, 10.0)
    f = _joint_derivative(kind, model)
    estimator = make_estimator(kind, model, PARAMS)
    est = estimator.reset(rec.x1[0], rec.x3[0])
    ref = [est.x1_hat, est.x2_hat, est.d1_hat, est.x3_hat, est.d2_hat]
    if kind == 'seso':
        del ref[2]
    for k in range(1, 400):
        y0, y1 = (rec.x1[k - 1], rec.x3[k - 1]), (rec.x1[k], rec.x3[k])
        ref = _rk4_interval(f, ref, y0, y1, rec.u[k - 1], T, PARAMS.substeps)
        est = estimator.step(rec.x1[k], rec.x3[k], rec.u[k - 1], T)
        got = [est.x1_hat, est.x2_hat, est.d1_hat, est.x3_hat, est.d2_hat]
        if kind == 'seso':
            assert got.pop(2) == 0.0
        np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize('kind', ESTIMATOR_KINDS)
def test_g3_root_clamps_are_counted_per_interval_and_cleared_by_reset(kind, model):
    estimator = make_estimator(kind, model, PARAMS)
    beyond_supply = 1.5 * model.Ps * model.x3_per_pa  # P_L = 1.5·Ps: Ps − P_L < 0
    estimator.reset(0.0, beyond_supply)
    estimator.step(0.0, beyond_supply, -1.0, T)  # u < 0: root of Ps + P_L, no clamp
    assert estimator.clamp_count == 0
    estimator.reset(0.0, beyond_supply)
    est = estimator.step(0.0, beyond_supply, 1.0, T)  # u > 0: root of Ps − P_L < floor
    assert estimator.clamp_count == 1
    assert all(math.isfinite(v) for v in est)
    estimator.reset(0.0, 0.0)
    assert estimator.clamp_count == 0


def test_make_estimator_builds_each_kind(model):
    assert ESTIMATOR_KINDS == ('esmo_leso', 'deso', 'seso')
    classes = {'esmo_leso': EsmoLeso, 'deso': DesoLeso, 'seso': SesoEstimator}
    for kind in ESTIMATOR_KINDS:
        estimator = make_estimator(kind, model, PARAMS)
        assert type(estimator) is classes[kind]
        assert estimator.kind == kind


@pytest.mark.parametrize('kind', ['ESMO', 'esmo', '', None])
def test_unknown_kind_is_rejected(kind, model):
    with pytest.raises(ParameterError, match='unknown estimator kind'):
        make_estimator(kind, model, PARAMS)


@pytest.mark.parametrize('kind', ESTIMATOR_KINDS)
def test_step_before_reset_is_an_error(kind, model):
    with pytest.raises(RuntimeError, match='reset'):
        make_estimator(kind, model, PARAMS).step(0.0, 0.0, 0.0, T)


@pytest.mark.parametrize('kind', ESTIMATOR_KINDS)
@pytest.mark.parametrize(
    ('x1', 'x3', 'u', 'dt'),
    [
        (math.nan, 0.0, 0.0, T),
        (0.0, math.inf, 0.0, T),
        (0.0, 0.0, math.nan, T),
        (0.0, 0.0, 0.0, 0.0),
        (0.0, 0.0, 0.0, -T),
        (0.0, 0.0, 0.0, math.nan),
    ],
)
def test_non_finite_inputs_are_rejected_and_leave_the_state_untouched(kind, model, x1, x3, u, dt):
    estimator = make_estimator(kind, model, PARAMS)
    estimator.reset(0.1, 0.0)
    before = estimator.step(0.1, 0.0, 0.0, T)
    with pytest.raises(ValueError, match=r'non-finite|dt'):
        estimator.step(x1, x3, u, dt)
    assert estimator.estimate() == before
    assert estimator.step(0.1, 0.0, 0.0, T) == estimator.estimate()
