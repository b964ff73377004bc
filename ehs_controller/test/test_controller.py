# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""BacksteppingController against docs/spec.md §4, with expectations computed here by hand.

The model coefficients are rebuilt from Table 1 as printed (docs/spec.md §1), never read from
``ehs_plant``: the code under test only provides the outputs.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import pytest

from ehs_controller.controller import BacksteppingController
from ehs_controller.params import ControllerParams
from ehs_runtime.model import ModelParams

# Table 1.
J, B, DM, BETA_E, KT, CT, PS, AF, VT = 0.2, 90.0, 5.8e-5, 7e8, 1.1969e-8, 1e-12, 1e7, 10.0, 1.16e-4
T = 1e-3


def table1_model() -> ModelParams:
    return ModelParams(J=J, B=B, Dm=DM, beta_e=BETA_E, kt=KT, Ct=CT, Ps=PS, Af=AF, Vt=VT)


def make(**overrides) -> BacksteppingController:
    return BacksteppingController(table1_model(), ControllerParams(**overrides))


def at_rest(ctrl: BacksteppingController, x1: float, x1d: float, t: float = 0.0) -> float:
    """One step with everything but the position error at rest."""
    return ctrl.step(t, x1d, 0.0, x1, 0.0, 0.0, 0.0, 0.0, T)


# --- hand computation (docs/spec.md §4 formulas, Table 1 numbers) -------------------------------


def hand_f2(x2: float) -> float:
    return -(B / J) * x2 - (AF / J) * math.tanh(100.0 * x2)


def hand_f3(x2: float, x3: float) -> float:
    return -(4 * BETA_E * DM**2 / (J * VT)) * x2 - (4 * BETA_E * CT / VT) * x3


def hand_g3(x3: float, sign: float) -> float:
    p_load = J * x3 / DM
    return (4 * BETA_E * DM * KT / (J * VT)) * math.sqrt(PS - sign * p_load)


def test_hand_model_matches_spec_derived_numbers():
    """Guard on the hand helpers themselves (docs/spec.md §1 derived values)."""
    assert 4 * BETA_E * DM**2 / (J * VT) == pytest.approx(4.06e5, rel=1e-3)
    assert 4 * BETA_E * CT / VT == pytest.approx(24.1, rel=3e-3)
    assert hand_g3(0.0, 1.0) == pytest.approx(2.649e5, rel=1e-3)


INPUTS = {'x1d': 0.1, 'x1d_dot': 0.5, 'x1': 0.05, 'x2_hat': 0.3, 'x3': 200.0, 'd1': 20.0,
          'd2': 1.0e4}  # fmt: skip


def hand_first_step(ppc: bool) -> dict[str, float]:
    """Sample 0 at t = 0: ξ = 0, x2c = α1, x3c = α2 (so x2c' = x3c' = 0)."""
    k1, k2, k3 = 350.0, 250.0, 150.0
    rho0, rho_inf, phi = math.pi / 4, 0.002, 10.0
    x1d, x1d_dot, x1, x2, x3, d1, d2 = INPUTS.values()
    eps1 = x1 - x1d
    if ppc:
        rho = rho0
        rho_dot = -phi * (rho0 - rho_inf)
        lam = eps1 / rho
        z1 = 0.5 * math.log((lam + 1.0) / (1.0 - lam))
        zeta = (1.0 / (2.0 * rho)) * (1.0 / (1.0 - lam) + 1.0 / (lam + 1.0))
        s1 = z1
        alpha1 = x1d_dot + eps1 * rho_dot / rho - k1 * z1 / zeta
    else:
        zeta = 1.0
        s1 = eps1
        alpha1 = x1d_dot - k1 * eps1
    x2c, x2c_dot, xi1, xi2 = alpha1, 0.0, 0.0, 0.0
    v1 = s1 - xi1
    alpha2 = -hand_f2(x2) - d1 + x2c_dot - zeta * v1 - k2 * (x2 - x2c)
    x3c, x3c_dot = alpha2, 0.0
    e3 = x3 - x3c
    n = -hand_f3(x2, x3) - d2 + x3c_dot - (x2 - x2c - xi2) - k3 * e3
    u = n / hand_g3(x3, 1.0 if n >= 0 else -1.0)
    return {'u': u, 'alpha1': alpha1, 'alpha2': alpha2, 'zeta': zeta}


