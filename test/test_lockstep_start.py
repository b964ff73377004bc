# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The lockstep start with a lost first sample (docs/reliability.md §8, docs/topic_contract.md,
*Resend*): real plant process, test client in its own domain.

The defect: a lockstep graph started while one reader was not yet matched by the plant's
writer lost sample 0 at that reader (volatile topics deliver nothing published before the
match), so no command for t = 0 came and the plant waited there for good. Here the loss is
made certain, not left to timing: the client's ``pressure/a`` and ``pressure/b`` readers are
created only after the client has received the first publication of sample 0 (its
``/clock``, the last of the sample's topics the plant publishes), and it
answers a sample only once it holds encoder and both pressures of it (as the estimator
joins them). Without a resend the run waits at t = 0; with it, the plant publishes sample 0
once more after ``resend_timeout`` and the run completes, every sample answered once, the
physics unchanged.
"""

from __future__ import annotations

import re
import time
from dataclasses import replace
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from ros_harness import node_command, spin_until
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState
from test_loop_nodes import CONTROLLER, TOLERANCE, LoopClient
from test_plant_node import replay

from ehs_plant.defaults import load_plant_defaults
from ehs_runtime import contract
from ehs_runtime.spinner import Spinner
from ehs_workbench.node_params import LOOP_NODES, node_parameters, write_params_file
from ehs_workbench.offline import run_offline
from ehs_workbench.scenario import load_scenario

pytestmark = pytest.mark.ros

PLANT = 'ehs_plant.plant_node'
T_NS = 1_000_000
SAMPLES = 60
RESEND_TIMEOUT = 0.5  # [s]: the plant's default
_RESENT = re.compile(r'no valve/command for sample (\d+) after (\d+\.\d+) s: published it once')


def law(theta: float) -> float:
    """The client's command: a P law towards 0.05 rad."""
    return 40.0 * (0.05 - theta)


class LateReaderClient:
    """Commands valve/command and reads encoder and /clock from the start; its pressure
    readers are created by :meth:`join_late`. Sample k is answered once, when encoder,
    pressure/a and pressure/b of k are all held."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.encoder: list[tuple[int, float]] = []  # every message, in arrival order
        self.pressure: dict[str, dict[int, float]] = {'a': {}, 'b': {}}
        self.applied: list[int] = []
        self.clock: list[int] = []
        self.statuses: list[DiagnosticStatus] = []
        self.commands: list[tuple[int, float]] = []
        qos = contract.LOOP_QOS
        self.pub = node.create_publisher(JointState, contract.TOPIC_VALVE_COMMAND, qos)
        self.subs = [
            node.create_subscription(JointState, contract.TOPIC_ENCODER, self._on_encoder, qos),
            node.create_subscription(
                JointState, contract.TOPIC_VALVE_APPLIED, self._on_applied, qos
            ),
            node.create_subscription(Clock, contract.TOPIC_CLOCK, self._on_clock, qos),
            node.create_subscription(
                DiagnosticArray, contract.TOPIC_DIAGNOSTICS, self._on_status, 50
            ),
        ]
        self.spinner = Spinner(node)

    def join_late(self) -> None:
        """The pressure readers, created now (after sample 0 went out)."""
        for which, topic in (('a', contract.TOPIC_PRESSURE_A), ('b', contract.TOPIC_PRESSURE_B)):
            self.subs.append(
                self.node.create_subscription(
                    FluidPressure, topic, self._on_pressure(which), contract.LOOP_QOS
                )
            )

    def _on_encoder(self, msg: JointState) -> None:
        self.encoder.append((contract.stamp_to_ns(msg.header.stamp), msg.position[0]))
        self._answer()

    def _on_pressure(self, which: str):
        def callback(msg: FluidPressure) -> None:
            self.pressure[which][contract.stamp_to_ns(msg.header.stamp)] = msg.fluid_pressure
            self._answer()

        return callback

    def _on_clock(self, msg: Clock) -> None:
        self.clock.append(contract.stamp_to_ns(msg.clock))

    def _on_applied(self, msg: JointState) -> None:
        self.applied.append(contract.stamp_to_ns(msg.header.stamp))

    def _on_status(self, msg: DiagnosticArray) -> None:
        self.statuses += [s for s in msg.status if s.name.startswith('plant')]

    def _answer(self) -> None:
        t = len(self.commands) * T_NS  # the next sample to answer
        theta = next((v for s, v in self.encoder if s == t), None)
        if theta is None or any(t not in p for p in self.pressure.values()):
            return
        u = law(theta)
        msg = JointState()
        contract.set_stamp(msg.header, t)
        msg.name = [contract.VALVE_NAME]
        msg.effort = [u]
        self.pub.publish(msg)
        self.commands.append((t, u))

    def values(self) -> dict[str, str]:
        return {kv.key: kv.value for kv in self.statuses[-1].values}


def _start_with_a_late_reader(launch, make_node, *params: str):
    """The plant autostarts on the client's command publisher and encoder reader; once
    sample 0 is at the client (its /clock: the pressures went out before it), its pressure
    readers join."""
    args = ['autostart:=true', f'duration:={SAMPLES * T_NS * 1e-9}', *params]
    plant = launch(node_command(PLANT, *(x for a in args for x in ('-p', a))), 'plant')
    client = LateReaderClient(make_node('late_reader_client'))
    spin_until(client.spinner, lambda: bool(client.clock), 20.0, 'sample 0 (autostart)')
    client.join_late()
    return plant, client


def test_a_first_sample_lost_to_a_late_reader_is_published_once_more_and_the_run_completes(
    launch, make_node
):
    plant, client = _start_with_a_late_reader(
        launch, make_node, f'resend_timeout:={RESEND_TIMEOUT}', 'lockstep_timeout:=30.0'
    )
    spin_until(client.spinner, lambda: len(client.applied) >= SAMPLES, 30.0, 'every sample')
    assert plant.wait(timeout=10.0) == 0, plant.output
    assert f'lockstep run complete: {SAMPLES} samples' in plant.output
    spin_until(
        client.spinner,
        lambda: bool(client.statuses) and client.values().get('steps') == str(SAMPLES),
        5.0,
        'the final status',
    )

    stamps = [k * T_NS for k in range(SAMPLES)]
    # The late readers have sample 0 only from a resend: the plant published it once more
    # after waiting longer than resend_timeout (checked by the plant, not by this test).
    assert sorted(client.pressure['a']) == stamps
    assert sorted(client.pressure['b']) == stamps
    first = _RESENT.search(plant.output)
    assert first is not None, plant.output
    assert first.group(1) == '0'
    assert float(first.group(2)) >= RESEND_TIMEOUT
    # Every resend went to the encoder reader, matched from the start: the messages it got
    # are the samples plus the resends; the resent sample 0 is the very same.
    resends = int(client.values()['resends'])
    assert resends >= 1
    assert len(client.encoder) == SAMPLES + resends
    zeros = [v for t, v in client.encoder if t == 0]
    assert len(zeros) >= 2
    assert len(set(zeros)) == 1
    assert sorted({t for t, _ in client.encoder}) == stamps
    # Every sample answered once and applied once; nothing off-sample at the plant.
    assert [t for t, _ in client.commands] == stamps
    assert client.applied == stamps
    values = client.values()
    assert values['stale_commands'] == values['future_commands'] == '0'
    assert client.statuses[-1].level == DiagnosticStatus.OK, client.statuses[-1].message
    # The resend integrated nothing: the run equals the simulator driven by the same commands.
    measured, _truth = replay([u for _, u in client.commands], load_plant_defaults('lockstep'))
    got = dict(client.encoder)
    for k, t in enumerate(stamps):
        assert got[t] == pytest.approx(measured[k].theta, abs=1e-12)
        assert client.pressure['a'][t] == pytest.approx(measured[k].p_a, rel=1e-12)
    assert any(abs(m.theta) > 1e-4 for m in measured)  # it moved: a real comparison


def test_without_a_resend_a_first_sample_lost_to_a_late_reader_stalls_the_run_at_t_0(
    launch, make_node
):
    """The same start with the resend out of reach (resend_timeout of an hour): the defect
    as it was. The late readers never get sample 0, nothing is answered, the plant waits
    at t = 0 and says so."""
    plant, client = _start_with_a_late_reader(
        launch, make_node, 'resend_timeout:=3600.0', 'lockstep_timeout:=1.0'
    )
    plant.wait_for_line(r'no valve/command stamped t = 0 ns \(sample 0\)', timeout=10.0)
    spin_until(
        client.spinner,
        lambda: all(s.get_publisher_count() > 0 for s in client.subs[-2:]),
        10.0,
        'the late readers matched',
    )
    end = time.monotonic() + 0.5  # whatever was on its way has arrived by then
    while time.monotonic() < end:
        client.spinner.spin_once(0.05)
    assert client.pressure == {'a': {}, 'b': {}}
    assert client.commands == []
    assert client.applied == []
    assert [t for t, _ in client.encoder] == [0]
    assert 'published it once more' not in plant.output
    assert plant.stop() == 0, plant.output


class DropFirst:
    """A relay of one loop topic: ``<topic>_raw`` (the producer's output, remapped) to
    ``<topic>``, serialized bytes unchanged, except the first message, which it drops."""

    def __init__(self, node: Node, msg_type, topic: str) -> None:
        qos = contract.LOOP_QOS
        self.dropped = 0
        self.forwarded = 0
        self.pub = node.create_publisher(msg_type, topic, qos)
        self.sub = node.create_subscription(msg_type, f'{topic}_raw', self._relay, qos, raw=True)

    def _relay(self, raw: bytes) -> None:
        if not self.dropped:
            self.dropped = 1
            return
        self.pub.publish(raw)
        self.forwarded += 1

    def matched(self) -> bool:
        return self.sub.get_publisher_count() > 0 and self.pub.get_subscription_count() > 0


#: The hop whose sample 0 is dropped -> (its producer, its message type).
HOPS = {
    contract.TOPIC_PRESSURE_B: ('plant', FluidPressure),
    contract.TOPIC_VALVE_COMMAND: ('controller', JointState),
}
GRAPH_DURATION = 0.1  # [s]: 100 samples of case 1


@pytest.mark.parametrize(
    'hop',
    [
        pytest.param(contract.TOPIC_PRESSURE_B, id='plant-pressure_b'),
        pytest.param(contract.TOPIC_VALVE_COMMAND, id='controller-valve_command'),
    ],
)
def test_the_lockstep_graph_recovers_a_first_sample_lost_on_a_hop(
    launch, make_node, tmp_path: Path, hop: str
):
    """The four loop nodes, their sample 0 lost on one hop (a relay in this process drops
    the first message): the run completes and equals the offline run. A lost pressure is
    made up by the resent sample itself; a lost command by the estimator, the planner and
    the controller answering the resent sample they have already answered once more, with
    the same bytes (their cores do not step again: the offline comparison would fail)."""
    scenario = replace(load_scenario('case1'), duration=GRAPH_DURATION)
    params = write_params_file(node_parameters(scenario, CONTROLLER), tmp_path / 'params.yaml')
    producer, msg_type = HOPS[hop]
    procs = {}
    for name, module in LOOP_NODES.items():
        remap = ('-r', f'{hop}:={hop}_raw') if name == producer else ()
        procs[name] = launch(node_command(module, '--params-file', str(params), *remap), name)
    node = make_node('lost_hop_client')
    relay = DropFirst(node, msg_type, hop)
    client = LoopClient(node)
    client.wait_connected()
    spin_until(client.spinner, relay.matched, 20.0, 'the relay matched')
    assert client.trigger_start().success
    n = scenario.samples
    try:
        spin_until(client.spinner, lambda: len(client.command) >= n, 20.0, f'{n} commands')
    except TimeoutError as exc:
        outputs = '\n'.join(f'--- {name}:\n{p.output[-2000:]}' for name, p in procs.items())
        raise AssertionError(f'{exc}: {len(client.command)} commands\n{outputs}') from None
    plant = procs['plant']
    assert plant.wait(timeout=15.0) == 0, plant.output
    assert f'lockstep run complete: {n} samples' in plant.output
    assert relay.dropped == 1
    match = _RESENT.search(plant.output)
    assert match is not None, plant.output
    assert match.group(1) == '0'
    offline = run_offline(scenario, CONTROLLER)
    stamps = [k * scenario.period_ns for k in range(n)]
    assert sorted(client.command) == stamps
    u = [client.command[t] for t in stamps]
    assert u == pytest.approx(list(offline.signals['u']), rel=1e-9, abs=1e-12)
    x1 = [client.encoder[t] for t in stamps]
    worst = max(abs(a - b) for a, b in zip(x1, offline.signals['x1'], strict=True))
    assert worst <= TOLERANCE
