# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The two actuator backends.

SimulatedBackend against PlantSimulator driven directly in this test (the input timeline of
each dac_update rule written out by hand); BoardBackend against the emulated board as a real
process over UDP, with the non-identity calibration of board_harness, its numbers worked by
hand (θ = −1e-4·(counts − 5000), P_a = 400·adc − 2e5, P_b = 300·adc + 1e5,
dac = floor(100 − 3000·(u + null) + 0.5)).
"""

from __future__ import annotations

import copy
import math
import time
from pathlib import Path

import pytest
from board_harness import CALIBRATION, Emulator, emulator, write_board_yaml

from ehs_hardware.board.calibration import load_calibration
from ehs_hardware.board.protocol import Status
from ehs_hardware.board.settings import BoardSettings, DacUpdate, load_board_settings
from ehs_hardware.board_backend import BoardBackend
from ehs_plant.sim_backend import SimulatedBackend
from ehs_plant.simulator import Disturbance, PlantSimulator
from ehs_runtime.config import load_model
from ehs_runtime.errors import ParameterError

T = 1.0e-3
DIST = Disturbance(True, 500.0, math.pi / 2, 5.0e5, math.pi / 2)


def plant() -> PlantSimulator:
    return PlantSimulator(load_model(), DIST)


def commands(n: int) -> list[float]:
    return [2.0 * math.sin(0.05 * k) for k in range(n)]


def run_backend(backend: SimulatedBackend, us: list[float]) -> list[float]:
    thetas = []
    for u in us:
        reading = backend.read(0.0)
        assert reading is not None
        thetas.append(reading.theta)
        backend.write(u, arm=True, answers=reading)
    return thetas


def test_immediate_without_latency_is_the_lockstep_plant_bit_for_bit() -> None:
    us = commands(300)
    direct = plant()
    expected = []
    for u in us:
        expected.append(direct.measure().theta)
        direct.step(u, T)
    assert run_backend(SimulatedBackend(plant(), T), us) == expected


def test_next_tick_applies_each_command_one_sample_later() -> None:
    us = commands(300)
    direct = plant()
    expected = []
    for u in [0.0, *us[:-1]]:  # the command answering sample k holds over [t_k+1, t_k+2]
        expected.append(direct.measure().theta)
        direct.step(u, T)
    backend = SimulatedBackend(plant(), T, DacUpdate.NEXT_TICK)
    assert run_backend(backend, us) == expected


def test_latency_switches_inside_the_period_and_is_reported() -> None:
    us = commands(50)
    delta = 0.25e-3
    direct = plant()
    expected, held = [], 0.0
    for u in us:
        expected.append(direct.measure().theta)
        direct.step(held, delta)
        direct.step(u, T - delta)
        held = u
    backend = SimulatedBackend(plant(), T, DacUpdate.IMMEDIATE, latency=delta)
    assert run_backend(backend, us) == expected
    reading = backend.read(0.0)
    assert reading is not None
    assert reading.applied.command_seq == 50
    assert reading.applied.switch_time_ns == 49 * 1_000_000 + 250_000
    assert reading.applied.u == us[-1]


def test_simulated_backend_rejects_nan_and_stale_answers() -> None:
    backend = SimulatedBackend(plant(), T, valve_limit=10.0)
    r0 = backend.read(0.0)
    assert r0 is not None
    report = backend.write(math.nan, arm=True, answers=r0)
    assert report.rejected
    assert not report.arm
    r1 = backend.read(0.0)
    assert r1 is not None
    assert r1.applied.u == 0.0
    assert r1.applied.command_seq is None  # the actuator's own safe value
    assert backend.write(1.0, arm=True, answers=r0).rejected  # answers an old sample
    assert backend.write(25.0, arm=True, answers=r1).u == 10.0  # saturated
    assert backend.health().values['rejected_commands'] == 1
    assert backend.health().values['stale_commands'] == 1


def test_board_backend_requires_a_finite_valve_limit() -> None:
    cal = load_calibration()
    settings = load_board_settings()
    for bad in (math.inf, math.nan, 0.0, -1.0):
        with pytest.raises(ParameterError, match='valve_limit'):
            BoardBackend(settings, cal, valve_limit=bad, period=T, key=None)


def _backend(yaml_path: Path, emu: Emulator, valve_limit: float = 5.0) -> BoardBackend:
    settings = BoardSettings(host='127.0.0.1', port=emu.port, dac_update=DacUpdate.IMMEDIATE)
    cal = load_calibration(yaml_path)
    return BoardBackend(settings, cal, valve_limit=valve_limit, period=T, key=emu.key)


def _read(backend: BoardBackend, timeout: float = 2.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        r = backend.read(0.05)
        if r is not None:
            return r
    raise AssertionError('no sample from the board')


def _stream(backend: BoardBackend, u: float, arm: bool, seconds: float):
    end = time.monotonic() + seconds
    r = _read(backend)
    while time.monotonic() < end:
        backend.write(u, arm=arm, answers=r)
        r = _read(backend)
    return r


def test_board_backend_reads_si_and_reports_what_was_applied(tmp_path: Path) -> None:
    cfg = write_board_yaml(tmp_path / 'board.yaml')
    args = ['--config', str(cfg), '--theta0', '0.3', '--no-disturbance', '--duration', '20']
    with emulator(args, tmp_path) as emu:
        backend = _backend(cfg, emu, valve_limit=0.5)
        backend.open()
        r = _read(backend)
        assert r.theta == pytest.approx(0.3, abs=1e-12)  # -1e-4 * (2000 - 5000)
        assert r.p_a == 5.0e6  # 400 * 13000 - 2e5
        assert r.p_b == 4_999_900.0  # 300 * 16333 + 1e5
        assert 'BOOT' in r.faults
        assert not r.applied.amplifier_enabled
        r = _stream(backend, 0.0, False, 0.05)  # standby clears the power-up latch
        assert r.faults == ()
        r = _stream(backend, 2.0, True, 0.15)  # saturated at valve_limit 0.5 V
        assert r.applied.amplifier_enabled
        assert r.applied.dac == -1400  # floor(100 - 3000 * 0.5 + 0.5)
        assert r.applied.u == 0.5
        assert r.applied.command_seq is not None
        assert r.theta > 0.3  # positive command turns positive in SI, through direction -1
        report = backend.write(math.nan, arm=True, answers=r)
        assert report.rejected
        end = time.monotonic() + 2.0
        while r.applied.amplifier_enabled and time.monotonic() < end:
            r = _read(backend)  # frames sampled before the board got the NaN's replacement
        assert not r.applied.amplifier_enabled  # the NaN went out as a disarmed 0 V command
        assert r.faults == ()  # a disarm, not the board watchdog (which would latch)
        assert r.applied.dac == 100
        assert r.applied.command_seq is None
        r = _stream(backend, 0.2, True, 0.05)
        assert r.applied.amplifier_enabled
        h = backend.health()
        assert h.values['rejected_commands'] == 1
        assert h.values['valve_saturations'] >= 1
        backend.close()
        # close() released the board: a second driver claims it at once, well within the
        # board watchdog (300 ms), and finds the valve safe
        with emu.link() as probe:
            assert probe.claim(2.0)
            f = probe.poll(2.0)
            assert f is not None
            assert Status.AMP_ENABLED not in f.status  # close() left the valve safe
            assert f.dac_applied == 100
    assert emu.summary()['releases'] == 1
    assert emu.summary()['claims_refused'] == 0


@pytest.mark.parametrize(('driver_null', 'moves'), [(0.5, False), (0.0, True)])
def test_the_valve_null_offset_must_be_calibrated(
    tmp_path: Path, driver_null: float, moves: bool
) -> None:
    """0 V is not 'stopped': the emulated valve is centred at 0.5 V, so it creeps while the
    amplifier is off. Armed with u = 0, a driver that knows the null puts exactly 0.5 V on
    the valve (code -1400, which the board turns back into exactly 0.5 V) and the actuator
    comes to rest; one that ignores it keeps -0.5 V on the valve, about 0.23 rad/s
    (kt·sqrt(Ps/2)·0.5/Dm), i.e. ~230 counts in 0.1 s."""
    board_cfg = write_board_yaml(tmp_path / 'board.yaml')
    cal = copy.deepcopy(CALIBRATION)
    cal['valve']['null_offset'] = driver_null
    driver_cfg = write_board_yaml(tmp_path / 'driver.yaml', cal)
    args = ['--config', str(board_cfg), '--null-offset', '0.5', '--no-disturbance']
    with emulator([*args, '--duration', '20'], tmp_path) as emu:
        backend = _backend(driver_cfg, emu)
        backend.open()
        _stream(backend, 0.0, False, 0.05)
        _stream(backend, 0.0, True, 0.1)
        mid = _stream(backend, 0.0, True, 0.1)
        end = _stream(backend, 0.0, True, 0.1)
        backend.close()
    assert mid.applied.amplifier_enabled
    assert end.applied.amplifier_enabled
    assert end.applied.dac == (-1400 if driver_null else 100)
    moved = abs(end.theta - mid.theta)
    if moves:
        assert end.theta < mid.theta
        assert moved > 50e-4  # > 50 counts
    else:
        assert moved <= 2e-4  # at rest within two counts


def test_paced_simulated_backend_runs_on_the_wall_clock() -> None:
    """``paced``: sample k is due at t0 + k·P; a late read skips samples (counted as
    overruns, never replayed); an immediate command switches at its arrival inside the
    period; a command may answer one of the last max_command_age + 1 samples. P = 50 ms,
    so that a loaded machine's scheduling delays stay well inside a period."""
    P, P_NS = 0.05, 50_000_000
    backend = SimulatedBackend(
        plant(), P, DacUpdate.IMMEDIATE, valve_limit=10.0, paced=True, max_command_age=2
    )
    backend.open()
    r0 = backend.read(0.0)
    assert r0 is not None
    assert r0.seq == 0
    early = backend.read(0.0)
    if time.monotonic_ns() - r0.received_ns < P_NS // 2:  # not descheduled meanwhile
        assert early is None  # sample 1 is not due yet
    r1 = early or backend.read(1.0)
    assert r1 is not None
    assert r1.seq == 1
    time.sleep(0.02)
    report = backend.write(1.0, arm=True, answers=r1)
    assert not report.rejected
    r2 = backend.read(1.0)
    assert r2 is not None
    assert r2.seq >= 2
    # switched on arrival: at least 20 ms into the period of sample 1, before its end
    assert P_NS + 20_000_000 <= r2.applied.switch_time_ns < 2 * P_NS
    assert r2.applied.u == 1.0
    assert r2.applied.command_seq == report.seq
    time.sleep(6 * P)  # late: samples r2.seq + 1 .. r2.seq + 6 were due meanwhile
    r3 = backend.read(1.0)
    assert r3 is not None
    assert r3.seq >= r2.seq + 6
    assert backend.overruns >= 5
    assert backend.health().values['overruns'] == backend.overruns
    assert backend.write(0.5, arm=True, answers=r2).rejected  # too old now
    assert not backend.write(0.5, arm=True, answers=r3).rejected
    truth = backend.truth_of(r3.seq)
    assert truth is not None
    assert truth.x1 == pytest.approx(r3.theta, abs=1e-12)
