# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The composed container's in-process delivery (ehs_runtime.intra_process), over real
DDS: a chain of nodes on one bus runs within one ``spin_once`` without DDS between them,
the DDS publications for the other readers go out after the chain, in order, and a
publication made outside the spin loop (a node's safe state at exit) goes out at once."""

from __future__ import annotations

import time

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from ehs_runtime import wire
from ehs_runtime.intra_process import IntraProcessBus, raw_publication
from ehs_runtime.spinner import Spinner

pytestmark = pytest.mark.ros

QOS = 100


def _value(buf: bytes) -> float:
    return float(deserialize_message(buf, Float64).data)


def _taken(sub) -> list[float]:
    out = []
    while (taken := sub.handle.take_message(Float64, True)) is not None:
        out.append(_value(taken[0]))
    return out


def test_a_chain_runs_in_process_and_dds_follows_it(make_node) -> None:
    """actuator → sensors → relay → command → actuator, on one bus; an observer node beside
    them (not on the bus) reads both topics over DDS."""
    actuator, relay, observer = (make_node(f'intra_{n}') for n in ('actuator', 'relay', 'obs'))
    sensors_pub = raw_publication(actuator, actuator.create_publisher(Float64, 'sensors', QOS))
    command_pub = raw_publication(relay, relay.create_publisher(Float64, 'command', QOS))
    seen_sensors = observer.create_subscription(Float64, 'sensors', lambda _b: None, QOS, raw=True)
    seen_commands = observer.create_subscription(
        Float64, 'command', lambda _b: None, QOS, raw=True
    )
    commands: list[float] = []
    on_the_wire_during_the_chain: list[list[float]] = []

    def on_sensors(buf: bytes) -> None:
        command_pub(serialize_message(Float64(data=-_value(buf))))

    def on_command(buf: bytes) -> None:
        commands.append(_value(buf))
        # Fast DDS hands a publication to a reader of the same process at once: had the
        # bus not held them, the observer's readers would hold them now.
        on_the_wire_during_the_chain.append(_taken(seen_sensors) + _taken(seen_commands))

    relay.create_subscription(Float64, 'sensors', on_sensors, QOS, raw=True)
    actuator.create_subscription(Float64, 'command', on_command, QOS, raw=True)
    nodes = [actuator, relay]
    bus = IntraProcessBus(nodes)
    assert bus.topics == ('/ehs/command', '/ehs/sensors')
    # The bus stands in for the nodes' own DDS subscriptions: only the observer's remain.
    assert [s.topic_name for n in nodes for s in n.subscriptions] == []
    assert actuator.count_subscribers('sensors') == 1
    assert sensors_pub.subscription_count() == 2  # the observer and the relay

    deadline = time.monotonic() + 10.0
    while sensors_pub.publisher.get_subscription_count() < 1 or (
        command_pub.publisher.get_subscription_count() < 1
    ):
        assert time.monotonic() < deadline, 'the observer never matched'
        time.sleep(0.01)
    sample = {'next': 1.0}

    def on_sample() -> None:  # the board's sample, as the actuator's guard condition
        sensors_pub(serialize_message(Float64(data=sample['next'])))
        sample['next'] += 1.0

    wake = actuator.create_guard_condition(on_sample)
    spinner = Spinner(nodes, drain=True, bus=bus)
    for k in range(3):
        wake.trigger()
        spinner.spin_once(1.0)
        # One spin: the whole chain ran, nothing reached DDS while it did, all of it after.
        assert commands == [-(i + 1.0) for i in range(k + 1)]
        assert on_the_wire_during_the_chain[-1] == []
        assert _taken(seen_sensors) == [k + 1.0]
        assert _taken(seen_commands) == [-(k + 1.0)]
    assert bus.delivered == 6

    # Outside the spin loop (a safe state at exit): on the wire at once; the nodes of the
    # process get it at the next spin.
    sensors_pub(serialize_message(Float64(data=0.0)))
    deadline = time.monotonic() + 5.0
    got: list[float] = []
    while not got and time.monotonic() < deadline:
        got = _taken(seen_sensors)
    assert got == [0.0]
    assert commands[-1] == -3.0
    spinner.spin_once(0.1)
    assert commands[-1] == -0.0
    spinner.shutdown()


def test_a_topic_taken_only_by_another_process_is_not_routed(make_node) -> None:
    """A publication with no reader on the bus goes straight to DDS, inside the spin too."""
    node, observer = make_node('intra_lone'), make_node('intra_lone_obs')
    pub = raw_publication(node, node.create_publisher(Float64, 'lone', QOS))
    seen = observer.create_subscription(Float64, 'lone', lambda _b: None, QOS, raw=True)
    on_the_wire: list[list[float]] = []

    def on_tick() -> None:
        pub(serialize_message(Float64(data=7.0)))
        on_the_wire.append(_taken(seen))

    wake = node.create_guard_condition(on_tick)
    deadline = time.monotonic() + 10.0
    while pub.publisher.get_subscription_count() < 1:
        assert time.monotonic() < deadline, 'the observer never matched'
        time.sleep(0.01)
    bus = IntraProcessBus([node])
    assert bus.topics == ()
    spinner = Spinner([node], drain=True, bus=bus)
    wake.trigger()
    spinner.spin_once(1.0)
    assert on_the_wire == [[7.0]]
    spinner.shutdown()


def test_an_off_path_publication_waits_for_the_end_of_the_turn(make_node) -> None:
    """An off-path publication (a tool's topic no loop node reads, such as joint_states) is
    held like a routed one although no node of the process reads it: it reaches DDS after
    the turn, and a late turn (``flush(skip_dds=True)``) skips and counts it."""
    node, observer = make_node('intra_tool'), make_node('intra_tool_obs')
    pub = raw_publication(node, node.create_publisher(Float64, 'tool', QOS), off_path=True)
    seen = observer.create_subscription(Float64, 'tool', lambda _b: None, QOS, raw=True)
    on_the_wire: list[list[float]] = []

    def on_tick() -> None:
        pub(serialize_message(Float64(data=3.0)))
        time.sleep(0.05)  # had it gone out, the observer's reader would hold it by now
        on_the_wire.append(_taken(seen))

    wake = node.create_guard_condition(on_tick)
    deadline = time.monotonic() + 10.0
    while pub.publisher.get_subscription_count() < 1:
        assert time.monotonic() < deadline, 'the observer never matched'
        time.sleep(0.01)
    bus = IntraProcessBus([node])
    assert bus.topics == ()
    spinner = Spinner([node], drain=True, bus=bus)
    wake.trigger()
    spinner.spin_once(1.0)
    assert on_the_wire == [[]]
    deadline = time.monotonic() + 5.0
    got: list[float] = []
    while not got and time.monotonic() < deadline:
        got = _taken(seen)
    assert got == [3.0]
    bus.holding = True  # a turn, as the direct loop runs it, that ends late
    pub(serialize_message(Float64(data=4.0)))
    bus.flush(skip_dds=True)
    bus.holding = False
    assert bus.skipped == 1
    time.sleep(0.05)
    assert _taken(seen) == []
    spinner.shutdown()


def test_a_message_reaches_its_decoding_readers_as_fields_and_dds_as_bytes(make_node) -> None:
    """A publication with an encoder (RawPublication.message): a reader here that decodes it
    with the encoder's reader gets the fields, not bytes (it reads nothing); any other reader
    here gets the bytes; the DDS readers get the same bytes after the turn."""
    source, sink, observer = (make_node(f'fields_{n}') for n in ('source', 'sink', 'obs'))
    encoder = wire.JointStateEncoder(['j'], 'effort')
    pub = raw_publication(source, source.create_publisher(JointState, 'fields', QOS))
    seen = observer.create_subscription(JointState, 'fields', lambda _b: None, QOS, raw=True)
    got: dict[str, list] = {'fields': [], 'bytes': []}

    class Counting(wire.Decoded):
        calls = 0

        def __call__(self, buf: bytes) -> None:  # the bytes read: not wanted here
            self.calls += 1
            super().__call__(buf)

    decoding = Counting(wire.read_joint_state, got['fields'].append, lambda: None)
    sink.create_subscription(JointState, 'fields', decoding, QOS, raw=True)
    sink.create_subscription(JointState, 'fields', got['bytes'].append, QOS, raw=True)
    bus = IntraProcessBus([source, sink])
    assert bus.topics == ('/ehs/fields',)
    deadline = time.monotonic() + 10.0
    while pub.publisher.get_subscription_count() < 1:
        assert time.monotonic() < deadline, 'the observer never matched'
        time.sleep(0.01)
    bus.holding = True
    buf = pub.message(encoder, 1_000_000, 2.5)
    bus.deliver(time.monotonic_ns() + 10**9)
    assert got['fields'] == [(1_000_000, [b'j'], (), (), (2.5,))]
    assert decoding.calls == 0
    assert got['bytes'] == [buf]
    assert wire.read_joint_state(buf) == got['fields'][0]
    # an encoder whose own fields failed their self-check: its bytes read once, here
    encoder.fast_fields = False
    slow = pub.message(encoder, 2_000_000, -1.0)
    bus.deliver(time.monotonic_ns() + 10**9)
    assert got['fields'][1] == (2_000_000, [b'j'], (), (), (-1.0,))
    assert got['bytes'][1] == slow
    assert decoding.calls == 0
    bus.flush()
    bus.holding = False
    deadline = time.monotonic() + 5.0
    while (taken := seen.handle.take_message(JointState, True)) is None:
        assert time.monotonic() < deadline, 'no DDS publication'
        time.sleep(0.01)
    assert taken[0] == buf
    while (taken := seen.handle.take_message(JointState, True)) is None:
        assert time.monotonic() < deadline + 5.0, 'no second DDS publication'
        time.sleep(0.01)
    assert taken[0] == slow