def step_inputs(ctrl: BacksteppingController, t: float) -> float:
    x1d, x1d_dot, x1, x2, x3, d1, d2 = INPUTS.values()
    return ctrl.step(t, x1d, x1d_dot, x1, x2, x3, d1, d2, T)


@pytest.mark.parametrize('ppc', [True, False])
def test_first_command_equals_hand_computation(ppc):
    expected = hand_first_step(ppc)
    u = step_inputs(make(ppc=ppc), 0.0)
    assert u == pytest.approx(expected['u'], rel=1e-12)
    assert abs(u) > 1e-3  # a real number, not a degenerate zero


@pytest.mark.parametrize('ppc', [True, False])
def test_second_command_uses_exactly_advanced_filters_and_compensators(ppc):
    """Sample 1: states advanced by the exact solution with α1, α2, ζ held (distinct rates)."""
    k1, k2, k3, c = 350.0, 250.0, 150.0, 1.0 / 1e-3
    first = hand_first_step(ppc)
    alpha1, alpha2 = first['alpha1'], first['alpha2']
    # At sample 0 the filters start on α, so w1 = w2 = 0 and ξ stays 0: first check that.
    ctrl = make(ppc=ppc)
    step_inputs(ctrl, 0.0)
    x2c, x3c, xi1, xi2 = ctrl.state
    assert (x2c, x3c, xi1, xi2) == pytest.approx((alpha1, alpha2, 0.0, 0.0), abs=1e-12)

    # Sample 1 with a new error: the hand computation of docs/spec.md §4 on those states.
    x1d, x1d_dot, x1, x2, x3, d1, d2 = INPUTS.values()
    x1 = x1 + 0.02
    eps1 = x1 - x1d
    t1 = T
    if ppc:
        rho0, rho_inf, phi = math.pi / 4, 0.002, 10.0
        rho = (rho0 - rho_inf) * math.exp(-phi * t1) + rho_inf
        rho_dot = -phi * (rho0 - rho_inf) * math.exp(-phi * t1)
        lam = eps1 / rho
        z1 = 0.5 * math.log((lam + 1.0) / (1.0 - lam))
        zeta1 = (1.0 / (2.0 * rho)) * (1.0 / (1.0 - lam) + 1.0 / (lam + 1.0))
        s1, a1 = z1, x1d_dot + eps1 * rho_dot / rho - k1 * z1 / zeta1
    else:
        zeta1, s1, a1 = 1.0, eps1, x1d_dot - k1 * eps1
    x2c_dot = (a1 - x2c) * c
    a2 = -hand_f2(x2) - d1 + x2c_dot - zeta1 * (s1 - xi1) - k2 * (x2 - x2c)
    x3c_dot = (a2 - x3c) * c
    n = -hand_f3(x2, x3) - d2 + x3c_dot - (x2 - x2c - xi2) - k3 * (x3 - x3c)
    u_expected = n / hand_g3(x3, 1.0 if n >= 0 else -1.0)
    u = ctrl.step(t1, x1d, x1d_dot, x1, x2, x3, d1, d2, T)
    assert u == pytest.approx(u_expected, rel=1e-12)

    # The states at sample 2, T later: advanced from sample 1 by the closed-form solution for
    # distinct rates k1, k2, c, with sample 1's α1, α2, ζ held.
    ctrl.step(t1 + T, x1d, x1d_dot, x1, x2, x3, d1, d2, T)
    w1, w2 = x2c - a1, x3c - a2

    def psi(p, q):
        return (math.exp(-q * T) - math.exp(-p * T)) / (p - q)

    rates = (k1, k2, c)
    chi = sum(
        math.exp(-T * ri) / math.prod(ri - rj for j, rj in enumerate(rates) if j != i)
        for i, ri in enumerate(rates)
    )
    expected = (
        a1 + math.exp(-c * T) * w1,
        a2 + math.exp(-c * T) * w2,
        zeta1 * (psi(k1, c) * w1 + chi * w2),
        psi(k2, c) * w2,
    )
    assert ctrl.state == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize('ppc', [True, False])
