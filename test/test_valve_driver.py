# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""valve_driver_node + ehs_board_emulator as real processes (real UDP on 127.0.0.1, real DDS,
own domain): the contract and the rig safety of docs/hardware.md §5."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from ros_harness import node_command, spin_until
from sensor_msgs.msg import FluidPressure, JointState
from std_srvs.srv import SetBool

from ehs_plant.board.protocol import Fault, Status
from ehs_plant.config import load_model
from ehs_plant.runtime import contract
from ehs_plant.runtime.node_runtime import Spinner

pytestmark = pytest.mark.ros

T_NS = 1_000_000
DRIVER = 'ehs_plant.valve_driver_node'
# Non-identity calibration (offsets, direction -1, unequal gains, inverted DAC with an offset):
# a driver that ignores any of it publishes wrong SI values.
CALIBRATION = {
    'encoder': {'resolution': 2.0e-4, 'zero_count': -1234, 'direction': -1},
    'pressure_a': {'gain': 410.0, 'offset': -3.0e5},
    'pressure_b': {'gain': 290.0, 'offset': 2.0e5},
    'valve': {
        'dac_per_volt': -3100.0,
        'dac_offset': 57.0,
        'dac_min': -32768,
        'dac_max': 32767,
        'volt_min': -10.0,
        'volt_max': 10.0,
        'null_offset': 0.0,
    },
}
DAC_STEP = 1.0 / 3100.0  # [V]
VALVE_LIMIT = 2.0


def board_yaml(tmp_path: Path, **board: object) -> Path:
    path = tmp_path / 'board.yaml'
    # a 2 s board watchdog (above the driver's 1 s) and 500 samples of command age: the
    # loaded test machine deschedules processes for tens of ms; the tests judge the rules
    settings = {'host': '127.0.0.1', 'port': 0, 'watchdog_ms': 2000.0, 'max_command_age': 500}
    path.write_text(yaml.safe_dump({'board': {**settings, **board}, 'calibration': CALIBRATION}))
    return path


def expected_code(u: float) -> int:
    v = CALIBRATION['valve']
    return math.floor(v['dac_offset'] + v['dac_per_volt'] * (u + v['null_offset']) + 0.5)


