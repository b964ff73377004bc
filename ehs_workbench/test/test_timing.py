# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Command timing at the actuator, on hand-made timelines with known answers."""

from __future__ import annotations

import pytest

from ehs_workbench.timing import command_timing

T = 1_000_000  # 1 ms [ns]


def test_whole_periods_a_command_applied_from_the_next_period_is_in_time() -> None:
    engaged = [0, T, 2 * T, 4 * T]  # sample 3 missing: one overrun
    commands = {0: 2.0, T: -1.0, 2 * T: 3.0, 4 * T: 5.0}
    # applied over [t_j, t_j + T]: command 0 from T (in time), command T from 3T (late:
    # 2 periods), command 2T never (overtaken), command 4T from 5T (in time)
    applied = {T: 2.0, 2 * T: 2.0, 3 * T: -1.0, 4 * T: -1.0, 5 * T: 5.0}
    out = command_timing(engaged, commands, applied, T)
    assert out['engaged_samples'] == 4
    assert out['overruns'] == 1
    assert out['late_fraction'] == pytest.approx(2 / 4)
    assert out['latency_max_s'] == pytest.approx(2e-3)
    assert out['latency_p50_s'] == pytest.approx(1e-3)


def test_reported_switch_times_give_exact_latency_and_a_missed_period_is_late() -> None:
    engaged = [0, T, 2 * T, 3 * T]
    # when each command took effect (the board's switch reports): 0.4 ms, 1.2 ms (after the
    # next sample: late), 0.9 ms, and command 3T never (late)
    effect = {0: 400_000, T: T + 1_200_000, 2 * T: 2 * T + 900_000}
    out = command_timing(engaged, {}, {}, T, effect)
    assert out['late_fraction'] == pytest.approx(2 / 4)
    assert out['latency_p50_s'] == pytest.approx(0.9e-3)
    assert out['latency_max_s'] == pytest.approx(1.2e-3)
    assert out['overruns'] == 0


def test_a_switch_report_dates_its_command_at_the_switch_or_by_the_period_end() -> None:
    from ehs_workbench.timing import _note_effect

    nan = float('nan')
    effect: dict[int, int] = {}
    # [u, before, after, switch_offset, command_stamp] of the period from the stamp
    _note_effect(effect, 5 * T, (1.2, 0.0, 2.0, 0.4e-3, float(5 * T)), T)  # inside: +0.4 ms
    # no switch inside (next_tick switches on the grid): held over the whole period from 7T
    _note_effect(effect, 7 * T, (2.0, 2.0, 2.0, nan, float(6 * T)), T)
    _note_effect(effect, 7 * T, (2.0, 2.0, 2.0, nan, float(5 * T)), T)  # later: kept first
    _note_effect(effect, 8 * T, (0.0, 2.0, 0.0, 0.1e-3, nan), T)  # the board's own 0 V
    assert effect == {5 * T: 5 * T + 400_000, 6 * T: 7 * T}