def test_position_below_reference_at_rest_gives_positive_command(ppc):
    assert at_rest(make(ppc=ppc), x1=0.0, x1d=0.01) > 0.0


@pytest.mark.parametrize('ppc', [True, False])
def test_position_above_reference_at_rest_gives_negative_command(ppc):
    assert at_rest(make(ppc=ppc), x1=0.01, x1d=0.0) < 0.0


@pytest.mark.parametrize('ppc', [True, False])
def test_zero_error_at_rest_gives_zero_command(ppc):
    assert at_rest(make(ppc=ppc), x1=0.3, x1d=0.3) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize('dt', [1e-3, 2.5e-4])
def test_command_filter_follows_exact_first_order_response_at_samples(dt):
    """Constant α1 from sample 1 on: x2c(t_k) = α1 + (x2c(t_1) − α1)·e^(−(t_k − t_1)/Tf)."""
    tf = 1e-3
    ctrl = make(ppc=False, Tf=tf)
    ctrl.step(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, dt)  # α1 = 0 → x2c = 0
    x0 = ctrl.state[0]
    assert x0 == 0.0
    eps1 = 1e-3
    alpha1 = -350.0 * eps1  # α1 = ẋ1d − k1·ε1, held constant
    for k in range(1, 12):
        t = k * dt
        ctrl.step(t, 0.0, 0.0, eps1, 0.0, 0.0, 0.0, 0.0, dt)
        expected = alpha1 + (x0 - alpha1) * math.exp(-(t - dt) / tf)
        assert ctrl.diagnostics().x2c == pytest.approx(expected, rel=1e-13, abs=1e-15)
    # Forward Euler with Tf = T would have jumped to α1 after one sample (a pure delay).
    ctrl = make(ppc=False, Tf=tf)
    ctrl.step(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, tf)
    ctrl.step(tf, 0.0, 0.0, eps1, 0.0, 0.0, 0.0, 0.0, tf)
    ctrl.step(2 * tf, 0.0, 0.0, eps1, 0.0, 0.0, 0.0, 0.0, tf)
    assert ctrl.state[0] == pytest.approx(alpha1 * (1.0 - math.exp(-1.0)), rel=1e-13)


def test_states_advance_over_the_interval_that_passed_before_each_sample():
    """A real-time gap: the command filter has run for the whole gap at the next sample, and
    for one more period at the one after (not for a guessed interval)."""
    tf, T = 1e-3, 1e-3
    ctrl = make(ppc=False, Tf=tf)
    ctrl.step(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, T)  # α1 = 0 → x2c = 0
    eps1 = 1e-3
    alpha1 = -350.0 * eps1  # α1 = ẋ1d − k1·ε1, held constant from sample 1 on
    ctrl.step(T, 0.0, 0.0, eps1, 0.0, 0.0, 0.0, 0.0, T)
    x2c_1 = ctrl.state[0]
    assert x2c_1 == 0.0  # α1 was 0 over [0, T]
    # a gap of 4 periods (sample 5 follows sample 1), then one period (sample 6)
    for k, dt in ((5, 4 * T), (6, T)):
        ctrl.step(k * T, 0.0, 0.0, eps1, 0.0, 0.0, 0.0, 0.0, dt)
        expected = alpha1 + (x2c_1 - alpha1) * math.exp(-(k - 1) * T / tf)
        assert ctrl.state[0] == pytest.approx(expected, rel=1e-13)


