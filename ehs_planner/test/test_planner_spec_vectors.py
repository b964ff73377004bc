# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The test vectors of docs/spec.md §3 (π/8 and 40 rad steps, laws sat and tanh, paper bounds)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ehs_planner.planner import PlannerParams, TrajectoryPlanner

# Every value below is derived in docs/spec.md §3.6: the sat vectors in closed form (bang-bang
# and trapezoid, velocity and position balance of eq 31), the tanh limit cycle from its
# four-sample relay pattern (A·T² peak to peak at 1/(4T)), the tanh overshoot measured on the
# literal transcription of test_planner_literal_spec.py.
T = 1.0e-3
PI_8 = math.pi / 8.0


def _step_response(target: float, n: int, law: str) -> np.ndarray:
    """Rows (p_k, q_k, u_k) of the planner driven by a step to ``target`` at k = 0."""
    planner = TrajectoryPlanner(PlannerParams(law=law))
    return np.array([planner.step(target, 0.0, T) for _ in range(n)])


@pytest.fixture(scope='module')
def sat_pi_8() -> np.ndarray:
    return _step_response(PI_8, 600, 'sat')


@pytest.fixture(scope='module')
def sat_40() -> np.ndarray:
    return _step_response(40.0, 3000, 'sat')


@pytest.fixture(scope='module')
def tanh_pi_8() -> np.ndarray:
    return _step_response(PI_8, 3000, 'tanh')


def test_sat_pi_8_accelerates_at_a_max_until_sample_98(sat_pi_8):
    np.testing.assert_allclose(sat_pi_8[:99, 2], 40.0, rtol=0.0, atol=1e-12)


def test_sat_pi_8_switching_sample_99(sat_pi_8):
    assert sat_pi_8[99, 2] == pytest.approx(-33.342609104, abs=1e-8)


def test_sat_pi_8_brakes_at_a_min_from_100_to_197(sat_pi_8):
    np.testing.assert_allclose(sat_pi_8[100:198, 2], -40.0, rtol=0.0, atol=1e-9)


def test_sat_pi_8_last_braking_sample_198(sat_pi_8):
    assert sat_pi_8[198, 2] == pytest.approx(-6.657390896, abs=1e-8)


def test_sat_pi_8_position_at_sample_100(sat_pi_8):
    assert sat_pi_8[100, 0] == pytest.approx(0.199963328695, abs=1e-11)


def test_sat_pi_8_lands_on_target_at_199_and_stays(sat_pi_8):
    np.testing.assert_allclose(sat_pi_8[199:, 0], PI_8, rtol=0.0, atol=1e-15)
    np.testing.assert_allclose(sat_pi_8[199:, 1], 0.0, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(sat_pi_8[199:, 2], 0.0, rtol=0.0, atol=1e-9)
    assert abs(sat_pi_8[198, 0] - PI_8) > 1e-6


def test_sat_pi_8_peak_velocity(sat_pi_8):
    assert sat_pi_8[:, 1].max() == pytest.approx(3.96, abs=1e-9)


def test_sat_pi_8_has_no_overshoot(sat_pi_8):
    assert sat_pi_8[:, 0].max() <= PI_8 + 1e-15


def test_sat_40_rad_cruises_at_v_max_from_sample_750(sat_40):
    q = sat_40[:, 1]
    assert q[749] < 30.0 - 1e-6
    np.testing.assert_allclose(q[750:1334], 30.0, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(sat_40[750:1333, 2], 0.0, rtol=0.0, atol=1e-9)


def test_sat_40_rad_first_braking_sample_is_1333(sat_40):
    assert int(np.argmax(sat_40[:, 2] < 0.0)) == 1333


def test_sat_40_rad_at_rest_on_target_from_sample_2084(sat_40):
    p, q = sat_40[:, 0], sat_40[:, 1]
    at_rest = (np.abs(p - 40.0) < 1e-9) & (np.abs(q) < 1e-6)
    assert at_rest[2084:].all()
    assert not at_rest[2083]
    # the analytic trapezoid time: 2·v/a + (D − v²/a)/v = 1.5 + 17.5/30 = 2.0833 s
    assert 2084 * T == pytest.approx(1.5 + 17.5 / 30.0, abs=1e-3)


def test_sat_40_rad_overshoot_below_1e_9(sat_40):
    assert sat_40[:, 0].max() - 40.0 < 1e-9


def test_tanh_pi_8_overshoots_by_6_6e_4(tanh_pi_8):
    assert tanh_pi_8[:, 0].max() - PI_8 == pytest.approx(6.6e-4, rel=0.02)


def test_tanh_pi_8_limit_cycle_amplitude_4e_5_peak_to_peak(tanh_pi_8):
    tail = tanh_pi_8[1000:, 0]
    assert tail.max() - tail.min() == pytest.approx(4.0e-5, rel=0.05)
    assert abs(tail.mean() - PI_8) < 5.0e-6


def test_tanh_pi_8_limit_cycle_is_250_hz_by_fft(tanh_pi_8):
    tail = tanh_pi_8[1000:, 0]
    spectrum = np.abs(np.fft.rfft(tail - tail.mean()))
    freqs = np.fft.rfftfreq(tail.size, T)
    assert freqs[int(np.argmax(spectrum))] == pytest.approx(250.0, abs=1.0)


def test_tanh_pi_8_limit_cycle_is_250_hz_by_zero_crossings(tanh_pi_8):
    tail = tanh_pi_8[1000:, 0]
    centred = tail - 0.5 * (tail.max() + tail.min())
    crossings = np.count_nonzero(np.diff(np.signbit(centred)))
    duration = tail.size * T
    # two crossings per period
    assert crossings / (2.0 * duration) == pytest.approx(250.0, rel=0.01)
