# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The recorder node as a real process: nothing lost, a valid rosbag2 MCAP bag, clean stops.

The plant runs in lockstep; the test's own client plays estimator, planner and controller
(it publishes reference/raw, reference/planned, estimate and valve/command for every sample,
and a few setpoints), so every topic of docs/spec.md §6 carries traffic whose exact count is known.
The bag is read back with rosbags (Jazzy typestore) and with the mcap reader, and checked
against rosbag2's version-9 layout (:func:`bag_check.validate`, test/bag_check.py).
"""

from __future__ import annotations

import importlib.util
import os
import re
import shlex
import signal
import sys
import time
from pathlib import Path

import pytest
import yaml
from bag_check import validate
from diagnostic_msgs.msg import DiagnosticArray
from mcap.reader import make_reader
from rclpy.node import Node
from ros_harness import node_command, spin_until
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ehs_runtime import contract
from ehs_runtime.contract import TOPIC_TYPES, resolve
from ehs_runtime.spinner import Spinner
from ehs_workbench.bag.format import message_definition, typestore
from ehs_workbench.bag.reader import read_metadata
from ehs_workbench.bag.recover import recover, salvage

pytestmark = pytest.mark.ros

PLANT = 'ehs_plant.plant_node'
RECORDER = 'ehs_bringup.recorder_node'
T_NS = 1_000_000
SETPOINTS = 3
LOOP_TOPICS = [t for t in TOPIC_TYPES if t not in (*contract.USER_TOPICS, '/diagnostics')]
#: The samples [first, last) whose joint_trajectory/state the stand-in sends.
STATE_SAMPLES = (300, 420)
CLOSED = re.compile(
    r'closed (?P<path>\S+): (?P<n>\d+) messages on (?P<topics>\d+) topics, .*?; '
    r'(?P<rate>\d+) msg/s over (?P<wall>[\d.]+) s, CPU (?P<cpu>[\d.]+) s '
    r'\((?P<us>[\d.]+) us/message'
)


class LoopStandIn:
    """Plays estimator, planner and controller: answers each encoder sample at once."""

    def __init__(self, node: Node, leave_unanswered: int | None = None) -> None:
        """``leave_unanswered``: the sample (index) whose first arrival gets no answer, so
        that the lockstep plant re-sends it."""
        self.node = node
        self._leave_unanswered = leave_unanswered
        qos = contract.LOOP_QOS
        self.pubs = {
            topic: node.create_publisher(msg_type, topic, qos)
            for topic, msg_type in (
                (contract.TOPIC_REFERENCE_RAW, JointTrajectory),
                (contract.TOPIC_REFERENCE_PLANNED, JointTrajectory),
                (contract.TOPIC_ESTIMATE, JointState),
                (contract.TOPIC_VALVE_COMMAND, JointState),
                (contract.TOPIC_SETPOINT, Float64),
                (contract.TOPIC_TRAJECTORY, JointTrajectory),
                (contract.TOPIC_TRAJECTORY_STATE, JointState),
            )
        }
        self.sent: dict[str, list[tuple[int, float]]] = {t: [] for t in self.pubs}
        self.samples = 0
        self.sub = node.create_subscription(
            JointState, contract.TOPIC_ENCODER, self._on_encoder, qos
        )
        self.start = node.create_client(Trigger, contract.SERVICE_SIM_START)
        self.recorder_reports: list[dict[str, str]] = []
        self.diag = node.create_subscription(
            DiagnosticArray, contract.TOPIC_DIAGNOSTICS, self._on_diagnostics, 10
        )
        self.spinner = Spinner(node)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.startswith('recorder'):
                self.recorder_reports.append({kv.key: kv.value for kv in status.values})

    def _trajectory(self, t_ns: int, value: float) -> JointTrajectory:
        msg = JointTrajectory()
        contract.set_stamp(msg.header, t_ns)
        msg.joint_names = [contract.JOINT_NAME]
        msg.points = [
            JointTrajectoryPoint(positions=[value], velocities=[0.0], accelerations=[0.0])
        ]
        return msg

    def _on_encoder(self, msg: JointState) -> None:
        t_ns = contract.stamp_to_ns(msg.header.stamp)
        if self._leave_unanswered is not None and t_ns == self._leave_unanswered * T_NS:
            self._leave_unanswered = None  # the plant publishes it again after its timeout
            return
        theta = msg.position[0]
        ref = 0.05
        for topic in (contract.TOPIC_REFERENCE_RAW, contract.TOPIC_REFERENCE_PLANNED):
            self.pubs[topic].publish(self._trajectory(t_ns, ref))
            self.sent[topic].append((t_ns, ref))
        est = JointState()
        est.header.stamp = msg.header.stamp
        est.name = list(contract.ESTIMATE_NAMES)
        est.position = [theta, 0.0, 0.0, 0.0, 0.0, 0.0]
        self.pubs[contract.TOPIC_ESTIMATE].publish(est)
        self.sent[contract.TOPIC_ESTIMATE].append((t_ns, theta))
        u = 40.0 * (ref - theta)
        cmd = JointState()
        cmd.header.stamp = msg.header.stamp
        cmd.name = [contract.VALVE_NAME]
        cmd.effort = [u]
        self.pubs[contract.TOPIC_VALVE_COMMAND].publish(cmd)
        self.sent[contract.TOPIC_VALVE_COMMAND].append((t_ns, u))
        if STATE_SAMPLES[0] <= t_ns // T_NS < STATE_SAMPLES[1]:  # a trajectory running
            state = JointState(name=list(contract.TRAJECTORY_STATE_NAMES))
            state.header.stamp = msg.header.stamp
            state.position = [0.5, ref, theta - ref]
            self.pubs[contract.TOPIC_TRAJECTORY_STATE].publish(state)
            self.sent[contract.TOPIC_TRAJECTORY_STATE].append((t_ns, theta - ref))
        self.samples += 1

    def send_setpoints(self, n: int) -> None:
        for i in range(n):
            self.pubs[contract.TOPIC_SETPOINT].publish(Float64(data=0.01 * (i + 1)))
            self.sent[contract.TOPIC_SETPOINT].append((0, 0.01 * (i + 1)))
        self.pubs[contract.TOPIC_TRAJECTORY].publish(self._trajectory(0, 0.2))  # stamp 0: next
        self.sent[contract.TOPIC_TRAJECTORY].append((0, 0.2))

    def wait_graph(self, recorder: bool = True, timeout: float = 20.0) -> None:
        """Every topic has the recorder (and the plant/client) subscribed; sim/start is up."""
        rec = 1 if recorder else 0
        want = {resolve(t): 1 + rec for t in ('encoder', 'valve/command')}
        for t in [*LOOP_TOPICS, *contract.USER_TOPICS, '/diagnostics']:
            want.setdefault(resolve(t), rec)

        def ready() -> bool:
            return self.start.service_is_ready() and all(
                self.node.count_subscribers(t) >= n for t, n in want.items()
            )

        spin_until(self.spinner, ready, timeout, 'the recorder and the plant to subscribe')
        settle = time.monotonic() + 0.5  # discovery reports an endpoint before the match
        while time.monotonic() < settle:
            self.spinner.spin_once(0.05)

    def trigger(self, timeout: float = 10.0) -> None:
        future = self.start.call_async(Trigger.Request())
        spin_until(self.spinner, future.done, timeout, 'the sim/start response')
        assert future.result().success, future.result().message


def _start(launch, tmp_path: Path, samples: int, *recorder_args: str):
    duration = samples * T_NS * 1e-9
    plant = launch(node_command(PLANT, '-p', f'duration:={duration}'), 'plant')
    params = tmp_path / 'params.yaml'  # what ehs_launch writes: the recorder reads the run length
    params.write_text(
        yaml.safe_dump({'/ehs/plant': {'ros__parameters': {'period': 1e-3, 'duration': duration}}})
    )
    recorder = launch(
        node_command(
            RECORDER,
            '-p',
            f'bag_dir:={tmp_path / "bags"}',
            '-p',
            'bag_name:=run',
            '-p',
            'scenario:=case1',
            '-p',
            'controller:=proposed',
            '-p',
            f'params_file:={params}',
            *recorder_args,
        ),
        'recorder',
    )
    recorder.wait_for_line(rf'recording {len(TOPIC_TYPES)} topics to', timeout=20.0)
    return plant, recorder, tmp_path / 'bags' / 'run'


def _run(client: LoopStandIn, plant, samples: int) -> None:
    client.wait_graph()
    client.send_setpoints(SETPOINTS)
    client.trigger()
    spin_until(client.spinner, lambda: client.samples >= samples, 60.0, f'{samples} samples')
    assert plant.wait(timeout=20.0) == 0, plant.output


def _bag_counts(bag: Path) -> dict[str, int]:
    with Reader(bag) as reader:
        counts = {c.topic: 0 for c in reader.connections}
        for conn, _t, _raw in reader.messages():
            counts[conn.topic] += 1
    return counts


def _expected(samples: int) -> dict[str, int]:
    out = {resolve(t): samples for t in LOOP_TOPICS}
    out[resolve('setpoint')] = SETPOINTS
    out[resolve(contract.TOPIC_TRAJECTORY)] = 1
    out[resolve(contract.TOPIC_TRAJECTORY_STATE)] = STATE_SAMPLES[1] - STATE_SAMPLES[0]
    return out


@pytest.mark.parametrize('stop_signal', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_recorder_loses_nothing_and_writes_a_valid_rosbag2_mcap_bag(
    launch, make_node, tmp_path: Path, stop_signal
):
    samples = 1500
    plant, recorder, bag = _start(launch, tmp_path, samples)
    # One sample left unanswered: the plant re-sends it (same stamp, same bytes); the bag
    # must still hold every sample exactly once.
    client = LoopStandIn(make_node('recorder_test_client'), leave_unanswered=700)
    _run(client, plant, samples)
    assert 'published it once more' in plant.output
    time.sleep(0.5)  # the last messages reach the recorder
    os.killpg(recorder.pid, stop_signal)
    assert recorder.wait(timeout=15.0) == 0, recorder.output
    assert 'Traceback' not in recorder.output
    closed = CLOSED.search(recorder.output)
    assert closed, recorder.output
    assert f'all {samples} samples of every loop topic recorded' in recorder.output
    print(f'\nrecorder ({signal.Signals(stop_signal).name}): {closed.group(0)}')

    # Published vs recorded, per topic: 0 lost (diagnostics: at least the plant's last one).
    counts = _bag_counts(bag)
    expected = _expected(samples)
    lost = {t: n - counts.get(t, 0) for t, n in expected.items()}
    assert lost == dict.fromkeys(expected, 0), (counts, expected)
    assert counts['/diagnostics'] >= 1
    assert set(counts) == set(expected) | {'/diagnostics'}

    # The layout of rosbag2 v9 (metadata.yaml, MCAP summary, rosbag2 record, both readers).
    assert validate(bag) == []
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy'
    assert info['relative_file_paths'] == ['run_0.mcap']
    assert info['compression_format'] == ''
    assert info['compression_mode'] == ''
    assert info['message_count'] == sum(counts.values())
    assert info['starting_time']['nanoseconds_since_epoch'] == 0
    assert info['duration']['nanoseconds'] == (samples - 1) * T_NS
    custom = info['custom_data']
    assert custom['scenario'] == 'case1'
    assert custom['controller'] == 'proposed'
    assert custom['git']
    assert custom['git'] != 'unknown'
    assert 'scenario:' in custom['scenario_yaml']
    assert custom['source'] == 'node_graph'
    assert float(custom['recorder_messages']) == info['message_count']
    assert custom['recorder_missing'] == 'none'
    assert float(custom['recorder_resent_duplicates']) > 0  # the re-sent sample arrived
    assert '/ehs/plant' in custom['params']
    for entry in info['topics_with_message_count']:
        meta = entry['topic_metadata']
        assert meta['type'] == TOPIC_TYPES.get(meta['name'].removeprefix('/ehs/'), meta['type'])
        assert meta['type_description_hash'] == message_definition(meta['type'])[1]
        offered = meta['offered_qos_profiles']
        assert offered, meta['name']
        assert {q['reliability'] for q in offered} == {'reliable'}
        assert {q['durability'] for q in offered} == {'volatile'}

    # rosbags: types, stamps = log times, payloads as sent.
    store = typestore()
    stamps: dict[str, list[int]] = {}
    payload: dict[str, list[float]] = {}
    with Reader(bag) as reader:
        for conn, t_ns, raw in reader.messages():
            msg = store.deserialize_cdr(raw, conn.msgtype)
            assert conn.msgtype == TOPIC_TYPES[conn.topic.removeprefix('/ehs/')]
            if conn.topic == '/clock':
                stamp = msg.clock.sec * 10**9 + msg.clock.nanosec
            elif conn.topic.endswith(('/setpoint', '/diagnostics', '/joint_trajectory')):
                stamp = None  # no sample time (a trajectory's stamp is its start)
            else:
                stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            if stamp is not None:
                assert t_ns == stamp, conn.topic
                stamps.setdefault(conn.topic, []).append(stamp)
            if conn.topic == resolve('valve/command'):
                payload.setdefault(conn.topic, []).append(float(msg.effort[0]))
            if conn.topic == resolve('setpoint'):
                payload.setdefault(conn.topic, []).append(float(msg.data))
    grid = [k * T_NS for k in range(samples)]
    for topic in LOOP_TOPICS:
        assert sorted(stamps[resolve(topic)]) == grid, topic
    assert payload[resolve('valve/command')] == [
        u for _, u in client.sent[contract.TOPIC_VALVE_COMMAND]
    ]
    assert payload[resolve('setpoint')] == [v for _, v in client.sent[contract.TOPIC_SETPOINT]]

    # mcap's reader: profile, schemas with the full definition, channels, time order.
    with open(bag / 'run_0.mcap', 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        for schema in summary.schemas.values():
            assert schema.encoding == 'ros2msg'
            assert schema.data.decode() == message_definition(schema.name)[0]
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            assert set(channel.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
        per_topic: dict[str, int] = {}
        last = -1
        for _schema, channel, message in reader.iter_messages(log_time_order=True):
            assert message.log_time >= last
            last = message.log_time
            per_topic[channel.topic] = per_topic.get(channel.topic, 0) + 1
        assert per_topic == counts
        records = {m.name: m.metadata for m in reader.iter_metadata()}
        assert records['ehs_ppc']['scenario'] == 'case1'
        assert yaml.safe_load(records['rosbag2']['serialized_metadata']) == info


def test_recorder_killed_then_ehs_bag_recover_salvages_the_flushed_part(
    launch, make_node, tmp_path: Path
):
    samples = 3000
    plant, recorder, bag = _start(launch, tmp_path, samples, '-p', 'flush_period:=0.2')
    client = LoopStandIn(make_node('recorder_kill_client'))
    client.wait_graph()
    client.send_setpoints(SETPOINTS)
    client.trigger()
    spin_until(client.spinner, lambda: client.samples >= samples // 2, 60.0, 'half the run')
    # The recorder's next report says how many messages it holds; 0.5 s later (> its
    # flush_period) all of those are in the file, whatever else is still in its memory.
    seen = len(client.recorder_reports)
    spin_until(client.spinner, lambda: len(client.recorder_reports) > seen, 5.0, 'a report')
    held = int(client.recorder_reports[-1]['messages'])
    settle = time.monotonic() + 0.5
    while time.monotonic() < settle:
        client.spinner.spin_once(0.01)
    os.killpg(recorder.pid, signal.SIGKILL)
    killed_at = client.samples
    assert recorder.wait(timeout=10.0) == -signal.SIGKILL
    spin_until(client.spinner, lambda: client.samples >= samples, 60.0, 'the rest of the run')
    assert plant.wait(timeout=20.0) == 0, plant.output
    assert not (bag / 'metadata.yaml').exists()

    found = salvage(bag)
    assert not found.complete
    tool = launch([sys.executable, '-m', 'ehs_workbench.bag.recover', str(bag)], 'ehs_bag_recover')
    assert tool.wait(timeout=60.0) == 0, tool.output
    saved = re.search(r'saved (\d+) messages', tool.output)
    assert saved, tool.output
    out = bag.with_name('run_recovered')
    assert validate(out) == []
    counts = _bag_counts(out)
    encoder = counts.get(resolve('encoder'), 0)
    print(
        f'\nSIGKILL at sample ~{killed_at}: recovered {saved.group(1)} messages '
        f'({encoder} encoder samples of ~{killed_at}; the recorder held {held} messages '
        f'0.5 s before the kill); {found.good_bytes} of {found.size} bytes kept; '
        f'{found.stop_reason}'
    )
    # Everything the recorder had flushed is back; the kill only cost the unflushed tail.
    assert int(saved.group(1)) == len(found.messages)
    assert int(saved.group(1)) >= held > 0
    assert encoder > 0.5 * killed_at, 'most of the published samples'
    assert counts[resolve('setpoint')] == SETPOINTS
    custom = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information'][
        'custom_data'
    ]
    assert custom['scenario'] == 'case1'
    assert custom['recovered_from'].endswith('run_0.mcap')
    # A recovered bag is complete: recovering it again finds nothing to do.
    again, info = recover(out, tmp_path / 'again')
    assert again.complete
    assert info['message_count'] == int(saved.group(1))


def test_bad_recorder_parameter_exits_2_with_one_line(launch, tmp_path: Path):
    recorder = launch(
        node_command(RECORDER, '-p', f'bag_dir:={tmp_path}', '-p', 'compression:=gzip'),
        'recorder',
    )
    assert recorder.wait(timeout=20.0) == 2, recorder.output
    lines = [line for line in recorder.output.splitlines() if line.strip()]
    assert len(lines) == 1, recorder.output
    assert 'compression' in lines[0], recorder.output
    assert not list(tmp_path.glob('*/*.mcap'))


_LOOP_NODES = (
    'ehs_observers.estimator_node',
    'ehs_planner.planner_node',
    'ehs_controller.controller_node',
)


@pytest.mark.slow
@pytest.mark.skipif(
    any(importlib.util.find_spec(m) is None for m in _LOOP_NODES),
    reason='the loop nodes are not there yet',
)
def test_launcher_records_the_run_and_the_bag_gives_its_metrics(launch, tmp_path: Path):
    """The full graph: ehs_launch records a bag whose metrics are the launcher's own."""
    from ehs_workbench.analyze import analyze

    out = tmp_path / 'launch.json'
    options = ['--scenario', 'case1', '--controller', 'proposed', '--duration', '2.0']
    options += ['--bag-dir', str(tmp_path / 'bags'), '--json', str(out)]
    launcher = launch([sys.executable, '-m', 'ehs_bringup.launcher', *options], 'ehs_launch')
    assert launcher.wait(timeout=240.0) == 0, launcher.output
    assert 'all 2000 samples of every loop topic recorded' in launcher.output
    bags = sorted((tmp_path / 'bags').iterdir())
    assert len(bags) == 1, bags
    # The bag says how to run it again (the command line as given) and how long it ran.
    custom = read_metadata(bags[0])['custom_data']
    checkout, command = custom['repeat'].split(' && ')
    assert checkout == f'git checkout {custom["git"].removesuffix("-dirty")}'
    assert shlex.split(command) == ['ehs_launch', *options]
    assert float(custom['duration']) == 2.0
    assert bags[0].name.startswith('case1_proposed_'), bags
    assert validate(bags[0]) == []
    counts = _bag_counts(bags[0])
    for topic in LOOP_TOPICS:
        assert counts[resolve(topic)] == 2000, topic
    _runs, doc = analyze([bags[0]])
    live = yaml.safe_load(out.read_text())['case1']['proposed']
    ours = doc['case1']['proposed']
    for key in ('Me', 'mu', 'sigma', 'Me_raw', 'funnel_max_ratio', 'peak_u', 'overshoot'):
        assert ours[key] == pytest.approx(live[key], rel=1e-12, abs=1e-15), key
