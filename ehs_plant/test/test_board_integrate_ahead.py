# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The emulated board integrates a period ahead, when a command has switched the valve, so
that its frame leaves at the sample instant: the plant it then reports is exactly the one
it integrates at the instant itself, and an input that comes after the integration ahead
is not lost (the period is integrated again with it)."""

from __future__ import annotations

import socket
from collections.abc import Iterator
from pathlib import Path

import pytest
from board_harness import write_board_yaml

from ehs_hardware.board.calibration import load_calibration
from ehs_hardware.board.settings import load_board_settings
from ehs_plant.emulator.board import EmulatedBoard, Plant
from ehs_plant.emulator.board_state import DacEvent
from ehs_plant.emulator.faults import FaultPlan
from ehs_plant.simulator import PlantSimulator
from ehs_runtime.config import load_model

START = (0.1, 0.5, 2.0e3)  # x1 [rad], x2 [rad/s], x3 [rad/s²]: moving, loaded
PERIOD_US = 1000


@pytest.fixture
def boards(tmp_path: Path) -> Iterator[tuple[EmulatedBoard, EmulatedBoard]]:
    """Two boards with the same plant in the same state."""
    path = write_board_yaml(tmp_path / 'board.yaml')
    made, socks = [], []
    for _ in range(2):
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(('127.0.0.1', 0))
        socks.append(sock)
        sim = PlantSimulator(load_model())
        sim.reset(START)
        plant = Plant(sim=sim, null_offset=0.0)
        settings, cal = load_board_settings(path), load_calibration(path)
        made.append(EmulatedBoard(sock, settings, cal, plant, PERIOD_US * 1000, FaultPlan()))
    yield made[0], made[1]
    for sock in socks:
        sock.close()


def _command(board: EmulatedBoard, at_us: int, volts: float) -> None:
    code, _clamped = board.cal.valve.to_dac(volts)
    board.state.events.append(DacEvent(time_us=at_us, dac=code, amp_enabled=True))


def test_a_period_integrated_ahead_is_the_period_integrated_at_the_instant(boards):
    ahead, direct = boards
    for board in boards:
        _command(board, 420, 2.5)  # the command of the sample at 0 switched the valve
    ahead.periods.integrate_ahead(ahead.state, 0, PERIOD_US, 0.0)
    assert ahead.plant.sim.x == START, 'integrating ahead leaves the plant where it was'
    u_ahead = ahead.periods.integrate(ahead.state, 0, PERIOD_US, 0.0)
    u_direct = direct.periods.integrate(direct.state, 0, PERIOD_US, 0.0)
    assert ahead.counts['integrated_ahead'] == 1
    assert ahead.plant.sim.x == direct.plant.sim.x != START  # bit for bit
    assert ahead.plant.sim.t == direct.plant.sim.t
    assert u_ahead == u_direct
    assert ahead.state.events == direct.state.events == []


def test_an_input_after_the_integration_ahead_is_integrated_with_it(boards):
    ahead, direct = boards
    for board in boards:
        _command(board, 420, 2.5)
    ahead.periods.integrate_ahead(ahead.state, 0, PERIOD_US, 0.0)
    for board in boards:
        _command(board, 760, -1.0)  # a second command in the same period
        _command(board, 1300, 4.0)  # and one after it: the next period's
    ahead.periods.integrate(ahead.state, 0, PERIOD_US, 0.0)
    direct.periods.integrate(direct.state, 0, PERIOD_US, 0.0)
    assert ahead.counts['integrated_ahead'] == 0, 'the period was integrated again'
    assert ahead.plant.sim.x == direct.plant.sim.x
    assert [e.time_us for e in ahead.state.events] == [1300]
