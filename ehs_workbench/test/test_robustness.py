# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The proposed controller beyond the paper's two cases (docs/robustness.md).

- References the plant can follow, with the planner bounds derived from the plant's capability
  (``bounds: capability``): the error stays inside the paper's funnel, with the paper's fixed
  ρ(t), and the raw reference is tracked.
- References it cannot follow (the paper's ±30 rad/s, ±40 rad/s² planner bounds on a 3 rad
  step: the planner cruises at up to 11 rad/s, twice the plant's top speed): with
  ``funnel_policy: restart`` the command stays bounded, the exit is reported and the error
  returns inside the funnel once the reference has settled.
- The restart policy changes nothing where no exit happens (case 1 and case 2).

Scenarios: ``ehs_workbench/config/scenarios/{setpoints_capability, sine_fast, setpoints_valve10,
step3_paper_restart, step3_valve10_restart}.yaml``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ehs_controller.controller import BacksteppingController
from ehs_controller.params import load_controller_params
from ehs_planner.capability import capability_bounds
from ehs_runtime.config import load_model
from ehs_workbench.offline import RunRecord, run_offline
from ehs_workbench.scenario import load_scenario
from ehs_workbench.setup_loop import planner_params

RHO_INF = load_controller_params('proposed').rho_inf  # 2 mrad, the paper's final funnel
_CACHE: dict[tuple, RunRecord] = {}


def run(name: str, controller_overrides: tuple = ()) -> RunRecord:
    """The proposed controller on a scenario (cached for the module)."""
    key = (name, controller_overrides)
    if key not in _CACHE:
        scenario = load_scenario(name)
        if controller_overrides:
            scenario = replace(
                scenario, controller={**scenario.controller, **dict(controller_overrides)}
            )
        _CACHE[key] = run_offline(scenario, 'proposed')
    return _CACHE[key]


def settle_time(record: RunRecord, tol: float = 1e-3) -> float:
    """First time from which the planner output stays within ``tol`` of the final reference."""
    s = record.signals
    away = np.flatnonzero(np.abs(s['x1d'] - s['r'][-1]) > tol)
    return float(s['t'][away[-1] + 1]) if away.size else float(s['t'][0])


def assert_healthy(record: RunRecord) -> None:
    """Finite signals and no invalid or non-finite controller step."""
    d = record.controller_diagnostics
    for field in ('u', 'u_applied', 'x1', 'x2', 'x3'):
        assert np.isfinite(record.signals[field]).all(), field
    assert d.invalid_inputs == 0
    assert d.nonfinite_outputs == 0


# --- planner bounds of the scenarios ------------------------------------------------------------


def test_capability_bounds_of_the_scenarios():
    # Installed options: margin 0.8, d1_peak 500 rad/s², a_limit 40 rad/s² (the plant alone
    # would allow 376 rad/s², more than the loop tracks inside ρ∞, docs/robustness.md).
    model = load_model()
    plain = planner_params(load_scenario('setpoints_capability').planner, model)
    assert plain.v_max == pytest.approx(0.8 * (570.0 - 0.2 * 500.0) / 90.0, rel=1e-12)
    assert plain.v_min == -plain.v_max
    assert plain.a_max == 40.0
    assert plain.a_min == -40.0
    # eq C5 (docs/spec.md §3.8): 0.8·((Dm·Ps − B·v_max − Af)/J − 500) at v_max = 4.178 rad/s
    assert capability_bounds(model, 500.0)['a_max'] == pytest.approx(376.0, rel=1e-9)
    # A scenario's capability options update the installed ones key by key: u_max = 10 V
    # keeps d1_peak = 500 (2.70 rad/s; 3.12 rad/s if it were dropped).
    valve = planner_params(load_scenario('setpoints_valve10').planner, model)
    expected = capability_bounds(model, 500.0, u_max=10.0, a_limit=40.0)
    assert valve.v_max == pytest.approx(expected['v_max'], rel=1e-12)
    # eqs C1-C2 solved by hand (bisection): v_top(10 V, d̄1 = 500) = 3.373 rad/s, × 0.8
    assert valve.v_max == pytest.approx(2.698, abs=1e-3)
    assert valve.a_max == 40.0


# --- references the plant can follow (capability bounds, the paper's fixed funnel) -------------

FEASIBLE = ('setpoints_capability', 'sine_fast', 'setpoints_valve10')


@pytest.mark.parametrize('name', FEASIBLE)
def test_feasible_reference_stays_inside_the_papers_funnel(name):
    record = run(name)
    assert_healthy(record)
    assert record.metrics['funnel_max_ratio'] < 1.0
    assert record.counters['funnel_violations'] == 0
    assert record.controller_diagnostics.funnel_restarts == 0


@pytest.mark.parametrize('name', FEASIBLE)
def test_feasible_reference_is_tracked(name):
    record = run(name)
    s = record.signals
    assert record.metrics['Me_raw'] < 1e-3  # raw reference, steady windows
    assert abs(s['x1'][-1] - s['r'][-1]) < 1e-3


def test_setpoint_jumps_are_tracked_without_a_visible_overshoot():
    record = run('setpoints_capability')
    assert record.metrics['overshoot'] < 2e-3
    assert record.metrics['peak_u'] < 50.0


def test_valve_limited_command_never_exceeds_the_limit():
    record = run('setpoints_valve10')
    assert record.metrics['peak_u'] <= 10.0
    assert record.counters['valve_saturations'] == 0  # the controller clips first
    assert record.controller_diagnostics.output_clamps > 0  # the limit is active


OTHER_REFERENCES = {
    'step_small': {'type': 'step', 'time': 0.5, 'amplitude': 0.05},
    'step_2rad': {'type': 'step', 'time': 0.5, 'amplitude': 2.0},
    'step_minus_3rad': {'type': 'step', 'time': 0.5, 'amplitude': -3.0},
    'setpoints': {
        'type': 'sequence',
        'setpoints': [[0.3, 0.4], [0.9, -0.4], [1.5, 0.0], [1.8, 1.0]],
    },
    'sine_0.1_10': {'type': 'sine', 'amplitude': 0.1, 'frequency': 10.0},
    'sine_1_2': {'type': 'sine', 'amplitude': 1.0, 'frequency': 2.0},
    # Faster than the planner bounds allow (45 rad/s², 6 rad/s): the planner lags the
    # reference, the controller still tracks the planner.
    'sine_0.05_30': {'type': 'sine', 'amplitude': 0.05, 'frequency': 30.0},
    'sine_2_3': {'type': 'sine', 'amplitude': 2.0, 'frequency': 3.0},
}


@pytest.mark.parametrize('law', ['tanh', 'sat'])
@pytest.mark.parametrize('ref', sorted(OTHER_REFERENCES))
def test_capability_bounds_keep_any_reference_inside_the_funnel(ref, law):
    scenario = replace(
        load_scenario('case1'),
        name=f'{ref}_{law}',
        duration=3.0,
        reference=OTHER_REFERENCES[ref],
        planner={'bounds': 'capability', 'law': law},
        windows=(),
    )
    record = run_offline(scenario, 'proposed')
    assert_healthy(record)
    assert record.metrics['funnel_max_ratio'] < 1.0
    assert record.counters['funnel_violations'] == 0
    e1 = record.signals['x1'] - record.signals['x1d']
    assert abs(e1[-1]) < 1e-3
    assert record.metrics['peak_u'] < 50.0


# --- references the plant cannot follow (paper bounds, 3 rad step, restart policy) ------------

INFEASIBLE = ('step3_paper_restart', 'step3_valve10_restart')


@pytest.mark.parametrize('name', INFEASIBLE)
def test_infeasible_reference_reports_the_funnel_exit(name):
    record = run(name)
    assert_healthy(record)
    # The paper's fixed funnel is left (reported in the results) and the controller's own
    # funnel restarted (diagnostics), before λ had to be saturated.
    assert record.metrics['funnel_max_ratio'] > 1.0
    assert record.controller_diagnostics.funnel_restarts >= 1
    assert record.counters['funnel_violations'] == 0


def test_infeasible_reference_unsaturated_command_stays_bounded():
    # No valve limit, as in the paper's lockstep runs. Bound: 4 kV, below what the paper's own
    # raw-step baselines command on the π/8 step of case 1 (3.9-4.1 kV here); the command is
    # large because the plant sits at its supply pressure, where the square root of g3 is
    # clamped (1e3 Pa: g3 at 1 % of its value at P_L = 0). Restarting at the funnel edge
    # instead (restart_threshold 1.0) reached 1.2e5 V on this run.
    record = run('step3_paper_restart')
    assert record.metrics['peak_u'] < 4000.0


def test_infeasible_reference_valve_limited_command_stays_at_the_limit():
    record = run('step3_valve10_restart')
    assert record.metrics['peak_u'] <= 10.0
    assert record.counters['valve_saturations'] == 0


@pytest.mark.parametrize('name', INFEASIBLE)
def test_error_returns_inside_the_funnel_after_the_reference_settles(name):
    record = run(name)
    s = record.signals
    t_settle = settle_time(record)
    assert t_settle < 2.0  # the planner is on 3 rad from about 1.55 s
    after = s['t'] >= t_settle + 1.0
    e1 = s['x1'] - s['x1d']
    # Inside the paper's final funnel ρ∞, hence inside any restarted one (ρ ≥ ρ∞).
    assert np.abs(e1[after]).max() < RHO_INF
    assert abs(record.controller_diagnostics.lambda_) < 1.0
    assert abs(s['x1'][-1] - s['r'][-1]) < 1e-3
    assert record.metrics['Me'] < RHO_INF  # steady window [4, 6) s


def test_papers_fixed_funnel_does_not_recover_from_an_exit():
    # Why the restart policy exists: with the paper's fixed ρ(t) the same valve-limited
    # 3 rad step leaves the funnel and λ stays saturated at its edge (ζ ≈ 1.25e5 1/rad at
    # ρ∞): the compensator states run away until they overflow, the controller then answers
    # its safe 0 V (counted in nonfinite_outputs) and the position is lost. Violations are
    # counted and the command stays finite and within the limit all the same.
    record = run('step3_valve10_restart', (('funnel_policy', 'fixed'),))
    s = record.signals
    assert np.isfinite(s['u']).all()
    assert record.metrics['peak_u'] <= 10.0
    assert record.counters['funnel_violations'] > 1000
    assert abs(s['x1'][-1] - s['r'][-1]) > 0.1


@pytest.mark.parametrize(('lam', 'restarts'), [(0.85, 0), (0.95, 1), (-0.95, 1)])
def test_restart_happens_before_the_funnel_edge(lam, restarts):
    # restart_threshold 0.9: ρ restarts once |λ| passes 0.9, well before the saturation bound
    # 0.998 where ζ (and the command) explode.
    params = replace(load_controller_params('proposed'), funnel_policy='restart')
    assert params.restart_threshold == 0.9
    ctrl = BacksteppingController(load_model(), params)
    ctrl.step(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1e-3)
    t = 5.0  # ρ(5 s) = ρ∞ to 1e-21
    ctrl.step(t, 0.0, 0.0, lam * RHO_INF, 0.0, 0.0, 0.0, 0.0, 1e-3)
    assert ctrl.funnel_restarts == restarts
    assert ctrl.funnel_violations == 0


def test_restart_threshold_must_exceed_the_restart_fill():
    with pytest.raises(ValueError, match='restart_threshold'):
        replace(load_controller_params('proposed'), restart_threshold=0.4, restart_fill=0.5)


# --- the restart policy is inert when the error stays inside the funnel -----------------------


@pytest.mark.parametrize('name', ['case1', 'case2'])
def test_restart_policy_is_inert_on_the_paper_cases(name):
    default = run(name)
    assert load_controller_params('proposed').funnel_policy == 'fixed'  # the paper's default
    restart = run(name, (('funnel_policy', 'restart'),))
    assert restart.controller_diagnostics.funnel_restarts == 0
    for field, values in default.signals.items():
        np.testing.assert_array_equal(restart.signals[field], values, err_msg=field)
    assert restart.metrics == default.metrics
    assert restart.counters == default.counters
