# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Invariants of the planner: bounds, time optimality, tracking, eq 31, step contract."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from ehs_planner.planner import PlannedPoint, PlannerParams, TrajectoryPlanner
from ehs_planner.references import Reference, Sequence, Sine
from ehs_runtime.errors import ParameterError

T = 1.0e-3
PAPER = {'v_max': 30.0, 'v_min': -30.0, 'a_max': 40.0, 'a_min': -40.0}
ASYMMETRIC = {'v_max': 12.0, 'v_min': -7.0, 'a_max': 60.0, 'a_min': -25.0}
TOL = 1e-9


def _run(planner: TrajectoryPlanner, ref: Reference, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Planner rows (p, q, u) and reference rows (r, ṙ, r̈) for samples 0..n-1."""
    out, refs = [], []
    for k in range(n):
        r = ref.at(k * T)
        refs.append(r)
        out.append(planner.step(r.position, r.velocity, T))
    return np.array(out), np.array(refs)


def _random_references(rng: random.Random, bounds: dict[str, float]) -> list[Reference]:
    refs: list[Reference] = []
    for _ in range(6):
        t, setpoints = 0.0, []
        for _ in range(6):
            t += rng.uniform(0.05, 0.5)
            setpoints.append((t, rng.uniform(-4.0, 4.0)))
        refs.append(Sequence(setpoints, initial=rng.uniform(-1.0, 1.0)))
    for _ in range(4):
        # reference velocity within the velocity bounds, acceleration anything
        w = rng.uniform(0.2, 40.0)
        amp = rng.uniform(0.1, 1.0) * min(bounds['v_max'], -bounds['v_min']) / w
        refs.append(Sine(amp, w, rng.uniform(0.0, 2 * math.pi), rng.uniform(-1.0, 1.0)))
    for _ in range(4):
        # reference velocity and acceleration far beyond the bounds
        refs.append(
            Sine(rng.uniform(0.5, 3.0), rng.uniform(15.0, 30.0), rng.uniform(0.0, 2 * math.pi))
        )
    return refs


@pytest.mark.parametrize('bounds', [PAPER, ASYMMETRIC], ids=['paper', 'asymmetric'])
def test_sat_planner_never_exceeds_velocity_and_acceleration_bounds(bounds):
    rng = random.Random(20260)
    params = PlannerParams(law='sat', **bounds)
    for ref in _random_references(rng, bounds):
        planner = TrajectoryPlanner(params)
        out, _ = _run(planner, ref, 2000)
        q, u = out[:, 1], out[:, 2]
        assert q.max() <= bounds['v_max'] + TOL, ref
        assert q.min() >= bounds['v_min'] - TOL, ref
        assert u.max() <= bounds['a_max'] + TOL, ref
        assert u.min() >= bounds['a_min'] - TOL, ref
        assert bounds['v_min'] - TOL <= planner.state[1] <= bounds['v_max'] + TOL


def test_literal_spec_algorithm_leaves_velocity_bounds_for_infeasible_reference_velocity():
    """Why clamp_reference_velocity exists: a sine at 3·v_max pulls ẋ1d beyond v_max."""
    ref = Sine(1.0, 10.0)  # ṙ up to 10 rad/s against v ∈ [−7, 12]: beyond v_min
    literal = TrajectoryPlanner(
        PlannerParams(law='sat', clamp_reference_velocity=False, **ASYMMETRIC)
    )
    clamped = TrajectoryPlanner(PlannerParams(law='sat', **ASYMMETRIC))
    q_literal = _run(literal, ref, 3000)[0][:, 1]
    q_clamped = _run(clamped, ref, 3000)[0][:, 1]
    assert max(q_literal.max() - 12.0, -7.0 - q_literal.min()) > 0.1
    assert q_clamped.max() <= 12.0 + TOL
    assert q_clamped.min() >= -7.0 - TOL


def test_clamp_reference_velocity_is_bit_identical_inside_the_bounds():
    ref = Sine(math.pi / 4, math.pi / 2)
    for law in ('sat', 'tanh'):
        a = TrajectoryPlanner(PlannerParams(law=law, clamp_reference_velocity=False))
        b = TrajectoryPlanner(PlannerParams(law=law))
        assert np.array_equal(_run(a, ref, 2000)[0], _run(b, ref, 2000)[0])


@pytest.mark.parametrize('bounds', [PAPER, ASYMMETRIC], ids=['paper', 'asymmetric'])
def test_tanh_planner_keeps_acceleration_bounds_and_velocity_within_one_sample(bounds):
    rng = random.Random(7)
    params = PlannerParams(law='tanh', **bounds)
    slack = T * max(bounds['a_max'], -bounds['a_min']) + TOL
    for ref in _random_references(rng, bounds):
        out, _ = _run(TrajectoryPlanner(params), ref, 2000)
        q, u = out[:, 1], out[:, 2]
        assert bounds['a_min'] - TOL <= u.min()
        assert u.max() <= bounds['a_max'] + TOL
        assert bounds['v_min'] - slack <= q.min()
        assert q.max() <= bounds['v_max'] + slack


def _minimum_time(distance: float, bounds: dict[str, float]) -> float:
    """Continuous rest-to-rest minimum time: bang-bang triangle or trapezoid [s]."""
    if distance >= 0.0:
        v, a_go, a_stop = bounds['v_max'], bounds['a_max'], -bounds['a_min']
    else:
        v, a_go, a_stop = -bounds['v_min'], -bounds['a_min'], bounds['a_max']
    d = abs(distance)
    k = 0.5 * (1.0 / a_go + 1.0 / a_stop)  # distance per v² of accelerate + brake
    if d <= k * v * v:
        v_peak = math.sqrt(d / k)
        return v_peak / a_go + v_peak / a_stop
    return v / a_go + v / a_stop + (d - k * v * v) / v


@pytest.mark.parametrize('bounds', [PAPER, ASYMMETRIC], ids=['paper', 'asymmetric'])
@pytest.mark.parametrize('distance', [0.01, 0.3, math.pi / 8, 1.0, 3.0, 10.0, -0.05, -1.0, -8.0])
def test_rest_to_rest_step_arrives_at_the_analytic_minimum_time(bounds, distance):
    t_min = _minimum_time(distance, bounds)
    n = int(t_min / T) + 300
    planner = TrajectoryPlanner(PlannerParams(law='sat', **bounds))
    out = np.array([planner.step(distance, 0.0, T) for _ in range(n)])
    at_rest = (np.abs(out[:, 0] - distance) < 1e-9) & (np.abs(out[:, 1]) < 1e-6)
    assert at_rest[-200:].all()
    arrival = int(np.flatnonzero(~at_rest)[-1]) + 1
    assert abs(arrival - t_min / T) <= 2.0
    overshoot = (out[:, 0] - distance) * math.copysign(1.0, distance)
    assert overshoot.max() < 1e-9


@pytest.mark.parametrize(
    ('bounds', 'ref'),
    [
        (PAPER, Sine(math.pi / 4, math.pi / 2)),  # paper case 2
        (ASYMMETRIC, Sine(0.5, 6.0, phase=1.0, offset=0.2)),  # starts off the sine, ṙ ≠ 0
    ],
    ids=['paper_case_2', 'asymmetric_offset'],
)
def test_sat_planner_converges_to_a_feasible_sine(bounds, ref):
    out, refs = _run(TrajectoryPlanner(PlannerParams(law='sat', **bounds)), ref, 6000)
    steady = slice(1000, None)
    # The filter predicts with ṙ held over a sample, so it lags by O(T²) of the reference's
    # higher derivatives: position ~ A·ω²·T², velocity ~ A·ω³·T², acceleration ~ A·ω³·T.
    amp, w = ref.amplitude, ref.frequency
    assert np.abs(out[steady, 0] - refs[steady, 0]).max() < 2.0 * amp * w**2 * T**2
    assert np.abs(out[steady, 1] - refs[steady, 1]).max() < 2.0 * amp * w**3 * T**2
    assert np.abs(out[steady, 2] - refs[steady, 2]).max() < 2.0 * amp * w**3 * T


def test_tanh_planner_tracks_the_paper_sine_but_chatters():
    ref = Sine(math.pi / 4, math.pi / 2)
    out, refs = _run(TrajectoryPlanner(PlannerParams(law='tanh')), ref, 4000)
    steady = slice(1000, None)
    # within 6.6e-5 rad of the sine in the offline study (docs/results.md); 3× margin
    assert np.abs(out[steady, 0] - refs[steady, 0]).max() < 2e-4
    # effectively bang-bang: the planned acceleration swings over most of ±40 rad/s²
    assert np.abs(out[steady, 2] - refs[steady, 2]).max() > 20.0


def test_output_is_the_state_before_the_update_of_eq_31():
    planner = TrajectoryPlanner(PlannerParams(law='sat'))
    planner.reset(0.1, -0.2)
    prev = planner.step(1.0, 0.0, T)
    assert (prev.position, prev.velocity) == (0.1, -0.2)
    for _ in range(50):
        point = planner.step(1.0, 0.0, T)
        assert point.position == pytest.approx(
            prev.position + T * prev.velocity + 0.5 * T * T * prev.acceleration, abs=1e-15
        )
        assert point.velocity == pytest.approx(prev.velocity + T * prev.acceleration, abs=1e-15)
        prev = point
    assert isinstance(prev, PlannedPoint)


def test_reset_restarts_the_filter_exactly():
    planner = TrajectoryPlanner(PlannerParams(law='sat'))
    first = [planner.step(0.5, 0.0, T) for _ in range(100)]
    planner.reset()
    assert planner.state == (0.0, 0.0)
    assert [planner.step(0.5, 0.0, T) for _ in range(100)] == first


def test_step_uses_the_dt_it_is_given():
    slow = TrajectoryPlanner(PlannerParams(law='sat', period=2.0e-3))
    fast = TrajectoryPlanner(PlannerParams(law='sat'))  # nominal 1 ms, stepped at 2 ms
    for _ in range(200):
        assert slow.step(1.0, 0.0, 2.0e-3) == fast.step(1.0, 0.0, 2.0e-3)


@pytest.mark.parametrize('dt', [0.0, -1e-3, math.nan, math.inf])
def test_step_rejects_a_bad_dt_and_keeps_its_state(dt):
    planner = TrajectoryPlanner(PlannerParams())
    planner.step(1.0, 0.0, T)
    before = planner.state
    with pytest.raises(ParameterError, match='dt'):
        planner.step(1.0, 0.0, dt)
    assert planner.state == before
    planner.step(1.0, 0.0, T)  # still usable


@pytest.mark.parametrize(('r', 'r_dot'), [(math.nan, 0.0), (0.0, math.inf), (-math.inf, 0.0)])
def test_step_rejects_a_non_finite_reference_and_keeps_its_state(r, r_dot):
    planner = TrajectoryPlanner(PlannerParams())
    planner.step(1.0, 0.0, T)
    before = planner.state
    with pytest.raises(ValueError, match='finite'):
        planner.step(r, r_dot, T)
    assert planner.state == before


def test_reset_rejects_non_finite_state():
    planner = TrajectoryPlanner(PlannerParams())
    with pytest.raises(ParameterError):
        planner.reset(math.nan, 0.0)
