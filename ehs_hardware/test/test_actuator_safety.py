# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The driver-side safety rules of docs/hardware.md §5 (rows 3, 7, 9), ROS-free."""

from __future__ import annotations

import dataclasses
import math

import pytest

from ehs_hardware.backend import AppliedReport, SensorReading
from ehs_hardware.safety import (
    CommandVerdict,
    SafetyLimits,
    SafetySupervisor,
    command_verdict,
    period_mean,
)
from ehs_runtime.errors import ParameterError

T = 1_000_000
MS = 1_000_000
LIMITS = SafetyLimits(
    theta_min=-1.0,
    theta_max=1.0,
    velocity_max=5.0,
    pressure_min=0.0,
    pressure_max=2.0e7,
    max_sensor_age=0.02,
    watchdog_timeout=0.02,
    stuck_encoder_volts=1.0,
)


def reading(k: int, now: int, **changes: object) -> SensorReading:
    base = SensorReading(
        seq=k,
        boot_id=7,
        time_ns=k * T,
        received_ns=now,
        theta=0.1,
        p_a=5.0e6,
        p_b=5.0e6,
        applied=AppliedReport(0.0, 0.0, 0, None, 0, False),
    )
    return dataclasses.replace(base, **changes)


def armed_supervisor(now: int) -> SafetySupervisor:
    sup = SafetySupervisor(LIMITS, 1e-3)
    sup.command_valid(now)
    assert sup.arm_refusal(now, reading(1, now), reading(0, now), False) == ''
    sup.arm(now)
    return sup


def test_arming_needs_every_condition() -> None:
    now = 10**12
    sup = SafetySupervisor(LIMITS, 1e-3)
    fresh = reading(1, now)
    assert 'no sensor frames' in sup.arm_refusal(now, None, None, False)
    assert 'no sensor frames' in sup.arm_refusal(now, fresh, None, True)
    assert 'not streaming' in sup.arm_refusal(now, fresh, None, False)
    sup.command_valid(now - 30 * MS)  # older than the 20 ms watchdog: not streaming
    assert 'not streaming' in sup.arm_refusal(now, fresh, None, False)
    sup.command_valid(now)
    assert 'stale' in sup.arm_refusal(now + 21 * MS, fresh, None, False)
    assert 'E-stop' in sup.arm_refusal(now, reading(1, now, estop=True), None, False)
    assert 'BOOT' in sup.arm_refusal(now, reading(1, now, faults=('BOOT',)), None, False)
    assert 'travel' in sup.arm_refusal(now, reading(1, now, theta=1.01), None, False)
    assert 'pressure' in sup.arm_refusal(now, reading(1, now, p_b=2.1e7), None, False)
    assert 'pressure' in sup.arm_refusal(now, reading(1, now, p_a=math.nan), None, False)
    assert sup.arm_refusal(now, fresh, reading(0, now), False) == ''


@pytest.mark.parametrize(
    ('changes', 'cause'),
    [
        ({'estop': True}, 'E-stop'),
        ({'faults': ('WATCHDOG',)}, 'board fault'),
        ({'rebooted': True, 'faults': ('BOOT',)}, 'board reboot'),
        ({'theta': -1.2}, 'travel limit'),
        ({'p_a': 2.5e7}, 'pressure limit'),
        ({'p_b': -1.0}, 'pressure limit'),
        ({'theta': 0.1 + 0.006}, 'overspeed'),  # 6 rad/s over one 1 ms period
    ],
)
def test_each_sample_fault_disarms_and_latches(changes: dict, cause: str) -> None:
    now = 10**12
    sup = armed_supervisor(now)
    prev = reading(1, now)
    fault = sup.sample_fault(reading(2, now, **changes), prev)
    assert cause in fault
    assert sup.trip(fault)
    assert not sup.armed
    assert cause in sup.latched
    # Latched: a later, healthy sample does not clear it; only an explicit arm does.
    assert sup.sample_fault(reading(3, now), reading(2, now)) == ''
    assert sup.latched
    assert not sup.armed
    sup.command_valid(now)
    assert sup.arm_refusal(now, reading(3, now), reading(2, now), False) == ''
    sup.arm(now)
    assert sup.armed
    assert sup.latched == ''


def test_below_overspeed_is_no_fault() -> None:
    now = 10**12
    sup = armed_supervisor(now)
    assert sup.sample_fault(reading(2, now, theta=0.1 + 0.004), reading(1, now)) == ''