class Controller:
    """A stand-in controller: answers each encoder sample with ``u`` (when streaming)."""

    def __init__(self, node) -> None:
        self.node = node
        self.u: float | None = None
        self.nan_next = 0  # answer this many samples with NaN
        self.encoder: list[tuple[int, float, float]] = []  # (stamp, theta, receive time)
        self.pressure: dict[str, dict[int, float]] = {'a': {}, 'b': {}}
        self.applied: list[tuple[int, dict[str, float]]] = []
        self.status: list[tuple[float, object]] = []
        self.sent: list[tuple[int, float, float]] = []  # (stamp, u, publish time)
        qos = contract.LOOP_QOS
        self.pub = node.create_publisher(JointState, contract.TOPIC_VALVE_COMMAND, qos)
        self.subs = [
            node.create_subscription(JointState, contract.TOPIC_ENCODER, self._on_encoder, qos),
            node.create_subscription(
                FluidPressure, contract.TOPIC_PRESSURE_A, self._pressure('a'), qos
            ),
            node.create_subscription(
                FluidPressure, contract.TOPIC_PRESSURE_B, self._pressure('b'), qos
            ),
            node.create_subscription(
                JointState, contract.TOPIC_VALVE_APPLIED, self._on_applied, qos
            ),
            node.create_subscription(
                DiagnosticArray, contract.TOPIC_DIAGNOSTICS, self._on_diag, 10
            ),
        ]
        self.arm_client = node.create_client(SetBool, contract.SERVICE_VALVE_ARM)
        self.spinner = Spinner(node)

    def _pressure(self, which: str):
        def callback(msg: FluidPressure) -> None:
            self.pressure[which][contract.stamp_to_ns(msg.header.stamp)] = msg.fluid_pressure

        return callback

    def _on_encoder(self, msg: JointState) -> None:
        t = contract.stamp_to_ns(msg.header.stamp)
        self.encoder.append((t, msg.position[0], time.monotonic()))
        if self.u is not None:
            u = math.nan if self.nan_next else self.u
            self.nan_next = max(0, self.nan_next - 1)
            self.command(t, u)

    def command(self, t: int, u: float, names=(contract.VALVE_NAME,), effort=None) -> None:
        msg = JointState()
        contract.set_stamp(msg.header, t)
        msg.name = list(names)
        msg.effort = [u] if effort is None else list(effort)
        self.pub.publish(msg)
        self.sent.append((t, u, time.monotonic()))

    def _on_applied(self, msg: JointState) -> None:
        t = contract.stamp_to_ns(msg.header.stamp)
        self.applied.append((t, dict(zip(msg.name, msg.effort, strict=True))))

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for s in msg.status:
            if s.name.startswith('valve_driver'):
                self.status.append((time.monotonic(), s))

    def values(self) -> dict[str, str]:
        return {kv.key: kv.value for kv in self.status[-1][1].values}

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.spinner.spin_once(0.01)

    def wait(self, test, timeout: float, what: str) -> None:
        spin_until(self.spinner, test, timeout, what)

    def arm(self, on: bool = True) -> SetBool.Response:
        self.wait(self.arm_client.service_is_ready, 15.0, 'valve/arm')
        future = self.arm_client.call_async(SetBool.Request(data=on))
        self.wait(future.done, 10.0, 'the valve/arm response')
        return future.result()

    def settle_at(self, key: str, value: float, tol: float = 0.0, n: int = 30) -> None:
        """Wait until the last ``n`` valve/applied all have ``key`` within ``tol`` of
        ``value`` (the outcome, never a timing: a lagging client sees the backlog first)."""

        def settled() -> bool:
            last = self.applied[-n:]
            return len(last) == n and all(abs(v[key] - value) <= tol for _, v in last)

        try:
            self.wait(settled, 10.0, f'{key} to settle at {value}')
        except TimeoutError as exc:
            last = self.status[-1][1].message if self.status else 'no status'
            raise AssertionError(f'{exc}; driver status: {last}') from None

    def wait_status(self, test, timeout: float, what: str) -> object:
        seen = len(self.status)

        def found() -> bool:
            return any(test(s) for _, s in self.status[seen:])

        self.wait(found, timeout, what)
        return next(s for _, s in self.status[seen:] if test(s))


def start_emulator(launch, tmp_path: Path, config: Path, *extra: str):
    record = tmp_path / 'board_record.npz'
    cmd = [sys.executable, '-m', 'ehs_plant.board.emulator', '--port', '0', '--config']
    emu = launch(
        [*cmd, str(config), '--no-disturbance', '--record', str(record), *extra], name='emu'
    )
    match = emu.wait_for_line(r'listening on udp ([\d.]+):(\d+)', timeout=20.0)
    return emu, int(match.group(2)), record


def start_driver(launch, port: int, config: Path, *params: str):
    args = [f'board:=udp://127.0.0.1:{port}', f'board_config:={config}']
    args += [f'valve_limit:={VALVE_LIMIT}', 'watchdog_timeout:=1.0', 'max_sensor_age:=2.0']
    args += ['arm_confirm_timeout:=2.0', 'theta_min:=-100.0', 'theta_max:=100.0']
    args += ['velocity_max:=1000.0', *params]
    ros_args = [a for p in args for a in ('-p', p)]
    return launch(node_command(DRIVER, *ros_args), name='driver')


def test_refuses_to_start_without_a_finite_valve_limit(launch) -> None:
    proc = launch(node_command(DRIVER, '-p', 'board:=udp://127.0.0.1:9'), name='driver')
    assert proc.wait(30.0) == 2
    lines = [line for line in proc.output.splitlines() if line.strip()]
    assert len(lines) == 1
    assert 'valve_limit' in lines[0]
    assert 'finite' in lines[0]


