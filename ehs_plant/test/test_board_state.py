# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The board's firmware rules (docs/hardware.md §1.8), step by step on a virtual clock."""

from __future__ import annotations

import pytest

from ehs_hardware.board.protocol import CommandFrame, Fault, Status
from ehs_hardware.board.settings import DacUpdate
from ehs_plant.emulator.board_state import BoardState

BOOT = 7
ZERO = 100


def board(rule: DacUpdate = DacUpdate.IMMEDIATE, age: int = 2) -> BoardState:
    return BoardState(
        zero_code=ZERO,
        dac_min=-1000,
        dac_max=1000,
        watchdog_us=5000,
        max_command_age=age,
        dac_update=rule,
        boot_id=BOOT,
    )


def cmd(seq: int, answers: int, dac: int = 0, arm: bool = True, boot: int = BOOT) -> CommandFrame:
    return CommandFrame(boot, seq, answers, dac, arm)


def test_boot_state_is_safe_and_needs_a_disarmed_command_before_arming() -> None:
    b = board()
    b.tick(0, estop=False)
    f = b.frame(0, 0, 0, 0)
    assert f.faults == Fault.BOOT
    assert f.status == Status.WATCHDOG
    assert f.dac_applied == ZERO
    assert b.on_command(cmd(1, 0, 500), 100) == 'arm_refused'  # BOOT still latched
    assert not b.amp
    assert b.on_command(cmd(2, 0, 0, arm=False), 200) == 'accepted'
    assert b.faults == Fault(0)
    assert b.on_command(cmd(3, 0, 500), 300) == 'accepted'
    assert (b.amp, b.dac, b.applied_seq, b.switch_us) == (True, 500, 3, 300)


def armed(rule: DacUpdate = DacUpdate.IMMEDIATE, age: int = 2) -> BoardState:
    b = board(rule, age)
    b.tick(0, estop=False)
    b.on_command(cmd(1, 0, arm=False), 10)
    return b


def test_acceptance_rules() -> None:
    b = armed()
    for t in (1000, 2000, 3000):
        b.tick(t, estop=False)  # samples 1, 2, 3
    assert b.on_command(cmd(2, 0, boot=BOOT + 1), 3100) == 'wrong_boot'
    assert b.on_command(cmd(2, 4), 3100) == 'future_answer'
    assert b.on_command(cmd(2, 0), 3100) == 'old_answer'  # 3 samples old, limit 2
    assert b.on_command(cmd(1, 3), 3100) == 'duplicate'  # sequence not newer than 1
    assert b.on_command(cmd(2, 1, 50), 3100) == 'accepted'  # 2 samples old: still valid
    assert b.on_command(CommandFrame(0, 0, 0, 0, False), 3200) == 'hello'
    assert (b.accepted, b.rejected) == (2, 4)
    assert b.dac == 50


def test_a_disarm_is_accepted_whatever_sample_it_answers() -> None:
    """Found by the silent-board test: the driver's disarm at a fault answered the last frame
    it had, which a board silent for longer than max_command_age samples refused, so the
    valve held its command until the board's watchdog."""
    b = armed()
    b.tick(1000, estop=False)
    assert b.on_command(cmd(2, 1, 300), 1100) == 'accepted'
    assert (b.amp, b.dac) == (True, 300)
    for t in range(2000, 6000, 1000):
        b.tick(t, estop=False)  # samples 2 .. 5, none seen by the driver (watchdog 5 ms)
    assert b.on_command(cmd(3, 1, 400), 5100) == 'old_answer'  # a drive command: refused
    assert b.dac == 300
    assert b.on_command(cmd(4, 1, 0, arm=False), 5200) == 'accepted'  # four samples old
    assert (b.amp, b.armed, b.dac, b.switch_us) == (False, False, ZERO, 5200)
    assert b.on_command(cmd(4, 5, 0, arm=False), 5300) == 'duplicate'  # sequence still
    assert b.on_command(cmd(5, 6, 0, arm=False), 5400) == 'accepted'  # a future sample


def test_acceptance_across_the_sequence_wrap() -> None:
    b = armed()
    b.seq = (1 << 32) - 1  # the board's last sample
    b.last_cmd_seq = (1 << 32) - 2
    b.tick(1000, estop=False)  # sample 0 after the wrap
    assert b.seq == 0
    assert b.on_command(cmd((1 << 32) - 1, (1 << 32) - 1, 20), 1100) == 'accepted'
    assert b.on_command(cmd(0, 0, 30), 1200) == 'accepted'  # command sequence wraps too
    assert b.on_command(cmd((1 << 32) - 1, 0, 40), 1300) == 'duplicate'
    assert b.dac == 30


def test_dac_range_clamp_is_reported() -> None:
    b = armed()
    b.on_command(cmd(2, 0, 5000), 100)
    assert (b.dac, b.clamped) == (1000, True)
    assert Status.DAC_CLAMPED in b.frame(0, 0, 0, 0).status


def test_next_tick_applies_at_the_next_sample_instant() -> None:
    b = armed(DacUpdate.NEXT_TICK)
    b.on_command(cmd(2, 0, 300), 400)
    assert (b.amp, b.dac) == (False, ZERO)  # nothing yet
    b.tick(1000, estop=False)
    assert (b.amp, b.dac, b.applied_seq, b.switch_us) == (True, 300, 2, 1000)
    f = b.frame(1000, 0, 0, 0)
    assert f.switch_time_us == f.board_time_us
    assert Status.NEXT_TICK in f.status


def test_watchdog_latches_only_while_armed_and_then_needs_a_disarm() -> None:
    b = armed()
    b.tick(6000, estop=False)  # disarmed: expired, but nothing to trip
    assert Status.WATCHDOG in b.status(6000)
    assert b.faults == Fault(0)
    b.on_command(cmd(2, 1, 200), 6100)
    b.tick(11_000, estop=False)  # 4.9 ms after the command: still fine
    assert b.amp
    b.tick(11_200, estop=False)  # 5.1 ms: trips
    assert (b.amp, b.dac, b.faults) == (False, ZERO, Fault.WATCHDOG)
    assert b.watchdog_trips == [(11_200, 6100)]
    assert b.on_command(cmd(3, 3, 200), 11_300) == 'arm_refused'
    b.on_command(cmd(4, 3, arm=False), 11_400)
    assert b.on_command(cmd(5, 3, 200), 11_500) == 'accepted'
    assert b.amp


def test_estop_latch_survives_disarms_until_released() -> None:
    b = armed()
    b.on_command(cmd(2, 0, 200), 100)
    b.tick(1000, estop=True)
    assert (b.amp, b.dac, b.faults) == (False, ZERO, Fault.ESTOP)
    b.on_command(cmd(3, 1, arm=False), 1100)
    assert b.faults == Fault.ESTOP  # still pressed: the latch stays
    b.tick(2000, estop=False)
    b.on_command(cmd(4, 2, arm=False), 2100)
    assert b.faults == Fault(0)


@pytest.mark.parametrize('rule', list(DacUpdate))
def test_disarm_acts_at_once_and_reports_the_board_value(rule: DacUpdate) -> None:
    b = armed(rule)
    b.on_command(cmd(2, 0, 200), 100)
    b.tick(1000, estop=False)
    b.on_command(cmd(3, 1, 200, arm=False), 1500)
    f = b.frame(1500, 0, 0, 0)
    assert (f.dac_applied, f.applied_seq, f.switch_time_us) == (ZERO, 0, 1500)
    assert Status.DAC_FROM_COMMAND not in f.status
    assert Status.AMP_ENABLED not in f.status
