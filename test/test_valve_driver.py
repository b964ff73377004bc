# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""What only the hardware actuator has, as real processes (valve_driver_node +
ehs_board_emulator over real UDP on 127.0.0.1, protocol version 2 under the test's rig key,
real DDS, own domain): the mandatory valve_limit, the board's injected faults (E-stop,
silent board, reboot, stuck encoder), the dry run, the insecure version 1. The contract
both actuators share is test_actuator_contract.py (calibration and lost command frames
included); the board's ownership is test_board_ownership.py."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from actuator_harness import (
    DAC_STEP,
    DRIVER,
    T_NS,
    Controller,
    board_yaml,
    start_driver,
    start_emulator,
)
from diagnostic_msgs.msg import DiagnosticStatus
from ros_harness import node_command

from ehs_hardware.board.protocol import Status

pytestmark = pytest.mark.ros


def test_refuses_to_start_without_a_finite_valve_limit(launch) -> None:
    proc = launch(node_command(DRIVER, '-p', 'board:=udp://127.0.0.1:9'), name='driver')
    assert proc.wait(30.0) == 2
    lines = [line for line in proc.output.splitlines() if line.strip()]
    assert len(lines) == 1
    assert 'valve_limit' in lines[0]
    assert 'finite' in lines[0]


def test_injected_board_faults_latch_under_next_tick(launch, make_node, tmp_path: Path) -> None:
    """E-stop, a silent board and a board reboot each disarm and latch; next_tick switches
    only on the sample grid."""
    config = board_yaml(tmp_path, dac_update='next_tick')
    faults = ['--estop-at', '9', '--estop-for', '1', '--silent-at', '13', '--silent-for', '1.5']
    emu, port, _record = start_emulator(launch, tmp_path, config, *faults, '--reboot-at', '18')
    start_driver(launch, port, config, 'max_sensor_age:=0.5')
    c = Controller(make_node('controller_stub'), 'valve_driver')
    c.wait(lambda: len(c.encoder) > 50 and bool(c.status), 30.0, 'driver samples')
    assert c.values()['dac_update'] == 'next_tick'
    c.u = 0.3
    c.spin(0.3)
    seen: set[str] = set()
    causes = ('E-stop', 'link loss', 'board reboot')
    armed = c.arm_until(10.0)
    assert armed.success, armed.message
    while set(causes) - seen:
        # a fault latches whether armed or not, so each shows up whatever the timing (the
        # whole status history counts: under load a fault may come during a re-arm)
        left = set(causes) - seen

        def latched(left=left) -> list:
            return [
                s
                for _, s in c.status
                if s.level == DiagnosticStatus.ERROR and any(cause in s.message for cause in left)
            ]

        c.wait(lambda: bool(latched()), 25.0, f'a latched fault among {sorted(left)}')
        for error in latched():
            assert 'latched' in error.message
            seen |= {cause for cause in causes if cause in error.message}
        c.settle_at('servo_valve', 0.0)  # disarmed: 0 V, amplifier off
        if set(causes) - seen:
            armed = c.arm_until(10.0)  # the cause has cleared: an explicit re-arm
            assert armed.success, armed.message
    on = [v for _, v in c.applied if v['servo_valve/after'] != 0.0]
    assert any(abs(v['servo_valve/after'] - 0.3) <= DAC_STEP for v in on)
    # next_tick: a command switches the valve at a sample instant, never inside a period;
    # only the safe state (a disarm, on arrival) may switch inside one
    inside = [v for _, v in c.applied if not math.isnan(v['servo_valve/switch_offset'])]
    assert all(v['servo_valve/after'] == 0.0 for v in inside), inside[:3]
    on_grid = [v for _, v in c.applied if math.isnan(v['servo_valve/switch_offset'])]
    assert all(v['servo_valve'] == v['servo_valve/after'] for v in on_grid)
    assert emu.stop() == 0