def test_driver_contract_safety_and_calibration(launch, make_node, tmp_path: Path) -> None:
    config = board_yaml(tmp_path, dac_update='immediate')
    # 10 % of the command frames are lost on the way to the board
    emu, port, record_path = start_emulator(launch, tmp_path, config, '--drop-commands', '10')
    # A Python test client on a loaded 2-core machine lags its samples by more than 1.5 T at
    # times; the 1.5 T rule itself is tested rule by rule in test_actuator_safety.py.
    driver = start_driver(launch, port, config, 'max_command_age:=50.0')
    c = Controller(make_node('controller_stub'))
    c.wait(lambda: len(c.encoder) > 50 and bool(c.status), 30.0, 'driver samples')

    # -- stamps on the sample grid, consecutive ------------------------------------------
    stamps = [t for t, _, _ in c.encoder]
    assert all(t % T_NS == 0 for t in stamps)
    assert (np.diff(stamps) > 0).all()  # frames the driver skipped under load leave gaps

    # -- row 3: arming refused while the controller does not stream ------------------------
    refused = c.arm()
    assert not refused.success
    assert 'not streaming' in refused.message
    assert c.values()['armed'] == 'False'

    # -- armed with a streaming controller: the board applies exactly the command ---------
    c.u = 0.5
    c.spin(0.3)
    armed = arm_until(c, 10.0)
    assert armed.success, armed.message
    c.settle_at('servo_valve/after', 0.5, DAC_STEP, n=100)
    after_arm = c.applied[-300:]
    on = [(t, v) for t, v in after_arm if abs(v['servo_valve/after'] - 0.5) <= DAC_STEP]
    assert len(on) > 50, (driver.output[-3000:], c.status[-1][1].message)
    sent_stamps = {t for t, _, _ in c.sent}
    for _t, v in on:
        assert v['servo_valve/command_stamp'] in sent_stamps
        f = v['servo_valve/switch_offset'] / 1e-3
        if math.isnan(f):
            assert v['servo_valve'] == v['servo_valve/after']
        else:  # the board switched inside the period: the mean is the time average
            assert 0.0 < f < 1.0
            mean = v['servo_valve/before'] * f + v['servo_valve/after'] * (1.0 - f)
            assert v['servo_valve'] == pytest.approx(mean, abs=1e-12)

    # -- row 9: old, duplicate, future, empty, wrong-joint commands never reach the valve --
    newest = c.encoder[-1][0]
    for k in range(10_000):  # in chunks, answering the live samples in between
        c.command(stamps[0] + (k % 40) * T_NS, 1.9)
        if k % 10 == 0:
            c.spinner.spin_once(0.0005)
    c.command(newest, 1.9)  # a duplicate of an answered sample
    c.command(newest + 10 * T_NS, 1.9)  # future
    c.command(newest, 1.9, effort=())  # empty effort
    c.command(newest, 1.9, names=('hra_joint',))  # wrong joint name
    c.spin(0.5)
    # The flood may drown the live stream for longer than a watchdog (on this loaded
    # machine it did): then the rig went safe, which is the other allowed outcome. Either
    # way no old command reached the valve (checked below and in the board's record).
    if c.values()['armed'] != 'True':
        assert 'latched' in c.status[-1][1].message  # watchdog, link loss or board watchdog
        c.spin(0.3)
        assert arm_until(c, 10.0).success
    # -- saturation at valve_limit ----------------------------------------------------------
    c.u = 5.0
    c.spin(0.4)
    status = c.wait_status(lambda s: True, 5.0, 'a status')
    values = {kv.key: kv.value for kv in status.values}
    assert values['armed'] == 'True', status.message
    assert int(values['wrong_joint_commands']) >= 1
    assert int(values['empty_commands']) >= 1
    assert int(values['stale_commands']) + int(values['old_commands']) >= 1
    assert int(values['valve_saturations']) >= 1
    afters = [v['servo_valve/after'] for _, v in c.applied]
    assert not any(abs(a - 1.9) < 0.01 for a in afters)
    assert any(abs(a - VALVE_LIMIT) <= DAC_STEP for a in afters)
    assert max(afters) <= VALVE_LIMIT + DAC_STEP

    # -- row 7: a NaN command is a fault: disarmed, 0 V, ERROR latched ---------------------
    c.u = 0.5
    c.nan_next = 20  # one late NaN would be rejected as old; a valid one must trip
    error = c.wait_status(lambda s: s.level == DiagnosticStatus.ERROR, 15.0, 'ERROR after NaN')
    assert 'non-finite' in error.message
    c.settle_at('servo_valve', 0.0)  # amplifier off, null offset 0
    rearmed = arm_until(c, 10.0)  # the cause has cleared: explicit re-arm (a lagging test
    # client's commands are old, so it may take a few tries for it to be streaming again)
    assert rearmed.success, rearmed.message
    assert 'cleared latched fault' in rearmed.message
    c.settle_at('servo_valve/after', 0.5, DAC_STEP)

    # -- row 7: the driver's watchdog ------------------------------------------------------
    c.u = None
    error = c.wait_status(
        lambda s: s.level == DiagnosticStatus.ERROR and 'watchdog' in s.message,
        5.0,
        'watchdog ERROR',
    )
    trip_s = c.status[-1][0] - c.sent[-1][2]
    print(f'driver watchdog (1.0 s) tripped ~{trip_s:.3f} s after the last command was sent')
    c.settle_at('servo_valve', 0.0)
    assert 'not streaming' in c.arm().message  # latched and refused while the cause holds

    # -- row 13: armed, then Ctrl-C: the driver's safe state, not the board's watchdog ----
    c.u = 0.5
    c.spin(0.3)
    assert arm_until(c, 10.0).success
    c.spin(0.3)
    assert driver.stop() == 0  # SIGINT
    c.u = None
    time.sleep(0.2)
    assert emu.stop() == 0
    with np.load(record_path) as data:
        rec = {k: data[k] for k in data.files}
    status_bits = rec['status'].astype(np.int64)
    faults = rec['faults'].astype(np.int64)
    amp = (status_bits & int(Status.AMP_ENABLED)) != 0
    last_on = int(np.flatnonzero(amp)[-1])
    assert not amp[last_on + 1 :].any()
    assert rec['dac_applied'][-1] == CALIBRATION['valve']['dac_offset']  # the code of 0 V
    assert not (faults[last_on:] & int(Fault.WATCHDOG)).any()  # disarmed by the driver
    assert (rec['dac_applied'][amp] == expected_code(0.5)).sum() > 100
    assert expected_code(1.9) not in set(rec['dac_applied'][amp].astype(int))

    # -- calibration: the published SI values are the board's codes through board.yaml ----
    enc = CALIBRATION['encoder']
    theta = rec['theta']  # the emulator's true angle, one row per sample (row = seq)
    assert (rec['seq'] == np.arange(len(theta))).all()
    ks = np.array([t // T_NS for t, _, _ in c.encoder])
    published = np.array([th for _, th, _ in c.encoder])
    use = ks < len(theta) - 5000
    ks, published = ks[use], published[use]
    # The driver's stamp k·T counts from its first sample, seq0 (unknown here): find it.
    errors = np.array([np.abs(theta[o + ks] - published).max() for o in range(5000)])
    assert errors.min() <= enc['resolution']  # within one count of the true angle
    # Where the actuator moves less than a count per sample, neighbouring offsets fit the
    # encoder equally well: the applied reports below must agree with one of them.
    candidates = [int(o) for o in np.flatnonzero(errors == errors.min())]

    # -- what was applied: exactly the board's report, lost command frames included -------
    valve = CALIBRATION['valve']
    applied_stamps = [t for t, _ in c.applied]
    assert applied_stamps == list(range(applied_stamps[0], applied_stamps[-1] + 1, T_NS))
    received = {t for t, _, _ in c.encoder}

    def mismatches(seq0: int) -> tuple[int, list[tuple[int, float, float]]]:
        checked, wrong = 0, []
        for t, v in c.applied:  # one per period, no holes (also across skipped frames)
            if t + T_NS not in received:
                continue  # ends on a skipped frame: only the last switch of a gap is reported
            row = seq0 + t // T_NS + 1  # the sample at the period's end: the value after
            if row >= len(theta):
                continue
            on_amp = int(rec['status'][row]) & int(Status.AMP_ENABLED)
            volts = (rec['dac_applied'][row] - valve['dac_offset']) / valve['dac_per_volt']
            expected = (volts if on_amp else 0.0) - valve['null_offset']
            if abs(v['servo_valve/after'] - expected) > 1e-12:
                wrong.append((t, v['servo_valve/after'], expected))
            checked += 1
        return checked, wrong

    results = {o: mismatches(o) for o in candidates}
    best = min(results, key=lambda o: len(results[o][1]))
    checked, wrong = results[best]
    assert wrong == [], f'applied differs from the board at offsets {candidates}: {wrong[:5]}'
    assert checked > 1000
    assert rec['summary_commands_lost'] > 100  # the loss happened, and changed nothing above
    ps = load_model().Ps
    both = sorted(set(c.pressure['a']) & set(c.pressure['b']))
    sums = np.array([c.pressure['a'][t] + c.pressure['b'][t] for t in both])
    step = CALIBRATION['pressure_a']['gain'] + CALIBRATION['pressure_b']['gain']
    assert np.abs(sums - ps).max() <= step  # P1 + P2 = Ps within an ADC step each


def arm_until(c: Controller, timeout: float) -> SetBool.Response:
    """Call valve/arm until it is accepted (a fault's cause may still be clearing)."""
    deadline = time.monotonic() + timeout
    while True:
        response = c.arm()
        if response.success or time.monotonic() > deadline:
            return response
        c.spin(0.2)


def test_injected_board_faults_latch_under_next_tick(launch, make_node, tmp_path: Path) -> None:
    """E-stop, a silent board and a board reboot each disarm and latch; next_tick switches
    only on the sample grid."""
    config = board_yaml(tmp_path, dac_update='next_tick')
    faults = ['--estop-at', '9', '--estop-for', '1', '--silent-at', '13', '--silent-for', '1.5']
    emu, port, _record = start_emulator(launch, tmp_path, config, *faults, '--reboot-at', '18')
    start_driver(launch, port, config, 'max_sensor_age:=0.5')
    c = Controller(make_node('controller_stub'))
    c.wait(lambda: len(c.encoder) > 50 and bool(c.status), 30.0, 'driver samples')
    assert c.values()['dac_update'] == 'next_tick'
    c.u = 0.3
    c.spin(0.3)
    seen: set[str] = set()
    causes = ('E-stop', 'link loss', 'board reboot')
    armed = arm_until(c, 10.0)
    assert armed.success, armed.message
    while set(causes) - seen:
        # a fault latches whether armed or not, so each shows up whatever the timing
        left = set(causes) - seen
        error = c.wait_status(
            lambda s, left=left: (
                s.level == DiagnosticStatus.ERROR and any(cause in s.message for cause in left)
            ),
            25.0,
            f'a latched fault among {sorted(left)}',
        )
        assert 'latched' in error.message
        seen |= {cause for cause in causes if cause in error.message}
        c.settle_at('servo_valve', 0.0)  # disarmed: 0 V, amplifier off
        if set(causes) - seen:
            armed = arm_until(c, 10.0)  # the cause has cleared: an explicit re-arm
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
    c = Controller(make_node('controller_stub'))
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
