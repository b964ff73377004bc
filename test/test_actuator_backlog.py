# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""An actuator whose spin thread fell behind answers the newest sample, not the backlog.

The :class:`~ehs_hardware.actuator.Actuator` of both actuators (the valve driver,
the real-time plant) on a real rclpy node, over a scripted backend: three samples wait when
the spin thread comes to them. It publishes the sensors of the newest only, ``valve/applied``
of every period as the backend reported it (a superseded sample's period too: the value its
valve held, not a guess from the newest), answers the newest (a late loop that
answered old samples stayed late: a board refuses an answer older than its
``max_command_age``), counts the others as ``superseded_samples``, and still checks each of
them for faults (a reboot or an E-stop in a skipped sample is not lost).
"""

from __future__ import annotations

import math

import pytest
from sensor_msgs.msg import JointState
from test_spinner import _spin_until

from ehs_hardware.actuator import Actuator
from ehs_hardware.backend import (
    OK,
    ActuatorBackend,
    AppliedReport,
    CommandReport,
    Health,
    SensorReading,
)
from ehs_hardware.board.settings import DacUpdate
from ehs_hardware.safety import SafetyLimits
from ehs_runtime import contract
from ehs_runtime.spinner import Spinner

pytestmark = pytest.mark.ros

T_NS = 1_000_000
U_STEP = 0.5  # [V] each sample's valve value is U_STEP times its seq


class ScriptedBackend(ActuatorBackend):
    """Nothing is read by itself: the test hands the samples to the actuator."""

    period = T_NS / 1e9
    dac_update = DacUpdate.IMMEDIATE
    valve_limit = 10.0
    hardware_id = 'scripted'

    def __init__(self) -> None:
        self.answered: list[int] = []  # seq of the sample each write answered
        self.writes: list[tuple[int, float, bool]] = []  # (seq answered, volts, arm)

    def open(self) -> None:
        pass

    def close(self) -> None:
        pass

    def read(self, timeout: float) -> SensorReading | None:
        return None

    def write(self, u: float, *, arm: bool, answers: SensorReading) -> CommandReport:
        self.answered.append(answers.seq)
        self.writes.append((answers.seq, u, arm))
        return CommandReport(len(self.answered), 0.0, None, False)

    def safe(self) -> None:
        pass

    def health(self) -> Health:
        return Health(OK, 'ok')


def reading(seq: int, **changes: object) -> SensorReading:
    """Sample ``seq``; its valve switched to ``U_STEP * seq`` at its own instant, so the
    period it starts holds that value throughout."""
    u = U_STEP * seq
    applied = AppliedReport(u, u, None, None, seq * T_NS, True)
    values = dict(seq=seq, boot_id=3, time_ns=seq * T_NS, received_ns=0, theta=0.1)
    values.update(p_a=5.0e6, p_b=5.0e6, applied=applied)
    values.update(changes)
    return SensorReading(**values)  # type: ignore[arg-type]


def _actuator(make_node):
    """The actuator, its backend, what it published ({topic: [(stamp, effort[0])]}), a
    spinner for the subscriptions."""
    node = make_node('actuator_backlog')
    backend = ScriptedBackend()
    actuator = Actuator(node, backend, SafetyLimits(), task='backlog')
    got: dict[str, list[tuple[int, float]]] = {'encoder': [], 'applied': []}

    def keep(key: str, m: JointState) -> None:
        value = m.effort[0] if len(m.effort) else math.nan
        got[key].append((contract.stamp_to_ns(m.header.stamp), value))

    for key, topic in (('encoder', contract.TOPIC_ENCODER), ('applied', 'valve/applied')):
        node.create_subscription(
            JointState, topic, lambda m, key=key: keep(key, m), contract.RECORDER_QOS
        )
    return actuator, backend, got, Spinner(node)


def test_a_backlog_of_samples_is_answered_by_its_newest(make_node) -> None:
    actuator, backend, got, spinner = _actuator(make_node)
    actuator._inbox.append(reading(0))
    actuator._on_samples()
    for seq in (1, 2, 3):  # the spin thread comes late: three samples wait
        actuator._inbox.append(reading(seq))
    actuator._on_samples()
    _spin_until(spinner, lambda: len(got['encoder']) == 2 and len(got['applied']) == 3)
    assert backend.answered == [0, 3]  # disarmed: the standby answer, to the newest only
    assert [t for t, _u in got['encoder']] == [0, 3 * T_NS]
    # every period up to the newest sample, each with the value the backend reported for it
    assert got['applied'] == [(k * T_NS, U_STEP * k) for k in range(3)]
    assert actuator.counters['samples'] == 2
    assert actuator.counters['superseded_samples'] == 2
    assert actuator.newest_stamp == 3 * T_NS
    spinner.shutdown()


def test_a_fault_in_a_superseded_sample_is_not_lost(make_node) -> None:
    actuator, backend, _stamps, spinner = _actuator(make_node)
    actuator._inbox.append(reading(0))
    actuator._on_samples()
    actuator._inbox.extend([reading(1, estop=True), reading(2)])
    actuator._on_samples()
    assert actuator.counters['faults'] == 1
    assert 'E-stop' in actuator.supervisor.latched
    assert actuator.counters['superseded_samples'] == 1
    # the superseded sample gets no control answer: only the fault's 0 V disarm, at once
    assert [w for w in backend.writes if w[0] == 1] == [(1, 0.0, False)]
    assert backend.writes[-1] == (2, 0.0, False)  # then the standby 0 V, to the newest
    spinner.shutdown()
