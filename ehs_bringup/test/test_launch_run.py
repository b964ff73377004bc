# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""How ``ehs_launch`` follows a lockstep run (:func:`ehs_bringup.launch_run.follow_lockstep`),
against a stand-in monitor: a graph whose samples stop coming ends as stalled after the
stall time, not at the run's timeout."""

from __future__ import annotations

import time
from types import SimpleNamespace

import pytest

from ehs_bringup.launch_run import EXIT_NODE_FAILED, EXIT_STALLED, StopRequest, follow_lockstep
from ehs_bringup.processes import ProcessGroup

PERIOD = 1e-3


class _Graph:
    """A stand-in for the launcher's monitor: ``stall_after`` new samples, one every 5 ms of
    wall time, then none."""

    def __init__(self, stall_after: int) -> None:
        self.start = time.monotonic()
        self.stall_after = stall_after
        self.wall_s = 0.0

    def _count(self) -> int:
        return min(self.stall_after, int((time.monotonic() - self.start) / 5e-3) + 1)

    def spin_once(self, timeout: float) -> None:
        time.sleep(timeout)

    def since_new_sample(self) -> float:
        last = self.start + (self._count() - 1) * 5e-3
        return time.monotonic() - last

    def samples(self) -> int:
        return self._count()

    def sim_time(self) -> float:
        return self._count() * PERIOD

    def latest_stamp(self) -> int:
        return round((self._count() - 1) * PERIOD * 1e9)

    def steps_per_s(self) -> float:
        return 200.0


def _plan(stall_timeout: float, run_timeout: float, samples: int = 10_000) -> SimpleNamespace:
    scenario = SimpleNamespace(duration=10.0, samples=samples)
    return SimpleNamespace(stall_timeout=stall_timeout, run_timeout=run_timeout, scenario=scenario)


def test_a_graph_without_new_samples_ends_as_stalled_after_the_stall_time(capsys):
    graph = _Graph(stall_after=100)  # sample 99 at t = 0.099 s, reached after 0.5 s
    t0 = time.monotonic()
    code = follow_lockstep(graph, ProcessGroup(), _plan(1.5, 60.0), StopRequest())
    took = time.monotonic() - t0
    assert code == EXIT_STALLED
    assert 2.0 <= took < 30.0, 'the last sample at 0.5 s, then 1.5 s without one'
    assert 'the graph stalled at t = 0.099 s: no new sample for 1.5 s' in capsys.readouterr().err
    assert graph.wall_s == pytest.approx(took, abs=0.5)


def test_a_graph_with_every_sample_in_is_finishing_not_stalled(capsys):
    """All the scenario's samples came: the plant waits for its readers before it exits
    (a recorder behind): the run timeout, not the stall time, bounds that wait."""
    graph = _Graph(stall_after=100)
    code = follow_lockstep(graph, ProcessGroup(), _plan(1.5, 4.0, samples=100), StopRequest())
    assert code == EXIT_NODE_FAILED
    err = capsys.readouterr().err
    assert 'stalled' not in err
    assert 'run timeout after 4 s' in err


def test_the_run_timeout_comes_first_when_it_is_shorter():
    graph = _Graph(stall_after=10**9)
    code = follow_lockstep(graph, ProcessGroup(), _plan(60.0, 1.0), StopRequest())
    assert code == EXIT_NODE_FAILED


def test_the_verdict_of_a_real_time_run_names_the_late_fraction_and_the_outcome():
    from ehs_bringup.launch_report import kept_time, verdict_line

    meta = {'late_fraction': 0.0049, 'overruns': 2}
    assert kept_time(meta, 0.005)
    assert not kept_time({**meta, 'late_fraction': 0.0051}, 0.005)
    assert not kept_time({'overruns': 0}, 0.005), 'no figure is no proof'
    assert verdict_line({'outcome': 'ok'}, meta, 0.005) == (
        'verdict: kept time (late 0.49 % <= --max-late 0.5 %, 2 overruns); the funnel held'
    )
    line = verdict_line({'outcome': 'left_funnel'}, {'late_fraction': 0.84}, 0.005)
    assert line == (
        'verdict: did NOT keep time (late 84.00 % > --max-late 0.5 %, 0 overruns); LEFT ITS FUNNEL'
    )
