# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The plant node in lockstep as a real process against a test client in its own domain
(docs/spec.md §6). In real time the plant is one of the two actuators of the contract suite,
test_actuator_contract.py."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from ros_harness import node_command, spin_until
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState
from std_srvs.srv import Trigger

from ehs_plant.defaults import load_plant_defaults
from ehs_plant.simulator import Disturbance, PlantConfig, PlantSimulator
from ehs_runtime import contract
from ehs_runtime.config import load_model
from ehs_runtime.model import x3_from_pressures
from ehs_runtime.spinner import Spinner

pytestmark = pytest.mark.ros

PLANT = 'ehs_plant.plant_node'
T_NS = 1_000_000
SAMPLES = 200
NAN_SAMPLE = 120  # the client sends NaN here: the plant must apply 0 V


def lockstep_law(k: int, theta: float) -> float:
    """The client's command: a P law towards 0.05 rad, and NaN once."""
    if k == NAN_SAMPLE:
        return math.nan
    return 40.0 * (0.05 - theta)


class PlantClient:
    """Subscribes to every plant topic (with message info), commands valve/command."""

    def __init__(self, node: Node, law=None) -> None:
        self.node = node
        self.law = law
        self.records: dict[str, list[tuple[int, object, int]]] = {}
        qos = contract.LOOP_QOS
        self.subs = [
            self._subscribe(JointState, contract.TOPIC_ENCODER, qos),
            self._subscribe(FluidPressure, contract.TOPIC_PRESSURE_A, qos),
            self._subscribe(FluidPressure, contract.TOPIC_PRESSURE_B, qos),
            self._subscribe(JointState, contract.TOPIC_VALVE_APPLIED, qos),
            self._subscribe(JointState, contract.TOPIC_SIM_TRUTH, qos),
            self._subscribe(Clock, contract.TOPIC_CLOCK, qos),
            self._subscribe(DiagnosticArray, contract.TOPIC_DIAGNOSTICS, 10),
        ]
        self.pub = node.create_publisher(JointState, contract.TOPIC_VALVE_COMMAND, qos)
        self.start = node.create_client(Trigger, contract.SERVICE_SIM_START)
        self.commands: list[tuple[int, float]] = []
        self.spinner = Spinner(node)

    def _subscribe(self, msg_type, topic, qos):
        records = self.records.setdefault(topic, [])

        def callback(msg, info):
            t_ns = contract.stamp_to_ns(msg.clock if msg_type is Clock else msg.header.stamp)
            records.append((t_ns, msg, info['source_timestamp']))
            if topic == contract.TOPIC_ENCODER and self.law is not None:
                self.command(t_ns, self.law(t_ns // T_NS, msg.position[0]))

        return self.node.create_subscription(msg_type, topic, callback, qos)

    def command(self, t_ns: int, u: float) -> None:
        msg = JointState()
        contract.set_stamp(msg.header, t_ns)
        msg.name = [contract.VALVE_NAME]
        msg.effort = [u]
        self.pub.publish(msg)
        self.commands.append((t_ns, u))

    def wait_matched(self, timeout: float = 15.0) -> None:
        def matched():
            return self.pub.get_subscription_count() > 0 and all(
                s.get_publisher_count() > 0
                for s in self.subs
                if s.topic_name.endswith(('encoder', 'applied', '/a', '/b', 'truth'))
            )

        spin_until(self.spinner, matched, timeout, 'the plant to match every topic')

    def trigger_start(self, timeout: float = 10.0) -> Trigger.Response:
        spin_until(self.spinner, self.start.service_is_ready, timeout, 'sim/start')
        future = self.start.call_async(Trigger.Request())
        spin_until(self.spinner, future.done, timeout, 'the sim/start response')
        return future.result()

    def of(self, topic: str) -> list[tuple[int, object, int]]:
        return self.records[topic]

    def statuses(self) -> list[DiagnosticStatus]:
        out = []
        for _, array, _ in self.of(contract.TOPIC_DIAGNOSTICS):
            out += [s for s in array.status if s.name.startswith('plant')]
        return out


def replay(commands: list[float], defaults: dict) -> tuple[list, list]:
    """The same run in-process: measurements and truth at every sample."""
    sim = PlantSimulator(
        load_model(),
        Disturbance.from_mapping(defaults['disturbance']),
        PlantConfig.from_mapping(defaults['plant']),
    )
    measured, truth = [], []
    for u in commands:
        measured.append(sim.measure())
        truth.append(sim.truth())
        sim.step(u, T_NS * 1e-9)
    return measured, truth


def test_lockstep_run_matches_offline_simulator_and_contract(launch, make_node):
    # Every stamp once: no resend however long this loaded test process takes to answer (the
    # resends have a test of their own below).
    plant = launch(
        node_command(
            PLANT,
            *('-p', f'duration:={SAMPLES * T_NS * 1e-9}'),
            *('-p', 'resend_timeout:=3600.0', '-p', 'lockstep_timeout:=3600.0'),
        ),
        'plant',
    )
    client = PlantClient(make_node('plant_test_client'), law=lockstep_law)
    client.wait_matched()
    response = client.trigger_start()
    assert response.success, response.message
    spin_until(
        client.spinner,
        lambda: len(client.of(contract.TOPIC_VALVE_APPLIED)) >= SAMPLES,
        20.0,
        f'{SAMPLES} valve/applied samples',
    )
    assert plant.wait(timeout=10.0) == 0, plant.output
    assert 'lockstep run complete: 200 samples' in plant.output
    spin_until(client.spinner, lambda: bool(client.statuses()), 5.0, 'plant diagnostics')

    expected = [k * T_NS for k in range(SAMPLES)]
    encoder = client.of(contract.TOPIC_ENCODER)
    pa = client.of(contract.TOPIC_PRESSURE_A)
    pb = client.of(contract.TOPIC_PRESSURE_B)
    truth = client.of(contract.TOPIC_SIM_TRUTH)
    applied = client.of(contract.TOPIC_VALVE_APPLIED)
    clock = client.of(contract.TOPIC_CLOCK)
    # Stamps are exactly k·T ns, every sample once, nothing after the last one.
    for records in (encoder, pa, pb, truth, applied, clock):
        assert [t for t, _, _ in records] == expected
    # Names, frames and payload layout.
    for _, msg, _ in encoder:
        assert list(msg.name) == [contract.JOINT_NAME]
        assert len(msg.position) == 1
        assert not msg.velocity
        assert not msg.effort
    for _, msg, _ in applied:
        assert list(msg.name) == [contract.VALVE_NAME]
        assert len(msg.effort) == 1
    for _, msg, _ in truth:
        assert list(msg.name) == list(contract.TRUTH_NAMES)
        assert len(msg.position) == 5
    assert {m.header.frame_id for _, m, _ in pa} == {contract.CHAMBER_A_FRAME}
    assert {m.header.frame_id for _, m, _ in pb} == {contract.CHAMBER_B_FRAME}
    # Publication order: valve/applied of k-1, then the sensors and /clock of k.
    for k in range(1, SAMPLES):
        assert applied[k - 1][2] <= encoder[k][2] <= pa[k][2] <= pb[k][2]
        assert pb[k][2] <= truth[k][2] <= clock[k][2]
    # Physics seen through the sensors: P1 + P2 = Ps, Dm·(P1 − P2)/J = true x3.
    nominal = load_model()
    for (_, a, _), (_, b, _), (_, tr, _) in zip(pa, pb, truth, strict=True):
        assert a.fluid_pressure + b.fluid_pressure == pytest.approx(nominal.Ps, rel=1e-12)
        x3 = x3_from_pressures(a.fluid_pressure, b.fluid_pressure, nominal)
        assert x3 == pytest.approx(tr.position[2], rel=1e-9, abs=1e-6)
    # The commands the client sent, answered sample by sample, the NaN applied as 0 V.
    assert [t for t, _ in client.commands] == expected
    sent = [u for _, u in client.commands]
    assert math.isnan(sent[NAN_SAMPLE])
    got = [m.effort[0] for _, m, _ in applied]
    assert got[NAN_SAMPLE] == 0.0
    assert got[:NAN_SAMPLE] == sent[:NAN_SAMPLE]
    assert got[NAN_SAMPLE + 1 :] == sent[NAN_SAMPLE + 1 :]
    # Deterministic: the node equals the simulator run in this process, to rounding.
    measured, true_states = replay(sent, load_plant_defaults('lockstep'))
    for k in range(SAMPLES):
        assert encoder[k][1].position[0] == pytest.approx(measured[k].theta, abs=1e-12)
        assert pa[k][1].fluid_pressure == pytest.approx(measured[k].p_a, rel=1e-12)
        assert list(truth[k][1].position) == pytest.approx(list(true_states[k]), rel=1e-12)
    assert any(abs(t.x1) > 1e-3 for t in true_states)  # it did move
    status = client.statuses()[-1]
    assert status.message == 'run complete; 1 rejected commands'
    assert status.level == DiagnosticStatus.WARN
    values = {kv.key: kv.value for kv in status.values}
    assert values['rejected_commands'] == '1'
    assert values['armed'] == 'True'  # the lockstep plant arms itself at start


@pytest.mark.parametrize(
    ('args', 'name'),
    [
        (['-p', 'true_J:=-0.2'], 'true_J'),
        (['-p', 'true_Vt:=-1.0'], 'true_Vt'),
        (['-p', 'true_J:=.nan'], 'true_J'),
        (['-p', 'disturbance.d1_amplitude:=.nan'], 'disturbance.d1_amplitude'),
        (['-p', 'model_file:={zero_vt}'], 'Vt'),
        (['-p', 'period:=1'], 'period'),
    ],
)
def test_bad_parameter_exits_2_with_a_message_naming_it(launch, tmp_path: Path, args, name):
    zero_vt = tmp_path / 'model.yaml'
    model = load_model().as_dict() | {'Vt': 0.0}
    zero_vt.write_text(yaml.safe_dump({'model': model}))
    args = [a.format(zero_vt=zero_vt) for a in args]
    plant = launch(node_command(PLANT, *args), 'plant')
    assert plant.wait(timeout=20.0) == 2, plant.output
    lines = [line for line in plant.output.splitlines() if line.strip()]
    assert len(lines) == 1, plant.output  # one clear line, no traceback
    assert f"'{name}'" in lines[0] or f'{name} ' in lines[0], lines[0]
    assert 'Traceback' not in plant.output


def test_lockstep_autostarts_resends_an_unanswered_sample_and_reports_a_stall(launch, make_node):
    """No command for sample 0: after resend_timeout the plant publishes sample 0 once more
    (the very same stamp and values; receivers judge by stamp), after lockstep_timeout it
    reports ERROR; the awaited command resumes the loop."""
    plant = launch(
        node_command(
            PLANT,
            '-p',
            'autostart:=true',
            '-p',
            'lockstep_timeout:=0.3',
            '-p',
            'resend_timeout:=0.6',
        ),
        'plant',
    )
    client = PlantClient(make_node('plant_stall_client'))
    client.wait_matched()
    encoder = client.of(contract.TOPIC_ENCODER)
    pressure = client.of(contract.TOPIC_PRESSURE_A)
    spin_until(client.spinner, lambda: len(encoder) >= 1, 10.0, 'sample 0 (autostart)')
    # No command for sample 0: an error, diagnostics ERROR, and nothing is applied.
    plant.wait_for_line(r'no valve/command stamped t = 0 ns', timeout=5.0)
    spin_until(
        client.spinner,
        lambda: any(s.level == DiagnosticStatus.ERROR for s in client.statuses()),
        3.0,
        'a diagnostics ERROR',
    )
    spin_until(client.spinner, lambda: len(encoder) >= 2, 5.0, 'sample 0 once more')
    assert [t for t, _, _ in encoder[:2]] == [0, 0]
    assert encoder[1][1].position[0] == encoder[0][1].position[0]
    spin_until(client.spinner, lambda: len(pressure) >= 2, 5.0, 'pressure/a once more')
    assert pressure[1][1].fluid_pressure == pressure[0][1].fluid_pressure
    assert not client.of(contract.TOPIC_VALVE_APPLIED)
    client.command(T_NS, 1.0)  # a future stamp is ignored ...
    client.command(0, 1.0)  # ... the awaited one resumes the loop
    spin_until(client.spinner, lambda: encoder[-1][0] == T_NS, 5.0, 'sample 1')
    plant.wait_for_line('loop resumed', timeout=5.0)
    applied = client.of(contract.TOPIC_VALVE_APPLIED)
    assert [(t, m.effort[0]) for t, m, _ in applied] == [(0, 1.0)]  # applied once
    spin_until(
        client.spinner,
        lambda: int({kv.key: kv.value for kv in client.statuses()[-1].values}['resends']) >= 1,
        5.0,
        'resends counted',
    )
    assert plant.stop() == 0, plant.output