def test_tick_faults_watchdog_stale_link() -> None:
    now = 10**12
    sup = armed_supervisor(now)
    sup.board_confirmed = True
    assert sup.tick_fault(now + 19 * MS, reading(1, now + 19 * MS), False) == ''
    assert 'watchdog' in sup.tick_fault(now + 21 * MS, reading(1, now + 21 * MS), False)
    assert 'stale' in sup.tick_fault(now + 21 * MS, reading(1, now), False)
    assert 'link loss' in sup.tick_fault(now, reading(1, now), True)
    unconfirmed = armed_supervisor(now)
    unconfirmed.command_valid(now + 100 * MS)
    late = now + 101 * MS
    assert 'did not report ARMED' in unconfirmed.tick_fault(late, reading(1, late), False)


def test_board_disarming_itself_is_a_fault() -> None:
    now = 10**12
    sup = armed_supervisor(now)
    assert sup.sample_fault(reading(2, now, armed=False), reading(1, now)) == ''  # not yet
    assert sup.sample_fault(reading(3, now, armed=True), reading(2, now)) == ''
    assert 'disarmed by itself' in sup.sample_fault(reading(4, now, armed=False), reading(3, now))


def test_commands_are_judged_by_age_against_the_sample_they_answer() -> None:
    age = round(1.5 * T)
    newest = 100 * T
    assert command_verdict(newest, None, None, age, True) == CommandVerdict.EARLY
    assert command_verdict(newest, newest, None, age, True) == CommandVerdict.VALID
    assert command_verdict(newest - T, newest, None, age, True) == CommandVerdict.VALID
    assert command_verdict(newest - 2 * T, newest, None, age, True) == CommandVerdict.OLD
    assert command_verdict(newest + T, newest, None, age, True) == CommandVerdict.FUTURE
    assert command_verdict(newest, newest, newest, age, True) == CommandVerdict.STALE  # duplicate
    assert command_verdict(newest - T, newest, newest, age, True) == CommandVerdict.STALE
    assert command_verdict(newest - T // 2, newest, None, age, False) == CommandVerdict.OFF_GRID
    # a burst of 10 000 old commands: every one rejected
    verdicts = {command_verdict(k * T, newest, None, age, True) for k in range(-9900, 98)}
    assert verdicts == {CommandVerdict.OLD}


def test_period_mean_is_the_time_average() -> None:
    assert period_mean(1.0, 3.0, 0.25) == pytest.approx(1.0 * 0.25 + 3.0 * 0.75)
    assert period_mean(1.0, 3.0, 0.0) == 3.0  # switched at the period's start: exactly after
    assert period_mean(1.0, 3.0, 1.0) == 1.0


def test_limits_reject_crossed_ends() -> None:
    with pytest.raises(ParameterError, match='theta_max'):
        SafetyLimits(theta_min=1.0, theta_max=0.5)
    with pytest.raises(ParameterError, match='pressure_max'):
        SafetyLimits(pressure_min=1.0e6, pressure_max=1.0e5)


def test_stuck_encoder_trips_after_its_time_only_while_driven() -> None:
    """Row 18: armed, |applied| >= stuck_encoder_volts (1 V here) and theta exactly constant for
    stuck_encoder_time (50 ms = 50 samples) -> fault; below 1 V, or moving, never."""
    now = 10**12
    driven = AppliedReport(1.2, 1.2, 0, 3, 0, True, False)
    idle = AppliedReport(0.5, 0.5, 0, 3, 0, True, False)

    def run(applied: AppliedReport, thetas: list[float]) -> int | None:
        sup = armed_supervisor(now)
        prev = None
        for k, theta in enumerate(thetas):
            r = reading(k, now, theta=theta, applied=applied, armed=True)
            if sup.sample_fault(r, prev).startswith('stuck encoder'):
                return k
            prev = r
        return None

    assert run(driven, [0.1] * 100) == 50  # constant from sample 0: 50 ms later
    assert run(idle, [0.1] * 100) is None  # below 1 V it may stand still
    moving = [0.1 + 1e-4 * (k // 10) for k in range(200)]  # a count every 10 samples
    assert run(driven, moving) is None
    # it moved until sample 30, then froze from sample 31: the time counts from the freeze
    assert run(driven, [0.1 + 1e-4 * k for k in range(31)] + [0.1 + 1e-4 * 31] * 100) == 31 + 50
    sup = SafetySupervisor(LIMITS, 1e-3)  # disarmed: not a fault (nothing is driven)
    r = reading(60, now, theta=0.1, applied=driven)
    assert sup.sample_fault(r, reading(0, now, theta=0.1, applied=driven)) == ''
