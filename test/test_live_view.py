# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The live view as the Foxglove app sees it: ``ehs_launch --foxglove`` and a WebSocket client.

One recorded lockstep run of 8 s (real processes over Fast DDS, a private domain, a free
port) with ``--foxglove 0 --foxglove-control``, once for each way of serving the view: from
the recorder's process, fed by what it records (the default with a recorder), and in a
process of its own with DDS readers (``--foxglove-process``; what ``--no-record`` runs). A
client written here with ``websockets`` speaks the Foxglove WebSocket protocol (subprotocol
``foxglove.sdk.v1``: JSON control messages, binary message data ``0x01 | subscription u32 |
timestamp u64 | payload``) and checks that

- the view is served the way asked: from the recorder, no node ``live_view`` has a
  subscription on the graph while the client is subscribed to every channel (the
  recorder's are seen at the same time); in its own process, ``live_view`` subscribes;

- every topic of the contract is advertised once, with its ``ros2msg`` schema (the text
  rosbag2 stores for that type) and message encoding ``cdr``;
- after subscribing, the messages of every stamped topic arrive, decimated by the view's
  default 100 Hz forwarding tick (the newest sample of each topic per tick: at most 150
  within any second of the client's time, where every message would be the loop's
  500-1000 steps/s), in strictly increasing stamp order with no
  sample twice, decode with rosbags' Jazzy typestore, and are byte for byte and value for
  value the messages the recorder's bag holds at the same stamps (the message timestamp is
  the header stamp, as in the bag);
- a setpoint beyond the soft position limits is refused with the reason, and a setpoint
  inside them moves the raw reference to that value exactly;
- a parameter value the planner's own check refuses (``v_max := 0.0``, a closed ROS range but
  an open end in the field) is refused with the node's reason, and the value stays; a valid
  change of a controller gain is taken; the parameter list holds the run-time parameters only.

Also: a recorder hosting a view with a bad parameter stops at start (exit 2, the reason, no
bag); and without ROS: the launcher refuses ``--foxglove-control`` with a hardware actuator
unless ``hardware`` is given, the recorder's command carries the view's parameters to it
(and none that rcl would take for a remapping), the view's thread leaves a real-time
scheduling class while the host's threads keep theirs, and the setpoint checks.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
import yaml

from ehs_bringup.live_view import (
    HOST_OPTION,
    add_arguments,
    check_setpoint,
    decode_setpoint,
    hosted_command,
    hosted_parameters,
    launch_command,
    launch_parameters,
)
from ehs_runtime.errors import ParameterError
from ehs_workbench.bag.reader import find_bags
from ehs_workbench.scenario import scenario_path

NS = 1_000_000_000
TOPICS = {
    '/ehs/encoder': 'sensor_msgs/msg/JointState',
    '/ehs/pressure/a': 'sensor_msgs/msg/FluidPressure',
    '/ehs/pressure/b': 'sensor_msgs/msg/FluidPressure',
    '/ehs/valve/command': 'sensor_msgs/msg/JointState',
    '/ehs/valve/applied': 'sensor_msgs/msg/JointState',
    '/ehs/reference/raw': 'trajectory_msgs/msg/JointTrajectory',
    '/ehs/reference/planned': 'trajectory_msgs/msg/JointTrajectory',
    '/ehs/setpoint': 'std_msgs/msg/Float64',
    '/ehs/estimate': 'sensor_msgs/msg/JointState',
    '/ehs/sim/truth': 'sensor_msgs/msg/JointState',
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/ehs/joint_trajectory': 'trajectory_msgs/msg/JointTrajectory',
    '/ehs/joint_trajectory/state': 'sensor_msgs/msg/JointState',
}
#: Only when a user sends something (no message in this run).
USER = ('/ehs/setpoint', '/ehs/joint_trajectory', '/ehs/joint_trajectory/state')
STAMPED = [t for t in TOPICS if t not in (*USER, '/diagnostics')]
SETPOINT = 0.2  # [rad], inside the default soft limits ±π
#: [s] simulated: several seconds of wall time in lockstep, long enough for the client once
#: the first samples are there (it connects before time starts).
DURATION = 8.0
#: The live view's default max_rate (config/live_view.yaml): it forwards the newest message
#: of each topic 100 times per second of wall time.
RATE_HZ = 100.0
OUTSIDE = 10.0  # [rad], beyond them


