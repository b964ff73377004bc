# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""One contract suite, run against both actuators (docs/topic_contract.md, docs/hardware.md §5):
the simulated plant in ``mode: realtime`` and ``valve_driver_node`` on ``ehs_board_emulator``
over real UDP, each under both ``dac_update`` rules; real processes, real DDS, own domain.

One run per actuator and rule shares its processes between the cases, in order: topics,
types, frames and QoS; stamps on the sample grid; arming refused while the controller does not
stream; armed, the valve applies exactly the command and ``valve/applied`` says when (a
switch inside a period only under ``immediate``); old, duplicate, future, empty and
wrong-joint commands never reach the valve; saturation at ``valve_limit``; a NaN command is a
latched fault that only an explicit re-arm clears; the command watchdog (its trip time is
printed); the safe state on Ctrl-C. Against the board it also checks, from the emulator's own
record, the calibration, that every reported voltage is what the board applied although 10 %
of the command frames are lost, and that the driver (not the board's watchdog) disarmed on
exit.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
from actuator_harness import (
    CALIBRATION,
    DAC_STEP,
    T_NS,
    VALVE_LIMIT,
    Controller,
    board_yaml,
    expected_code,
    start_driver,
    start_emulator,
    start_plant,
)
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

from ehs_hardware.board.protocol import Fault, Status
from ehs_runtime import contract
from ehs_runtime.config import load_model

pytestmark = pytest.mark.ros

#: Re-arms a phase may need after a watchdog trip (a starved test client, see _settle_armed).
ATTEMPTS = 5
#: How long [s] a re-arm is asked again while the actuator refuses it because the client's
#: commands are not valid yet: a test process starved by real-time processes of another test
#: sent none for over 10 s.
ARM_PATIENCE = 30.0


class NewestSampleController(Controller):
    """The stand-in controller answering, after each wake-up of its spinner, only the newest
    encoder sample it holds (once). On a loaded machine the test process is descheduled and
    finds a backlog of samples when it runs: answering each in turn, it answered samples older
    than the actuator's command age, which the actuator rightly rejects, and its watchdog
    tripped although the client was running. The real controller skips to the newest sample
    too. Every received sample is still recorded."""

    def __init__(self, node, status_prefix: str) -> None:
        super().__init__(node, status_prefix)
        self._answered = -1
        self.spinner = _AnswerAfterWake(self.spinner, self._answer_newest)

    def _on_encoder(self, msg) -> None:
        t = contract.stamp_to_ns(msg.header.stamp)
        self.encoder.append((t, msg.position[0], time.monotonic()))
        if len(self.encoder_msgs) < 200:
            self.encoder_msgs.append(msg)

    def _answer_newest(self) -> None:
        if self.u is None or not self.encoder or self.encoder[-1][0] <= self._answered:
            return
        self._answered = t = self.encoder[-1][0]
        u = math.nan if self.nan_next else self.u
        self.nan_next = max(0, self.nan_next - 1)
        self.command(t, u)


class _AnswerAfterWake:
    """A spinner whose ``spin_once`` calls ``answer`` after each wake-up."""

    def __init__(self, spinner, answer) -> None:
        self._spinner = spinner
        self._answer = answer

    def spin_once(self, timeout_sec: float | None = None) -> int:
        ran = self._spinner.spin_once(timeout_sec)
        self._answer()
        return ran


RUNS = [
    pytest.param('simulated', 'immediate', id='simulated-immediate'),
    pytest.param('simulated', 'next_tick', id='simulated-next_tick'),
    pytest.param('board', 'immediate', id='board-immediate'),
    pytest.param('board', 'next_tick', id='board-next_tick'),
]


def _check_topics_and_qos(c: Controller, kind: str) -> None:
    node = c.node
    for topic, frame in ((contract.TOPIC_PRESSURE_A, 'chamber_a'), ('pressure/b', 'chamber_b')):
        msgs = c.pressure['a' if topic == contract.TOPIC_PRESSURE_A else 'b']
        assert {m.header.frame_id for m in msgs.values()} == {frame}
    for msg in c.encoder_msgs:
        assert list(msg.name) == [contract.JOINT_NAME]
        assert len(msg.position) == 1
        assert not msg.velocity
        assert not msg.effort
    for _, v in c.applied[:50]:
        assert tuple(v) == contract.APPLIED_DETAIL_NAMES
    for topic in ('encoder', 'pressure/a', 'pressure/b', 'valve/applied'):
        infos = node.get_publishers_info_by_topic(contract.resolve(topic))
        assert len(infos) == 1, topic
        assert infos[0].node_name == ('plant' if kind == 'simulated' else 'valve_driver')
        assert infos[0].qos_profile.reliability == ReliabilityPolicy.RELIABLE
        assert infos[0].qos_profile.durability == DurabilityPolicy.VOLATILE
    subs = [
        i
        for i in node.get_subscriptions_info_by_topic(contract.resolve('valve/command'))
        if i.node_name != node.get_name()
    ]
    assert len(subs) == 1
    assert subs[0].qos_profile.reliability == ReliabilityPolicy.RELIABLE


@pytest.mark.parametrize(('kind', 'dac_update'), RUNS)
def test_actuator_contract(launch, make_node, tmp_path: Path, kind: str, dac_update: str):
    procs: list = []
    try:
        _contract(launch, make_node, tmp_path, kind, dac_update, procs)
    except BaseException:
        for proc in procs:  # what the actuator said, for the failure report
            print(f'--- {proc.name} output (tail) ---\n{proc.output[-4000:]}')
        raise


def _contract(launch, make_node, tmp_path: Path, kind: str, dac_update: str, procs: list):
    emu = record_path = None
    if kind == 'board':
        config = board_yaml(tmp_path, dac_update=dac_update)
        # 10 % of the command frames are lost on the way to the board
        emu, port, record_path = start_emulator(launch, tmp_path, config, '--drop-commands', '10')
        # A Python test client on a loaded 2-core machine lags its samples by more than 1.5 T
        # at times; the 1.5 T rule itself is tested rule by rule in test_actuator_safety.py.
        actuator = start_driver(launch, port, config, 'max_command_age:=500.0')
        prefix = 'valve_driver'
        procs.append(emu)
    else:
        actuator = start_plant(launch, dac_update, 'max_command_age:=500.0', 'auto_arm:=false')
        prefix = 'plant'
    procs.append(actuator)
    c = NewestSampleController(make_node('controller_stub'), prefix)
    c.wait(lambda: len(c.encoder) > 50 and bool(c.status), 30.0, 'actuator samples')
    assert c.values()['dac_update'] == dac_update

    # -- topics, types, frames, QoS; stamps on the sample grid -------------------------------
    _check_topics_and_qos(c, kind)
    stamps = [t for t, _, _ in c.encoder]
    assert all(t % T_NS == 0 for t in stamps)
    assert (np.diff(stamps) > 0).all()  # samples skipped under load leave gaps, never repeats
    ps = load_model().Ps
    both = sorted(set(c.pressure['a']) & set(c.pressure['b']))
    sums = np.array(
        [c.pressure['a'][t].fluid_pressure + c.pressure['b'][t].fluid_pressure for t in both]
    )
    step = CALIBRATION['pressure_a']['gain'] + CALIBRATION['pressure_b']['gain']
    assert np.abs(sums - ps).max() <= (step if kind == 'board' else 1e-6 * ps)  # P1 + P2 = Ps

    # -- arming refused while the controller does not stream ----------------------------------
    refused = c.arm()
    assert not refused.success
    assert 'not streaming' in refused.message
    assert c.values()['armed'] == 'False'

    # -- armed with a streaming controller: the valve applies exactly the command ------------
    c.u = 0.5
    c.spin(0.3)
    armed = c.arm_until(ARM_PATIENCE)
    assert armed.success, armed.message
    tol = DAC_STEP if kind == 'board' else 0.0
    _settle_armed(c, 0.5, tol, n=100)
    sent_stamps = {t for t, _, _ in c.sent}
    on = [(t, v) for t, v in c.applied[-300:] if abs(v['servo_valve/after'] - 0.5) <= tol]
    assert len(on) > 50
    switched_inside = 0
    for t, v in on:
        origin = v['servo_valve/command_stamp']
        assert origin in sent_stamps
        f = v['servo_valve/switch_offset'] / 1e-3
        if math.isnan(f):
            assert v['servo_valve'] == v['servo_valve/after']
            assert origin < t or dac_update == 'immediate'  # next_tick: from the next sample
        else:  # switched inside the period: the mean is the time average
            switched_inside += 1
            assert dac_update == 'immediate'
            assert 0.0 < f < 1.0
            assert origin <= t  # on arrival, after the sample it answers
            mean = v['servo_valve/before'] * f + v['servo_valve/after'] * (1.0 - f)
            assert v['servo_valve'] == pytest.approx(mean, abs=1e-12)

    # -- old, duplicate, future, empty, wrong-joint commands never reach the valve -----------
    newest = c.encoder[-1][0]
    for k in range(1000):  # in chunks, answering the live samples in between
        c.command(stamps[0] + (k % 40) * T_NS, 1.9)
        if k % 10 == 0:
            c.spinner.spin_once(0.0005)
    c.spin(0.5)
    # one at a time, the live stream paused (for less than the watchdog): the command
    # subscription keeps only the newest 4 (COMMAND_QOS)
    c.u = None
    c.command(newest, 1.9)  # a duplicate of an answered sample
    c.spin(0.05)
    c.command(newest + 10 * T_NS, 1.9)  # future
    c.spin(0.05)
    c.command(newest, 1.9, effort=())  # empty effort
    c.spin(0.05)
    c.command(newest, 1.9, names=('hra_joint',))  # wrong joint name
    c.spin(0.05)
    c.u = 0.5
    c.spin(1.0)
    # The flood may drown the live stream for longer than a watchdog (on this loaded machine
    # it did): then the rig went safe, the other allowed outcome. Either way no old command
    # reached the valve (checked below, and in the board's record).
    status = c.wait_status(lambda s: True, 5.0, 'a status after the flood')
    if {kv.key: kv.value for kv in status.values}['armed'] != 'True':
        assert 'latched' in status.message
        assert c.arm_until(ARM_PATIENCE).success
    # -- saturation at valve_limit -------------------------------------------------------------
    c.u = 5.0
    _settle_armed(c, VALVE_LIMIT, tol)
    status = c.wait_status(lambda s: True, 5.0, 'a status')  # armed: it drove the limit
    values = {kv.key: kv.value for kv in status.values}
    assert int(values['wrong_joint_commands']) >= 1
    assert int(values['empty_commands']) >= 1
    assert int(values['stale_commands']) + int(values['old_commands']) >= 1
    assert int(values['valve_saturations']) >= 1
    afters = [v['servo_valve/after'] for _, v in c.applied]
    assert not any(abs(a - 1.9) < 0.01 for a in afters)
    assert max(afters) <= VALVE_LIMIT + tol

    # -- a NaN command is a fault: disarmed, 0 V, ERROR latched --------------------------------
    c.u = 0.5
    error = _nan_fault(c, tol)
    assert 'non-finite' in error.message
    assert 'latched' in error.message
    c.settle_at('servo_valve', 0.0)  # amplifier off, null offset 0
    c.wait(lambda: c.nan_next == 0, 10.0, 'the NaNs sent')
    c.spin(0.3)
    assert c.values()['armed'] == 'False'  # latched: nothing re-arms by itself
    rearmed = c.arm_until(ARM_PATIENCE)  # the cause has cleared: explicit re-arm
    assert rearmed.success, rearmed.message
    assert 'cleared latched fault' in rearmed.message
    _settle_armed(c, 0.5, tol)

    # -- the actuator's command watchdog (1.0 s here) -----------------------------------------
    c.u = None
    error = c.wait_status(
        lambda s: s.level == DiagnosticStatus.ERROR and 'watchdog' in s.message,
        10.0,
        'watchdog ERROR',
    )
    seen = next(t for t, s in reversed(c.status) if s is error)
    # Judged from the newest command the actuator applied (so took as valid), from when the
    # client first sent that stamp: a lagging client may have sent later ones it rejected.
    origins = [v['servo_valve/command_stamp'] for _, v in c.applied]
    newest = max(t for t in origins if math.isfinite(t))  # NaN: the safe value
    trip_s = seen - min(s for t, _, s in c.sent if t == newest)
    print(f'{kind}/{dac_update}: watchdog 1.0 s tripped {trip_s:.3f} s after the last command')
    assert trip_s >= 1.0 - 0.05  # never before the timeout (the host clocks agree)
    c.settle_at('servo_valve', 0.0)
    assert 'not streaming' in c.arm().message  # latched and refused while the cause holds

    # -- armed, then Ctrl-C: the actuator's safe state ------------------------------------------
    c.u = 0.5
    c.spin(0.3)
    assert c.arm_until(ARM_PATIENCE).success
    c.spin(0.3)
    assert actuator.stop() == 0  # SIGINT
    assert 'Traceback' not in actuator.output
    c.u = None
    if emu is None:
        return
    time.sleep(0.2)
    assert emu.stop() == 0
    _check_board_record(c, record_path)


def _settle_armed(c: Controller, u: float, tol: float, n: int = 30) -> None:
    """Armed, the valve settles at ``u`` (the last ``n`` periods). A test client starved
    for longer than the 1 s watchdog (a loaded machine) makes the rig go safe, the allowed
    outcome checked in the watchdog case: then it is re-armed and settles again (ATTEMPTS
    tries in all)."""
    for _ in range(ATTEMPTS - 1):
        try:
            c.settle_at('servo_valve/after', u, tol, n=n)
            return
        except AssertionError as exc:
            if 'latched: watchdog' not in str(exc):
                raise
            assert c.arm_until(ARM_PATIENCE).success
    c.settle_at('servo_valve/after', u, tol, n=n)


def _nan_fault(c: Controller, tol: float) -> DiagnosticStatus:
    """The first ERROR after NaN commands (20: one late NaN would be rejected as old; a
    valid one must trip). A watchdog trip that came first (the client starved, as above)
    is not the NaN's fault: the rig is re-armed and the NaNs sent again."""
    for _ in range(ATTEMPTS):
        c.nan_next = 20
        error = c.wait_status(lambda s: s.level == DiagnosticStatus.ERROR, 15.0, 'ERROR after NaN')
        if 'watchdog' not in error.message:
            return error
        c.wait(lambda: c.nan_next == 0, 10.0, 'the NaNs sent')
        assert c.arm_until(ARM_PATIENCE).success
        _settle_armed(c, 0.5, tol)
    return error


def _check_board_record(c: Controller, record_path: Path) -> None:
    """What the board applied (its own record) against what the driver reported."""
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

    # -- calibration: the published SI values are the board's codes through board.yaml ------
    enc = CALIBRATION['encoder']
    theta = rec['theta']  # the emulator's true angle, one row per sample (row = seq)
    assert (rec['seq'] == np.arange(len(theta))).all()
    ks = np.array([t // T_NS for t, _, _ in c.encoder])
    published = np.array([th for _, th, _ in c.encoder])
    first = int(np.flatnonzero(np.isfinite(rec['latency_us']))[0])
    use = ks < len(theta) - first - 2000
    ks, published = ks[use], published[use]
    # The driver's stamp k·T counts from its first sample, seq0 (unknown here): find it.
    # The board answered its first sample near seq0 (the driver answers every sample).
    offsets = range(max(0, first - 2000), first + 2000)
    errors = np.array([np.abs(theta[o + ks] - published).max() for o in offsets])
    assert errors.min() <= enc['resolution']  # within one count of the true angle
    # Where the actuator moves less than a count per sample, neighbouring offsets fit the
    # encoder equally well: the applied reports below must agree with one of them.
    candidates = [offsets[int(i)] for i in np.flatnonzero(errors == errors.min())]

    # -- what was applied: exactly the board's report, lost command frames included ---------
    valve = CALIBRATION['valve']
    applied_stamps = [t for t, _ in c.applied]
    assert applied_stamps == list(range(applied_stamps[0], applied_stamps[-1] + 1, T_NS))
    received = {t for t, _, _ in c.encoder}

    def mismatches(seq0: int) -> tuple[int, list[tuple[int, float, float]]]:
        checked, wrong = 0, []
        for t, v in c.applied:  # one per period, no holes (also across skipped frames)
            if t not in received or t + T_NS not in received:
                continue  # a skipped frame: only the last switch of a gap is reported
            row = seq0 + t // T_NS + 1  # the sample at the period's end: the value after
            if row >= len(theta):
                continue
            if rec['switch_time_us'][row] == rec['board_time_us'][row] and row > 0:
                row -= 1  # switched at the period's end instant (next_tick): not in it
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


def test_simulated_plant_arms_itself_once_the_controller_streams(launch, make_node):
    """``auto_arm`` (the simulated plant's default): disarmed until the controller streams,
    then armed by itself, once; after ``valve/arm`` false it stays disarmed."""
    plant = start_plant(launch, 'next_tick', 'max_command_age:=500.0')  # a lagging client
    c = NewestSampleController(make_node('controller_stub'), 'plant')
    c.wait(lambda: len(c.encoder) > 50 and bool(c.status), 30.0, 'plant samples')
    c.spin(0.3)
    assert c.values()['armed'] == 'False'  # no controller yet
    assert c.values()['auto_arm'] == 'True'
    c.u = 0.0  # standby commands, as the controller sends before the engagement
    c.wait(lambda: 'armed by itself' in plant.output, 15.0, 'the plant to arm itself')
    c.wait_status(lambda s: {kv.key: kv.value for kv in s.values}['armed'] == 'True', 5.0, 'armed')
    c.u = 0.4
    _settle_armed(c, 0.4, 0.0)  # a watchdog trip (a starved client) is re-armed explicitly
    assert c.arm(False).success
    c.settle_at('servo_valve', 0.0)
    c.spin(0.5)
    status = c.wait_status(lambda s: True, 5.0, 'a status after the disarm')
    assert {kv.key: kv.value for kv in status.values}['armed'] == 'False'  # the disarm holds
    c.settle_at('servo_valve', 0.0)
    assert plant.stop() == 0