@pytest.mark.parametrize('sign', [1.0, -1.0])
def test_error_outside_funnel_gives_finite_command_counted_violation_and_lambda_inside(sign):
    ctrl = make()
    u = at_rest(ctrl, x1=sign * 2.0 * math.pi / 4, x1d=0.0)  # |ε1| = 2·ρ0
    d = ctrl.diagnostics()
    assert math.isfinite(u)
    assert d.funnel_violations == 1
    assert abs(d.lambda_) == pytest.approx(1.0 - 1e-3 * 2.0, rel=1e-15)  # margin·width inside
    assert abs(d.lambda_) < 1.0
    assert math.isfinite(d.z1)
    assert math.isfinite(d.zeta)
    assert d.max_funnel_ratio == pytest.approx(2.0, rel=1e-12)
    assert sign * u < 0.0  # still pushes back towards the reference


def test_error_far_outside_shrunk_funnel_stays_finite_for_many_steps():
    ctrl = make()
    at_rest(ctrl, 0.0, 0.0)
    outputs = [at_rest(ctrl, 0.0, math.pi / 8, t=5.0 + k * T) for k in range(200)]
    assert all(math.isfinite(u) for u in outputs)
    assert ctrl.funnel_violations == 200


def test_u_limit_clips_output_and_counts():
    ctrl = make(u_limit=10.0)
    u = at_rest(ctrl, x1=0.5, x1d=0.0)
    assert u == -10.0
    assert ctrl.output_clamps == 1
    assert abs(at_rest(make(), x1=0.5, x1d=0.0)) > 10.0  # unclipped it is larger


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize('position', range(9))
def test_non_finite_input_gives_zero_and_is_counted(bad, position):
    args = [0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, T]
    args[position] = bad
    ctrl = make()
    assert ctrl.step(*args) == 0.0
    assert ctrl.invalid_inputs == 1
    assert ctrl.steps == 0


def test_invalid_input_leaves_state_untouched():
    ctrl = make()
    step_inputs(ctrl, 0.0)
    before = ctrl.state
    assert ctrl.step(T, math.nan, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, T) == 0.0
    assert ctrl.state == before


def test_non_positive_period_gives_zero_and_is_counted():
    ctrl = make()
    assert ctrl.step(0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0) == 0.0
    assert ctrl.invalid_inputs == 1


def test_overflowing_result_gives_zero_and_is_counted():
    ctrl = make(ppc=False)
    assert ctrl.step(0.0, 0.0, 0.0, 1e307, 0.0, 0.0, 0.0, 0.0, T) == 0.0
    assert ctrl.nonfinite_outputs == 1


def test_reset_restores_first_sample_behaviour():
    ctrl = make()
    first = step_inputs(ctrl, 0.0)
    for k in range(1, 50):
        step_inputs(ctrl, k * T)
    ctrl.reset()
    assert step_inputs(ctrl, 0.0) == first
    assert ctrl.steps == 1


def test_funnel_time_origin_is_first_step():
    """ρ runs from the first sample after reset, so stamps need not start at 0."""
    a, b = make(), make()
    for k in range(20):
        ua = a.step(k * T, 0.1, 0.0, 0.05, 0.0, 0.0, 0.0, 0.0, T)
        ub = b.step(1000.0 + k * T, 0.1, 0.0, 0.05, 0.0, 0.0, 0.0, 0.0, T)
        assert ub == pytest.approx(ua, rel=1e-9)