def test_dry_run_prints_si_readings_and_never_arms(launch, make_node, tmp_path: Path) -> None:
    config = board_yaml(tmp_path)
    emu, port, record_path = start_emulator(launch, tmp_path, config)
    driver = start_driver(launch, port, config, 'dry_run:=true')
    line = driver.wait_for_line(r'dry run: seq \d+ .*theta .* rad p_a .* Pa', timeout=30.0)
    assert 'calibration' in line.string
    assert 'frames' in line.string  # link quality
    c = Controller(make_node('controller_stub'), 'valve_driver')
    c.u = 0.5
    c.wait(lambda: len(c.encoder) > 50, 30.0, 'driver samples')
    refused = c.arm()
    assert not refused.success
    assert 'dry run' in refused.message
    c.spin(0.3)
    assert driver.stop() == 0
    assert emu.stop() == 0
    with np.load(record_path) as data:
        assert not (data['status'].astype(np.int64) & int(Status.AMP_ENABLED)).any()


def test_stuck_encoder_is_a_latched_fault(launch, make_node, tmp_path: Path) -> None:
    """The encoder freezes (the emulator's encoder_stuck fault) while the valve is driven at
    1.5 V: after stuck_encoder_time (default 0.05 s, here at >= 1 V: the default 5 V is above
    what holding a load needs) the driver faults, latched, 0 V."""
    config = board_yaml(tmp_path, dac_update='immediate')
    emu, port, _record = start_emulator(
        launch, tmp_path, config, '--encoder-stuck-at', '6', '--encoder-stuck-for', '1000'
    )
    start_driver(launch, port, config, 'stuck_encoder_volts:=1.0')
    c = Controller(make_node('controller_stub'), 'valve_driver')
    c.wait(lambda: len(c.encoder) > 50 and bool(c.status), 30.0, 'driver samples')
    c.u = 1.5
    c.spin(0.3)
    assert c.arm_until(10.0).success
    error = c.wait_status(
        lambda s: s.level == DiagnosticStatus.ERROR and 'stuck encoder' in s.message,
        30.0,
        'a stuck-encoder fault',
    )
    assert 'latched' in error.message
    c.settle_at('servo_valve', 0.0)  # disarmed: 0 V, amplifier off
    # Detection time on the sample clock: from the sample where the encoder was constant and
    # the valve driven at >= 1 V, to the period whose valve went to 0 V.
    theta = dict((t, th) for t, th, _ in c.encoder)
    applied = dict(c.applied)
    driven = sorted(t for t, v in applied.items() if v['servo_valve/after'] >= 1.5 - DAC_STEP)
    off = min(t for t, v in applied.items() if t > driven[0] and v['servo_valve/after'] == 0.0)
    # the driven stretch that ended at `off`, and the encoder's constant run before `off`
    start_driven = off
    while start_driven - T_NS in applied and start_driven - T_NS in driven:
        start_driven -= T_NS
    seen = sorted(t for t in theta if t <= off)
    frozen = theta[seen[-1]]
    start_still = seen[-1]
    for t in reversed(seen):
        if theta[t] != frozen:
            break
        start_still = t
    start = max(start_driven, start_still)
    detection = (off - start) / 1e9
    print(f'stuck encoder (0.05 s at >= 1 V) detected {detection:.3f} s of sample time after')
    assert 0.05 - 2 * T_NS / 1e9 <= detection <= 0.05 + 0.1  # ~stuck_encoder_time, a few T
    assert emu.stop() == 0


def test_insecure_drives_a_version_1_board_and_both_warn(launch, tmp_path: Path) -> None:
    config = board_yaml(tmp_path)
    emu, port, _record = start_emulator(launch, tmp_path, config, '--insecure')
    driver = start_driver(launch, port, config, 'insecure:=true', 'dry_run:=true')
    driver.wait_for_line(r'dry run: seq \d+ .*theta', timeout=30.0)
    assert 'insecure: true: protocol version 1, nothing authenticated' in driver.output
    assert driver.stop() == 0
    assert emu.stop() == 0
    assert 'warning: --insecure: protocol version 1' in emu.output