def _store() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _values(store: Any, msgtype: str, raw: bytes) -> Any:
    """The numbers and names of a decoded message, as plain Python."""
    msg = store.deserialize_cdr(raw, msgtype)
    if msgtype == 'sensor_msgs/msg/JointState':
        return (
            list(msg.name),
            *(list(map(float, a)) for a in (msg.position, msg.velocity, msg.effort)),
        )
    if msgtype == 'sensor_msgs/msg/FluidPressure':
        return (msg.header.frame_id, float(msg.fluid_pressure), float(msg.variance))
    if msgtype == 'trajectory_msgs/msg/JointTrajectory':
        p = msg.points[0]
        return (
            list(msg.joint_names),
            *(list(map(float, a)) for a in (p.positions, p.velocities, p.accelerations)),
        )
    if msgtype == 'rosgraph_msgs/msg/Clock':
        return (msg.clock.sec, msg.clock.nanosec)
    raise AssertionError(msgtype)


def _most_in_a_second(times: list[float]) -> int:
    """The largest number of the (sorted) ``times`` [s] within any one second."""
    most, first = 0, 0
    for last, t in enumerate(times):
        while t - times[first] >= 1.0:
            first += 1
        most = max(most, last - first + 1)
    return most


def _stamp(store: Any, msgtype: str, raw: bytes) -> int:
    msg = store.deserialize_cdr(raw, msgtype)
    stamp = msg.clock if msgtype == 'rosgraph_msgs/msg/Clock' else msg.header.stamp
    return stamp.sec * NS + stamp.nanosec


# -- the client ------------------------------------------------------------------------


class Session:
    """What one client saw: channels, messages per topic, status and parameter replies."""

    def __init__(self) -> None:
        self.server_info: dict[str, Any] = {}
        self.channels: dict[int, dict[str, Any]] = {}
        self.messages: dict[str, list[tuple[int, bytes]]] = {t: [] for t in TOPICS}
        self.statuses: list[dict[str, Any]] = []
        self.parameter_replies: dict[str, list[dict[str, Any]]] = {}
        self.times: list[int] = []
        self.subscription_topic: dict[int, str] = {}
        self.arrivals: dict[str, list[float]] = {t: [] for t in TOPICS}  # time.monotonic()
        self.graph: set[str] = set()  # nodes subscribed to /ehs/encoder, seen mid-run


async def _receive(ws: Any, session: Session) -> None:
    async for frame in ws:
        if isinstance(frame, bytes):
            if frame[0] == 0x01:
                sub, timestamp = struct.unpack_from('<IQ', frame, 1)
                topic = session.subscription_topic[sub]
                session.messages[topic].append((timestamp, frame[13:]))
                session.arrivals[topic].append(time.monotonic())
            elif frame[0] == 0x02:
                session.times.append(struct.unpack_from('<Q', frame, 1)[0])
            continue
        doc = json.loads(frame)
        op = doc['op']
        if op == 'serverInfo':
            session.server_info = doc
        elif op == 'advertise':
            for channel in doc['channels']:
                session.channels[channel['id']] = channel
        elif op == 'status':
            session.statuses.append(doc)
        elif op == 'parameterValues':
            session.parameter_replies[doc.get('id', '')] = doc['parameters']