def test_restart_policy_widens_funnel_instead_of_violating():
    ctrl = make(funnel_policy='restart', restart_fill=0.5)
    at_rest(ctrl, 0.0, 0.0, t=0.0)
    t = 5.0
    eps1 = -math.pi / 8
    u = at_rest(ctrl, 0.0, math.pi / 8, t=t)  # raw step long after ρ reached ρ∞
    d = ctrl.diagnostics()
    assert math.isfinite(u)
    assert u > 0.0
    assert d.funnel_restarts == 1
    assert d.funnel_violations == 0
    rho_restart = max(math.pi / 4, abs(eps1) / 0.5)
    assert d.rho == pytest.approx(rho_restart, rel=1e-15)
    assert d.lambda_ == pytest.approx(eps1 / rho_restart, rel=1e-12)
    # The funnel then shrinks again from the restart time (error now well inside it).
    at_rest(ctrl, math.pi / 8 - 0.01, math.pi / 8, t=t + 0.1)
    expected_rho = (math.pi / 4 - 0.002) * math.exp(-10.0 * 0.1) + 0.002
    assert ctrl.rho == pytest.approx(expected_rho, rel=1e-12)
    assert ctrl.funnel_restarts == 1


def test_restart_starts_from_error_when_larger_than_rho0():
    ctrl = make(funnel_policy='restart', restart_fill=0.5)
    at_rest(ctrl, 0.0, 0.0)
    at_rest(ctrl, 0.0, 2.0, t=1.0)
    assert ctrl.rho == pytest.approx(2.0 / 0.5, rel=1e-15)
    assert ctrl.lambda_ == pytest.approx(-0.5, rel=1e-15)


def test_new_setpoint_request_restarts_funnel_only_under_restart_policy():
    fixed, restart = make(), make(funnel_policy='restart')
    for ctrl in (fixed, restart):
        at_rest(ctrl, 0.0, 0.0)
    assert fixed.request_funnel_restart() is False
    assert restart.request_funnel_restart() is True
    at_rest(fixed, 0.0, 0.0, t=2.0)
    at_rest(restart, 0.0, 0.0, t=2.0)
    assert fixed.rho == pytest.approx((math.pi / 4 - 0.002) * math.exp(-20.0) + 0.002)
    assert restart.rho == pytest.approx(math.pi / 4, rel=1e-15)
    assert restart.funnel_restarts == 1


def test_without_ppc_funnel_is_monitored_but_not_saturated():
    ctrl = make(ppc=False)
    at_rest(ctrl, x1=0.0, x1d=1.0)
    d = ctrl.diagnostics()
    assert d.funnel_violations == 1
    assert d.lambda_ == pytest.approx(-1.0 / (math.pi / 4), rel=1e-12)
    assert d.zeta == 1.0


def test_g3_root_clamp_is_counted():
    ctrl = make(ppc=False)
    x3_beyond_supply = 1.2 * PS * DM / J  # P_L = 1.2·Ps, N > 0 → Ps − P_L < 0
    ctrl.step(0.0, 1.0, 0.0, 0.0, 0.0, x3_beyond_supply, 0.0, -1e12, T)
    assert ctrl.g3_clamps == 1
    assert math.isfinite(ctrl.u)


def test_rejects_wrong_argument_types():
    with pytest.raises(ValueError, match='ModelParams'):
        BacksteppingController(object(), ControllerParams())  # type: ignore[arg-type]
    with pytest.raises(ValueError, match='ControllerParams'):
        BacksteppingController(table1_model(), {'k1': 1.0})  # type: ignore[arg-type]


def test_diagnostics_snapshot_is_immutable():
    ctrl = make()
    step_inputs(ctrl, 0.0)
    d = ctrl.diagnostics()
    with pytest.raises(dataclasses.FrozenInstanceError):
        d.steps = 5  # type: ignore[misc]
    assert d.steps == 1
    assert d.u == ctrl.u


def test_cores_import_without_rclpy():
    code = (
        'import sys; sys.modules["rclpy"] = None\n'
        'import ehs_controller.controller, ehs_controller.discretisation\n'
        'import ehs_controller.funnel, ehs_controller.params, ehs_controller.variants\n'
    )
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
