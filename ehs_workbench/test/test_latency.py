# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The offline command latency (scenario key ``latency:``, ehs_workbench.latency)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ehs_runtime.errors import ParameterError
from ehs_workbench.latency import CommandPath, LatencyParams
from ehs_workbench.offline import run_offline
from ehs_workbench.scenario import Scenario, load_scenario

T = 1.0e-3


class _Recorder:
    """A plant that applies what it is given and records (u, dt) per call."""

    def __init__(self) -> None:
        self.calls: list[tuple[float, float]] = []

    def step(self, u: float, dt: float) -> float:
        self.calls.append((u, dt))
        return u


def test_immediate_update_switches_inside_the_period_at_t_plus_tau():
    path = CommandPath(LatencyParams(fixed=4.0e-4), T)
    plant = _Recorder()
    path.submit(0, 2.0)
    mean = path.advance(plant, 0)
    assert plant.calls == [(0.0, pytest.approx(4.0e-4)), (2.0, pytest.approx(6.0e-4))]
    assert mean == pytest.approx(2.0 * 0.6)  # 0 V for 0.4 ms, 2 V for 0.6 ms


def test_a_command_with_its_own_latency_takes_effect_after_it_and_is_never_dropped():
    path = CommandPath(LatencyParams(fixed=4.0e-4, drop=0.999), T)  # a drawn one: dropped (seeded)
    plant = _Recorder()
    path.submit(0, 2.0, latency=2.5e-4)
    mean = path.advance(plant, 0)
    assert plant.calls == [(0.0, pytest.approx(2.5e-4)), (2.0, pytest.approx(7.5e-4))]
    assert mean == pytest.approx(2.0 * 0.75)  # 0 V for 0.25 ms, 2 V for 0.75 ms
    path.submit(1, 3.0)  # drawn: dropped
    assert path.advance(plant, 1) == 2.0
    assert path.dropped == 1


def test_next_tick_update_waits_for_the_next_period_start():
    path = CommandPath(LatencyParams(fixed=4.0e-4, dac_update='next_tick'), T)
    plant = _Recorder()
    path.submit(0, 2.0)
    assert path.advance(plant, 0) == 0.0
    path.submit(1, 3.0)
    assert path.advance(plant, 1) == 2.0  # the command of t_0 holds over [t_1, t_2]
    assert path.advance(plant, 2) == 3.0
    assert [dt for _u, dt in plant.calls] == [pytest.approx(T)] * 3


def test_an_overtaken_command_is_never_applied():
    path = CommandPath(LatencyParams(), T)
    plant = _Recorder()
    path._queue = [(0.9e-3, 0, 1.0), (0.5e-3, 1, 5.0)]  # the newer one arrives first
    path.advance(plant, 0)
    assert [u for u, _dt in plant.calls] == [0.0, 5.0]
    assert path.overtaken == 1


def test_drops_follow_the_probability_and_the_seed():
    runs = []
    for _ in range(2):
        path = CommandPath(LatencyParams(drop=0.2, seed=7), T)
        for k in range(20000):
            path.submit(k, 1.0)
        runs.append(path.dropped)
    assert runs[0] == runs[1]  # reproducible
    # Binomial(20000, 0.2): mean 4000, sd 57; 5 sd either side.
    assert abs(runs[0] - 4000) < 5 * 57


def test_uniform_jitter_stays_within_fixed_plus_jitter():
    path = CommandPath(LatencyParams(fixed=1.0e-4, jitter=3.0e-4), T)
    for k in range(1000):
        path.submit(k, float(k))
    delays = np.array([t - k * T for t, k, _u in path._queue])
    assert delays.min() >= 1.0e-4 - 1e-15
    assert delays.max() < 4.0e-4
    assert delays.mean() == pytest.approx(2.5e-4, abs=2e-5)  # 1e-4 + 3e-4/2


def test_offline_run_with_one_period_next_tick_applies_each_command_one_period_late():
    base = load_scenario('case2')
    scenario = replace(base, duration=0.2, latency=LatencyParams(fixed=T, dac_update='next_tick'))
    run = run_offline(scenario, 'proposed')
    u, applied = run.signals['u'], run.signals['u_applied']
    assert applied[0] == 0.0
    np.testing.assert_array_equal(applied[1:], u[:-1])


def test_a_bad_latency_section_is_refused_with_its_name():
    with pytest.raises(ParameterError, match='dac_update'):
        Scenario.from_mapping(
            {'reference': {'type': 'constant', 'value': 0.0}, 'latency': {'dac_update': 'x'}}
        )