async def _until(predicate: Any, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out waiting for {what}')
        await asyncio.sleep(0.02)


def _raw_reference_values(session: Session, store: Any) -> list[float]:
    return [
        float(store.deserialize_cdr(raw, TOPICS['/ehs/reference/raw']).points[0].positions[0])
        for _, raw in session.messages['/ehs/reference/raw']
    ]


#: How the graph lists a subscription whose node discovery has not named yet.
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'


def _discovered(names: set[str], expect: frozenset[str]) -> bool:
    """Every expected node is there and no subscriber is still unnamed (on a loaded machine
    a node's name comes after its subscription)."""
    return expect <= names and UNKNOWN_NODE not in names


def _subscriber_nodes(node: Any, topic: str) -> set[str]:
    """Names of the nodes with a subscription on ``topic``, as the graph lists them."""
    return {info.node_name for info in node.get_subscriptions_info_by_topic(topic)}


async def _client(
    port: int, session: Session, graph: Any = None, expect: frozenset[str] = frozenset()
) -> None:
    """The client's session; with ``graph`` (a node), also the subscribers of the encoder
    once the client is subscribed, the setpoint is through, and the graph names ``expect``
    and every other subscriber (``session.graph``)."""
    import websockets

    store = _store()
    async with websockets.connect(
        f'ws://127.0.0.1:{port}', subprotocols=['foxglove.sdk.v1'], max_size=None
    ) as ws:
        assert ws.subprotocol == 'foxglove.sdk.v1'
        receiver = asyncio.create_task(_receive(ws, session))
        await _until(lambda: len(session.channels) >= len(TOPICS), 20.0, 'every channel')
        subscriptions = []
        for n, (channel_id, channel) in enumerate(sorted(session.channels.items())):
            session.subscription_topic[n] = channel['topic']
            subscriptions.append({'id': n, 'channelId': channel_id})
        await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subscriptions}))
        # Time has started and passed the case-1 step (0.25 s) once the reference is there.
        await _until(
            lambda: any(v > 0.3 for v in _raw_reference_values(session, store)[-5:]),
            60.0,
            'the raw reference after the step',
        )
        await ws.send(
            json.dumps(
                {
                    'op': 'advertise',
                    'channels': [
                        {
                            'id': 1,
                            'topic': '/ehs/setpoint',
                            'encoding': 'cdr',
                            'schemaName': 'std_msgs/msg/Float64',
                        }
                    ],
                }
            )
        )
        Float64 = store.types['std_msgs/msg/Float64']
        for value in (OUTSIDE, SETPOINT):
            payload = store.serialize_cdr(Float64(data=value), 'std_msgs/msg/Float64')
            await ws.send(b'\x01' + struct.pack('<I', 1) + bytes(payload))
        await _until(
            lambda: SETPOINT in _raw_reference_values(session, store), 20.0, 'the setpoint'
        )
        if graph is not None:  # every subscription is in place; wait for discovery to name it
            await _until(
                lambda: _discovered(_subscriber_nodes(graph, '/ehs/encoder'), expect),
                20.0,
                f'the subscriptions of {", ".join(sorted(expect))} named on the graph',
            )
            session.graph = _subscriber_nodes(graph, '/ehs/encoder')
        for request_id, name, value in (
            ('bad', '/ehs/planner.v_max', 0.0),
            ('good', '/ehs/controller.k1', 300.0),
        ):
            await ws.send(
                json.dumps(
                    {
                        'op': 'setParameters',
                        'id': request_id,
                        'parameters': [{'name': name, 'value': value, 'type': 'float64'}],
                    }
                )
            )
        await ws.send(json.dumps({'op': 'getParameters', 'id': 'all', 'parameterNames': []}))
        await _until(
            lambda: {'bad', 'good', 'all'} <= set(session.parameter_replies),
            20.0,
            'the parameter replies',
        )
        count = len(session.messages['/ehs/encoder'])
        await _until(lambda: len(session.messages['/ehs/encoder']) > count + 20, 20.0, 'more')
        receiver.cancel()


# -- the test --------------------------------------------------------------------------


def _scenario(tmp_path: Path) -> Path:
    data = yaml.safe_load(scenario_path('case1').read_text())
    body = data['scenario']
    body['name'] = 'case1_live'
    body['duration'] = DURATION
    body['reference']['time'] = 0.25
    body['metrics'] = {'windows': [[0.0, 1.0]]}
    path = tmp_path / 'case1_live.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.ros
@pytest.mark.parametrize('hosting', ['recorder', 'process'])
def test_foxglove_client_sees_the_bag_and_controls_the_run(
    launch, make_node, tmp_path: Path, hosting: str
):
    bag_dir = tmp_path / 'bags'
    scenario = _scenario(tmp_path)
    args = f'--controller proposed --bag-dir {bag_dir} --foxglove 0 --foxglove-control'
    if hosting == 'process':
        args += ' --foxglove-process'
    command = [sys.executable, '-m', 'ehs_bringup.launcher', '--scenario', str(scenario)]
    proc = launch(command + args.split(), 'launch')
    line = proc.wait_for_line(r'\[(\w+)\].*live view on ws://127\.0\.0\.1:(\d+) \((.*)\)', 60.0)
    port = int(line.group(2))
    session = Session()
    graph = make_node('live_view_test_graph')
    expect = frozenset({'recorder', 'live_view'} if hosting == 'process' else {'recorder'})
    asyncio.run(asyncio.wait_for(_client(port, session, graph, expect), 90.0))
    assert proc.wait(timeout=120.0) == 0, proc.output
    samples = round(DURATION * 1000)
    assert f'all {samples} samples of every loop topic recorded' in proc.output

    # Served the way asked: from what the recorder takes (no reader of its own), or by a
    # process with its own readers.
    if hosting == 'recorder':
        assert line.group(1) == 'recorder', line.group(0)
        assert 'fed by the recorder' in line.group(3), line.group(0)
        assert 'live_view' not in session.graph, session.graph
    else:
        assert line.group(1) == 'live_view', line.group(0)
        assert 'own DDS readers' in line.group(3), line.group(0)
        assert 'live_view' in session.graph, session.graph
    assert 'recorder' in session.graph

    # Server and channels: every topic once, its rosbag2 schema, raw CDR.
    info = session.server_info
    assert {'clientPublish', 'parameters', 'time'} <= set(info['capabilities'])
    assert 'cdr' in info['supportedEncodings']
    store = _store()
    advertised = {c['topic']: c for c in session.channels.values()}
    assert sorted(advertised) == sorted(TOPICS)
    assert len(session.channels) == len(TOPICS)
    for topic, msgtype in TOPICS.items():
        channel = advertised[topic]
        assert channel['encoding'] == 'cdr'
        assert channel['schemaName'] == msgtype
        assert channel['schemaEncoding'] == 'ros2msg'
        assert channel['schema'] == store.generate_msgdef(msgtype, ros_version=2)[0]

    # Messages: every stamped topic arrived; each equals the bag's at the same stamp.
    bags = find_bags([bag_dir])
    assert len(bags) == 1, bags
    from rosbags.rosbag2 import Reader

    recorded: dict[tuple[str, int], bytes] = {}
    with Reader(bags[0]) as reader:
        for connection, log_time, raw in reader.messages():
            if connection.topic in STAMPED:
                recorded[(connection.topic, log_time)] = bytes(raw)
    for topic in STAMPED:
        received = session.messages[topic]
        assert len(received) > 20, f'{topic}: {len(received)} messages'
        # At most one message per topic and tick: in any second of the client's time no more
        # than RATE_HZ, with room for the client (Python, on the same loaded cores) taking
        # them in bursts. Forwarding every message would come at the loop's rate, far above.
        most = _most_in_a_second(session.arrivals[topic])
        assert most <= 1.5 * RATE_HZ, f'{topic}: {most} messages within a second'
        stamps = [timestamp for timestamp, _ in received]
        assert stamps == sorted(set(stamps)), f'{topic}: newer samples only, none twice'
        msgtype = TOPICS[topic]
        for timestamp, raw in received:
            assert _stamp(store, msgtype, raw) == timestamp, topic
            in_bag = recorded.get((topic, timestamp))
            assert in_bag is not None, f'{topic} at {timestamp} ns is not in the bag'
            assert _values(store, msgtype, raw) == _values(store, msgtype, in_bag), topic
            assert raw == in_bag, topic
    assert session.messages['/diagnostics'], 'diagnostics are served too'
    assert session.times, 'the server sends its time'
    assert max(session.times) > 0.3 * NS, 'server time is sample time'

    # Setpoints: the one beyond the soft limits refused with the reason, the other taken.
    reference = _raw_reference_values(session, store)
    assert SETPOINT in reference
    assert OUTSIDE not in reference
    messages = [s['message'] for s in session.statuses if s['level'] == 2]
    assert any('10 rad is outside the soft position limits' in m for m in messages), messages

    # Parameters: the planner's own check refuses v_max = 0 (open end), the value stays.
    assert any(
        'v_max' in m and 'must be a number in (0, inf)' in m and 'refused' in m for m in messages
    ), messages
    bad = {p['name']: p['value'] for p in session.parameter_replies['bad']}
    assert bad == {'/ehs/planner.v_max': 30.0}
    good = {p['name']: p['value'] for p in session.parameter_replies['good']}
    assert good == {'/ehs/controller.k1': 300.0}
    names = {p['name'] for p in session.parameter_replies['all']}
    assert {'/ehs/planner.v_max', '/ehs/controller.k1', '/ehs/plant.disturbance.enabled'} <= names
    assert '/ehs/planner.period' not in names, 'read-only parameters are not offered'
    assert not any(n.startswith('/ehs/estimator.') for n in names), 'no run-time ones there'
    assert 'setpoint 0.2 rad from a Foxglove client' in proc.output


@pytest.mark.ros
def test_recorder_with_a_bad_live_view_parameter_stops_at_start(ros_env, tmp_path: Path):
    bag_dir = tmp_path / 'bags'
    command = [sys.executable, '-m', 'ehs_bringup.recorder_node', HOST_OPTION, 'port=70000']
    command += ['--ros-args', '-r', '__ns:=/ehs', '-p', f'bag_dir:={bag_dir}']
    done = subprocess.run(command, env=ros_env.env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    assert "parameter 'port'" in done.stderr, done.stderr
    assert '65535' in done.stderr, done.stderr
    assert not bag_dir.exists() or not any(bag_dir.iterdir()), 'no bag'


# -- without ROS ---------------------------------------------------------------------------


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return parser.parse_args(argv)


def test_launcher_refuses_control_with_hardware_unless_explicit():
    sim, board = 'ehs_plant.plant_node', 'ehs_plant.some_hardware_driver'
    assert launch_command(_args(), sim) is None
    command = launch_command(_args('--foxglove'), sim)
    assert command is not None
    assert 'port:=8765' in command
    assert 'control:=none' in command
    assert 'host:=127.0.0.1' in command
    assert 'control:=sim' in launch_command(_args('--foxglove', '0', '--foxglove-control'), sim)
    with pytest.raises(ParameterError, match='hardware'):
        launch_command(_args('--foxglove', '--foxglove-control'), board)
    explicit = launch_command(_args('--foxglove', '--foxglove-control', 'hardware'), board)
    assert explicit is not None
    assert 'control:=hardware' in explicit
    assert 'actuator:=hardware' in explicit
    assert 'control:=none' in launch_command(_args('--foxglove'), board), 'viewing is fine'
    with pytest.raises(ParameterError, match='needs --foxglove'):
        launch_command(_args('--foxglove-control'), sim)
    assert 'max_rate:=0.0' in launch_command(_args('--foxglove', '--foxglove-max-rate', '0'), sim)
    with pytest.raises(ParameterError, match='max-rate'):
        launch_command(_args('--foxglove', '--foxglove-max-rate', '-1'), sim)


def test_recorder_command_carries_the_live_view_parameters():
    parameters = launch_parameters(
        _args('--foxglove', '0', '--foxglove-max-rate', '50', '--foxglove-control'),
        'ehs_plant.plant_node',
    )
    assert parameters is not None
    recorder = [sys.executable, '-m', 'ehs_bringup.recorder_node', '--ros-args', '-p', 'a:=1']
    command = hosted_command(recorder, parameters)
    ros = command.index('--ros-args')
    assert command[ros:] == recorder[3:], 'the ROS arguments are unchanged'
    own = command[3:ros]
    assert own[0] == HOST_OPTION
    # rcl reads `name:=value` outside --ros-args as a (deprecated) remapping rule
    assert not any(':=' in word for word in own), own
    assert hosted_parameters(command[1:]) == [
        'port:=0',
        'host:=127.0.0.1',
        'control:=sim',
        'actuator:=sim',
        'max_rate:=50.0',
    ]
    assert hosted_parameters(recorder[1:]) is None
    with pytest.raises(ParameterError, match='needs --foxglove'):
        launch_parameters(_args('--foxglove-process'), 'ehs_plant.plant_node')


def _policy_and_nice(tid: int) -> tuple[int, int]:
    return os.sched_getscheduler(tid), os.getpriority(os.PRIO_PROCESS, tid)


def test_live_view_thread_leaves_the_hosts_real_time_class():
    from ehs_bringup.live_view_priority import lower_thread_priority

    seen: dict[str, Any] = {}

    def host() -> None:  # a real-time recorder's thread (SCHED_FIFO via chrt)
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        except PermissionError:
            seen['skip'] = True
            return
        seen['host'] = threading.get_native_id()
        seen['host_before'] = _policy_and_nice(seen['host'])

        def view() -> None:
            seen['nice'] = lower_thread_priority(19)
            seen['view'] = _policy_and_nice(threading.get_native_id())
            started = threading.Thread(  # the SDK's threads start from the view's thread
                target=lambda: seen.update(server=_policy_and_nice(threading.get_native_id()))
            )
            started.start()
            started.join()

        thread = threading.Thread(target=view)
        thread.start()
        thread.join()
        seen['host_after'] = _policy_and_nice(seen['host'])

    thread = threading.Thread(target=host)
    thread.start()
    thread.join()
    if seen.get('skip'):
        pytest.skip('SCHED_FIFO not permitted here')
    assert seen['nice'] == 19
    assert seen['view'] == (os.SCHED_OTHER, 19)
    assert seen['server'] == (os.SCHED_OTHER, 19), 'inherited'
    assert seen['host_before'][0] == os.SCHED_FIFO
    assert seen['host_after'] == seen['host_before'], 'the host keeps its class and niceness'


def test_setpoint_checks():
    assert check_setpoint(0.5, -1.0, 1.0) == ''
    assert check_setpoint(-1.0, -1.0, 1.0) == ''
    assert 'outside' in check_setpoint(1.5, -1.0, 1.0)
    assert 'finite' in check_setpoint(math.nan, -1.0, 1.0)
    assert 'finite' in check_setpoint(math.inf, -1.0, 1.0)
    cdr = b'\x00\x01\x00\x00' + struct.pack('<d', 0.25)
    assert decode_setpoint(cdr, 'cdr') == 0.25
    assert decode_setpoint(b'{"data": 2}', 'json') == 2.0
    for bad, encoding in ((b'{"data": true}', 'json'), (b'[1]', 'json'), (b'x', 'protobuf')):
        with pytest.raises(ValueError, match=r'Float64|encoding|JSON'):
            decode_setpoint(bad, encoding)


_NUMBERS = {'float32', 'float64', 'int8', 'int16', 'int32', 'int64', 'uint8', 'uint16', 'uint32'}


def _field_type(store: Any, msgtype: str, path: str) -> str:
    """The base type a Foxglove message path (``points[0].positions[0]``) names in
    ``msgtype``, from rosbags' message definitions; raises if a step does not exist."""
    from rosbags.interfaces import Nodetype

    kind: Any = (Nodetype.NAME, msgtype)
    for step in path.split('.'):
        name, _, index = step.partition('[')
        assert kind[0] == Nodetype.NAME, f'{path}: {name} inside a {kind}'
        fields = dict(store.get_msgdef(kind[1]).fields)
        assert name in fields, f'{path}: {kind[1]} has no field {name!r}'
        kind = fields[name]
        if index:
            assert kind[0] in (Nodetype.ARRAY, Nodetype.SEQUENCE), f'{path}: {name} is no array'
            kind = kind[1][0]
    assert kind[0] == Nodetype.BASE, f'{path} is not a number'
    return str(kind[1][0])


def test_shipped_layout_is_the_generated_one_and_names_only_contract_topics():
    import re

    from ehs_bringup.live_layout import layout_json

    shipped = Path(__file__).resolve().parents[1] / 'ehs_bringup/config/foxglove/ehs_layout.json'
    text = shipped.read_text(encoding='utf-8')
    assert text == layout_json(), 'stale layout: run python -m ehs_bringup.live_layout'
    doc = json.loads(text)
    scripts = doc['userScripts']
    outputs = set()
    for script in scripts.values():
        source = script['sourceCode']
        outputs.add(re.search(r'export const output = "([^"]+)"', source).group(1))
        inputs = json.loads(re.search(r'export const inputs = (\[[^\]]*\])', source).group(1))
        assert set(inputs) <= set(TOPICS), inputs

    def values(node: Any) -> list[str]:
        if isinstance(node, dict):
            found = (
                [node['value']]
                if isinstance(node.get('value'), str) and 'paths' not in node
                else []
            )
            return found + [v for child in node.values() for v in values(child)]
        if isinstance(node, list):
            return [v for child in node for v in values(child)]
        return []

    series = [v for v in values(doc['content']) if v.startswith('/') and '.' in v]
    assert len(series) >= 15, series
    store = _store()
    sources = [script['sourceCode'] for script in scripts.values()]
    for value in series:
        topic, path = value.split('.', 1)
        assert topic in TOPICS or topic in outputs, value
        if topic in TOPICS:  # the path names a number in the topic's message definition
            assert _field_type(store, TOPICS[topic], path) in _NUMBERS, value
        else:  # a script's output: the field is one the script writes
            source = next(code for code in sources if f'"{topic}"' in code)
            assert re.search(rf'\b{path}:', source), value
    # Estimates against truth by label, not by position: x2_hat is estimate[2], x2 truth[1].
    assert '/ehs/estimate.position[2]' in series
    assert '/ehs/sim/truth.position[1]' in series
