# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The CDR codec of :mod:`ehs_runtime.wire` against rclpy's own (de)serialization.

Round trips both ways for random contents (large and negative stamps, negative numbers, NaN
and infinities compared bit for bit, several names, empty arrays): what the encoders write
deserializes through rclpy to the message rclpy builds, and what rclpy serializes reads back
here. Malformed input (every truncation, a missing NUL, a count past the end, garbage) raises
:class:`~ehs_runtime.wire.MalformedMessageError`; non-plain CDR goes through rclpy.
"""

from __future__ import annotations

import math
import random
import struct

import numpy as np
import pytest

pytest.importorskip('rclpy')

from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ehs_runtime import contract, wire
from ehs_runtime.timebase import NS_PER_S

SEED = 20260
ROUNDS = 200
SPECIALS = (math.nan, -math.nan, math.inf, -math.inf, -0.0, 0.0, 5e-324, -1.7976931348623157e308)
#: NaN with a payload: bit-exactness must keep it.
NAN_PAYLOAD = struct.unpack('<d', struct.pack('<Q', 0x7FF8_0000_DEAD_BEEF))[0]
MAX_NS = (2**31 - 1) * NS_PER_S + NS_PER_S - 1  # the largest Time
MIN_NS = -(2**31) * NS_PER_S  # the smallest Time


def bits(values) -> list[bytes]:
    return [struct.pack('<d', v) for v in values]


def random_double(rng: random.Random) -> float:
    pick = rng.random()
    if pick < 0.15:
        return rng.choice((*SPECIALS, NAN_PAYLOAD))
    if pick < 0.3:
        return struct.unpack('<d', struct.pack('<Q', rng.getrandbits(64)))[0]  # any bits
    return rng.uniform(-1.0, 1.0) * 10.0 ** rng.randint(-12, 12)


def random_doubles(rng: random.Random, n: int) -> list[float]:
    return [random_double(rng) for _ in range(n)]


def random_stamp(rng: random.Random) -> int:
    return rng.choice(
        (0, 1, NS_PER_S - 1, MAX_NS, MIN_NS, rng.randint(MIN_NS, MAX_NS), rng.randint(0, 10**13))
    )


def random_name(rng: random.Random) -> str:
    alphabet = 'abcxyz_019ÄΩ→ '
    return ''.join(rng.choice(alphabet) for _ in range(rng.randint(0, 12)))


def stamp_of(msg_stamp) -> int:
    return msg_stamp.sec * NS_PER_S + msg_stamp.nanosec


@pytest.fixture
def rng() -> random.Random:
    return random.Random(SEED)


# --- encoders: ours -> rclpy ------------------------------------------------------------------


@pytest.mark.parametrize('field', wire.JOINT_STATE_FIELDS)
def test_joint_state_encoder_round_trips_through_rclpy_bit_for_bit(rng, field):
    for _ in range(ROUNDS // 4):
        names = [random_name(rng) for _ in range(rng.randint(0, 7))]
        frame = random_name(rng)
        enc = wire.JointStateEncoder(names, field, frame_id=frame)
        assert enc.fast
        t = random_stamp(rng)
        values = random_doubles(rng, len(names))
        msg = deserialize_message(enc.encode(t, *values), JointState)
        assert stamp_of(msg.header.stamp) == t
        assert msg.header.frame_id == frame
        assert list(msg.name) == names
        for other in wire.JOINT_STATE_FIELDS:
            got = list(getattr(msg, other))
            assert bits(got) == (bits(values) if other == field else [])


def test_joint_states_encoder_fills_all_three_arrays_as_rclpy_reads_them(rng):
    for _ in range(ROUNDS // 4):
        names = [random_name(rng) for _ in range(rng.randint(0, 5))]
        frame = random_name(rng)
        enc = wire.JointStatesEncoder(names, frame_id=frame)
        assert enc.fast
        t = random_stamp(rng)
        values = random_doubles(rng, 3 * len(names))
        msg = deserialize_message(enc.encode(t, *values), JointState)
        assert stamp_of(msg.header.stamp) == t
        assert msg.header.frame_id == frame
        assert list(msg.name) == names
        n = len(names)
        for i, field in enumerate(wire.JOINT_STATE_FIELDS):
            assert bits(list(getattr(msg, field))) == bits(values[i * n : (i + 1) * n]), field


def test_contract_joint_states_encode_as_rclpy_builds_them(rng):
    layouts = {
        'encoder': ([contract.JOINT_NAME], 'position'),
        'valve/command': ([contract.VALVE_NAME], 'effort'),
        'valve/applied': ([contract.VALVE_NAME], 'effort'),
        'estimate': (list(contract.ESTIMATE_NAMES), 'position'),
        'sim/truth': (list(contract.TRUTH_NAMES), 'position'),
    }
    for topic, (names, field) in layouts.items():
        enc = wire.JointStateEncoder(names, field)
        assert enc.fast, topic
        for _ in range(ROUNDS // 5):
            t = random_stamp(rng)
            values = random_doubles(rng, len(names))
            expected = JointState(name=names)
            contract.set_stamp(expected.header, t)
            setattr(expected, field, values)
            got = deserialize_message(enc.encode(t, *values), JointState)
            assert stamp_of(got.header.stamp) == t, topic
            assert list(got.name) == names, topic
            assert bits(getattr(got, field)) == bits(values), topic
            # and rclpy's serialization of the same message reads back identically
            back = wire.read_joint_state(serialize_message(expected))
            assert back[0] == t
            assert back[1] == [n.encode() for n in names]
            index = wire.JOINT_STATE_FIELDS.index(field)
            assert bits(back[2 + index]) == bits(values)


def test_fluid_pressure_encoder_round_trips_through_rclpy(rng):
    for _ in range(ROUNDS):
        frame = rng.choice((contract.CHAMBER_A_FRAME, contract.CHAMBER_B_FRAME, random_name(rng)))
        variance = random_double(rng)
        enc = wire.FluidPressureEncoder(frame, variance)
        t, p = random_stamp(rng), random_double(rng)
        msg = deserialize_message(enc.encode(t, p), FluidPressure)
        assert stamp_of(msg.header.stamp) == t
        assert msg.header.frame_id == frame
        assert bits([msg.fluid_pressure, msg.variance]) == bits([p, variance])
        assert enc.fast  # a NaN variance too: the self-check compares bits


@pytest.mark.parametrize('joints', [1, 2, 5])
def test_trajectory_encoder_round_trips_through_rclpy(rng, joints):
    for _ in range(ROUNDS // 4):
        names = [random_name(rng) for _ in range(joints)]
        enc = wire.TrajectoryEncoder(names, frame_id=random_name(rng))
        assert enc.fast
        t = random_stamp(rng)
        values = random_doubles(rng, 3 * joints)
        msg = deserialize_message(enc.encode(t, *values), JointTrajectory)
        assert stamp_of(msg.header.stamp) == t
        assert msg.header.frame_id == enc.frame_id
        assert list(msg.joint_names) == names
        (point,) = msg.points
        assert bits(point.positions) == bits(values[:joints])
        assert bits(point.velocities) == bits(values[joints : 2 * joints])
        assert bits(point.accelerations) == bits(values[2 * joints :])
        assert list(point.effort) == []
        assert (point.time_from_start.sec, point.time_from_start.nanosec) == (0, 0)


def test_clock_and_float64_encoders_round_trip_through_rclpy(rng):
    clock, flt = wire.ClockEncoder(), wire.Float64Encoder()
    assert clock.fast
    assert flt.fast
    for _ in range(ROUNDS):
        t = random_stamp(rng)
        assert stamp_of(deserialize_message(clock.encode(t), Clock).clock) == t
        assert wire.read_clock(serialize_message(Clock(clock=contract.stamp_from_ns(t)))) == t
        x = random_double(rng)
        assert bits([deserialize_message(flt.encode(x), Float64).data]) == bits([x])
        assert bits([wire.read_float64(serialize_message(Float64(data=x)))]) == bits([x])


def test_encoders_write_deterministic_bytes_with_zero_padding():
    enc = wire.JointStateEncoder([contract.VALVE_NAME], 'effort')
    first = enc.encode(5, 1.0)
    enc.encode(7, 2.0)
    assert enc.encode(5, 1.0) == first  # nothing of the previous message is left
    assert first[16:20] == bytes(4)  # frame_id '': its NUL and the padding to the names


def test_encoders_reject_bad_values_and_stamps():
    enc = wire.JointStateEncoder(list(contract.TRUTH_NAMES))
    with pytest.raises(ValueError, match='JointState'):
        enc.encode(0, 1.0, 2.0)  # five names, two values
    with pytest.raises(ValueError, match='JointState'):
        enc.encode(MAX_NS + 1, *range(5))  # sec beyond int32
    with pytest.raises(ValueError, match='JointTrajectory'):
        wire.TrajectoryEncoder([contract.JOINT_NAME]).encode(0, 1.0)
    with pytest.raises(ValueError, match='Clock'):
        wire.ClockEncoder().encode(MIN_NS - 1)
    with pytest.raises(ValueError, match='field'):
        wire.JointStateEncoder(['a'], 'positions')


def test_an_encoder_failing_its_self_check_falls_back_to_rclpy(monkeypatch, rng):
    monkeypatch.setattr(wire._Encoder, '_check', lambda self: False)
    encoders = [
        (wire.JointStateEncoder(['a', 'b'], 'effort'), (1.5, -2.0)),
        (wire.FluidPressureEncoder('chamber_a', 4.0), (1.0e7,)),
        (wire.TrajectoryEncoder(['j']), (0.1, 0.2, 0.3)),
    ]
    for enc, values in encoders:
        assert not enc.fast
        t = random_stamp(rng)
        assert deserialize_message(enc.encode(t, *values), type(enc.message(t, values))) == (
            enc.message(t, values)
        )
    clock, flt = wire.ClockEncoder(), wire.Float64Encoder()
    assert not clock.fast
    assert not flt.fast
    assert wire.read_clock(clock.encode(MAX_NS)) == MAX_NS
    assert wire.read_float64(flt.encode(-3.25)) == -3.25


def _same(a, b) -> bool:
    """Equal types and shapes, floats bit for bit (NaN payloads included)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return struct.pack('<d', a) == struct.pack('<d', b)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def test_an_encoders_fields_are_what_its_reader_reads_from_its_bytes(rng):
    """What an in-process reader gets instead of the bytes (ehs_runtime.intra_process):
    ``fields`` of any stamp and values is ``reader(encode(...))``, every float to the bit."""
    encoders = [
        wire.JointStateEncoder(list(contract.ESTIMATE_NAMES)),
        wire.JointStateEncoder([contract.JOINT_NAME], 'velocity'),
        wire.JointStateEncoder(list(contract.APPLIED_DETAIL_NAMES), 'effort'),
        wire.JointStatesEncoder([contract.JOINT_NAME, 'second']),
        wire.FluidPressureEncoder(contract.CHAMBER_A_FRAME, 4.0e6),
        wire.TrajectoryEncoder([contract.JOINT_NAME]),
        wire.TrajectoryEncoder(['a', 'b']),
    ]
    for enc in encoders:
        assert enc.fast_fields, type(enc).__name__
        for _ in range(ROUNDS):
            t, values = random_stamp(rng), random_doubles(rng, enc.size)
            assert _same(enc.fields(t, *values), enc.reader(enc.encode(t, *values)))
    # integers and numpy scalars are floats on the wire, and in the fields
    enc = wire.JointStateEncoder(['a', 'b'], 'effort')
    assert _same(enc.fields(5, 0, np.float64(2.5)), enc.reader(enc.encode(5, 0, 2.5)))
    with pytest.raises(ValueError, match='JointState'):
        enc.fields(0, 1.0)  # two names, one value


def test_an_encoder_whose_fields_disagree_with_its_reader_reads_its_bytes(monkeypatch, rng):
    monkeypatch.setattr(wire.JointStateEncoder, '_fields', lambda self, t, v: (t, [], v, (), ()))
    enc = wire.JointStateEncoder(['a'], 'effort')
    assert not enc.fast_fields
    assert enc.fields(7, 1.5) == (7, [b'a'], (), (), (1.5,))


# --- readers: rclpy -> ours -------------------------------------------------------------------


def test_read_joint_state_reads_what_rclpy_serializes(rng):
    for _ in range(ROUNDS):
        msg = JointState()
        t = random_stamp(rng)
        contract.set_stamp(msg.header, t)
        msg.header.frame_id = random_name(rng)
        msg.name = [random_name(rng) for _ in range(rng.randint(0, 6))]
        arrays = [random_doubles(rng, rng.randint(0, 9)) for _ in range(3)]
        msg.position, msg.velocity, msg.effort = arrays
        got = wire.read_joint_state(serialize_message(msg))
        assert got[0] == t
        assert got[1] == [n.encode() for n in msg.name]
        for values, read in zip(arrays, got[2:], strict=True):
            assert bits(read) == bits(values)


def test_read_fluid_pressure_reads_what_rclpy_serializes(rng):
    for _ in range(ROUNDS):
        t, p, var = random_stamp(rng), random_double(rng), random_double(rng)
        msg = FluidPressure(fluid_pressure=p, variance=var)
        contract.set_stamp(msg.header, t)
        msg.header.frame_id = random_name(rng)
        got_t, got_p, got_var = wire.read_fluid_pressure(serialize_message(msg))
        assert got_t == t
        assert bits([got_p, got_var]) == bits([p, var])


def test_read_trajectory_point_reads_the_first_point_rclpy_serializes(rng):
    for _ in range(ROUNDS):
        msg = JointTrajectory()
        t = random_stamp(rng)
        contract.set_stamp(msg.header, t)
        msg.header.frame_id = random_name(rng)
        msg.joint_names = [random_name(rng) for _ in range(rng.randint(0, 4))]
        points = []
        for _ in range(rng.randint(0, 3)):
            point = JointTrajectoryPoint()
            point.positions = random_doubles(rng, rng.randint(0, 4))
            point.velocities = random_doubles(rng, rng.randint(0, 4))
            point.accelerations = random_doubles(rng, rng.randint(0, 4))
            point.effort = random_doubles(rng, rng.randint(0, 4))
            point.time_from_start.sec = rng.randint(-(2**31), 2**31 - 1)
            points.append(point)
        msg.points = points
        got_t, names, pos, vel, acc = wire.read_trajectory_point(serialize_message(msg))
        assert got_t == t
        assert names == [n.encode() for n in msg.joint_names]
        if points:
            first = points[0]
            assert bits(pos) == bits(first.positions)
            assert bits(vel) == bits(first.velocities)
            assert bits(acc) == bits(first.accelerations)
        else:
            assert (pos, vel, acc) == ((), (), ())


def test_labelled_picks_by_name_else_the_single_unnamed_value():
    assert wire.labelled([b'a', b'b'], (1.0, 2.0), b'b') == 2.0
    assert wire.labelled([b'a'], (1.0,), b'a') == 1.0
    assert wire.labelled([], (3.0,), b'a') == 3.0
    assert math.isnan(wire.labelled([b'a'], (1.0,), b'b'))
    assert math.isnan(wire.labelled([b'a', b'b'], (1.0,), b'b'))  # no value for 'b'
    assert math.isnan(wire.labelled([b'a'], (), b'a'))
    assert math.isnan(wire.labelled([], (), b'a'))


# --- non-plain CDR goes through rclpy ---------------------------------------------------------


def test_big_endian_cdr_is_read_through_rclpy():
    t = 12 * NS_PER_S + 345
    clock = b'\x00\x00\x00\x00' + struct.pack('>iI', 12, 345)
    assert wire.read_clock(clock) == t
    number = b'\x00\x00\x00\x00' + struct.pack('>d', -2.5)
    assert wire.read_float64(number) == -2.5
    frame = b'chamber_a\x00'
    pressure = b'\x00\x00\x00\x00' + struct.pack('>iII', 12, 345, len(frame)) + frame
    pressure += bytes(-(len(pressure) - 4) % 8) + struct.pack('>dd', 1.0e7, 4.0)
    assert wire.read_fluid_pressure(pressure) == (t, 1.0e7, 4.0)
    name = b'servo_valve\x00'
    state = b'\x00\x00\x00\x00' + struct.pack('>iII', 12, 345, 1) + b'\x00\x00\x00\x00'
    state += struct.pack('>II', 1, len(name)) + name + struct.pack('>III', 0, 0, 1)
    state += bytes(-(len(state) - 4) % 8) + struct.pack('>d', 0.5)
    assert wire.read_joint_state(state) == (t, [b'servo_valve'], (), (), (0.5,))


# --- malformed input --------------------------------------------------------------------------


def _valid_messages() -> dict[str, tuple[bytes, object]]:
    trajectory = wire.TrajectoryEncoder([contract.JOINT_NAME, 'second']).encode(
        7, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0
    )
    # two points, by hand: rclpy's serialized buffer can have spare bytes at its end
    b = wire._Builder()
    b.header('')
    b.strings(['j'])
    b.u32(2)
    for counts in ((1, 0, 0, 2), (0, 1, 1, 0)):
        for n in counts:
            b.doubles(n)
        b.time()
    two_points = bytes(b.buf)
    expected = JointTrajectory(joint_names=['j'])
    expected.points = [
        JointTrajectoryPoint(positions=[0.0], effort=[0.0, 0.0]),
        JointTrajectoryPoint(velocities=[0.0], accelerations=[0.0]),
    ]
    assert deserialize_message(two_points, JointTrajectory) == expected
    return {
        'estimate': (
            wire.JointStateEncoder(contract.ESTIMATE_NAMES).encode(7, *range(6)),
            wire.read_joint_state,
        ),
        'command': (
            wire.JointStateEncoder([contract.VALVE_NAME], 'effort').encode(7, 1.0),
            wire.read_joint_state,
        ),
        'pressure': (
            wire.FluidPressureEncoder(contract.CHAMBER_A_FRAME, 1.0).encode(7, 2.0),
            wire.read_fluid_pressure,
        ),
        'trajectory': (trajectory, wire.read_trajectory_point),
        'two points': (two_points, wire.read_trajectory_point),
        'clock': (wire.ClockEncoder().encode(7), wire.read_clock),
        'float64': (wire.Float64Encoder().encode(7.0), wire.read_float64),
    }


@pytest.mark.parametrize('kind', list(_valid_messages()))
def test_every_truncation_of_a_message_is_rejected(kind):
    buf, read = _valid_messages()[kind]
    read(buf)  # the whole message is valid
    for n in range(len(buf)):
        with pytest.raises(wire.MalformedMessageError):
            read(buf[:n])


def test_strings_without_their_nul_and_oversized_counts_are_rejected():
    good = bytearray(wire.JointStateEncoder([contract.VALVE_NAME], 'effort').encode(7, 1.0))
    no_nul = bytearray(good)
    # encapsulation 0-4, stamp 4-12, frame_id 12-17 (+ padding), names' count 20-24, the name's
    # length 24-28, the name 28-40, counts of position 40, velocity 44, effort 48, effort 52-60
    no_nul[28 + len(contract.VALVE_NAME)] = ord('x')  # the name's NUL
    empty_string = bytearray(good)
    empty_string[24:28] = struct.pack('<I', 0)  # a string of length 0 (CDR counts the NUL)
    many_names = bytearray(good)
    many_names[20:24] = struct.pack('<I', 2**32 - 1)
    many_values = bytearray(good)
    many_values[-12:-8] = struct.pack('<I', 2**31)  # effort's count
    for bad in (no_nul, empty_string, many_names, many_values):
        with pytest.raises(wire.MalformedMessageError):
            wire.read_joint_state(bytes(bad))
    points = bytearray(wire.TrajectoryEncoder(['j']).encode(7, 1.0, 2.0, 3.0))
    points[32:36] = struct.pack('<I', 2**32 - 1)  # the number of points (after 'j' + padding)
    with pytest.raises(wire.MalformedMessageError):
        wire.read_trajectory_point(bytes(points))


@pytest.mark.parametrize(
    'read',
    [
        wire.read_joint_state,
        wire.read_fluid_pressure,
        wire.read_trajectory_point,
        wire.read_clock,
        wire.read_float64,
    ],
)
def test_garbage_is_rejected_not_misread(read, rng):
    for garbage in (b'', b'\x00', b'\x00\x01', b'\x01\x00\x00\x00', b'\xff' * 64):
        with pytest.raises(wire.MalformedMessageError):
            read(garbage)
    for _ in range(50):  # random bytes after a plain CDR header or a big-endian one
        tail = bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 7)))
        with pytest.raises(wire.MalformedMessageError):
            read(rng.choice((b'\x00\x01\x00\x00', b'\x00\x00\x00\x00')) + tail)


def test_decoded_hands_on_the_fields_and_counts_what_does_not_decode():
    fields: list[object] = []
    malformed: list[None] = []
    callback = wire.decoded(wire.read_joint_state, fields.append, lambda: malformed.append(None))
    msg = JointState(name=['x1'], position=[0.25])
    msg.header.stamp = contract.stamp_from_ns(1_500_000_000)
    good = serialize_message(msg)
    callback(good)
    callback(good[:20])  # truncated inside the names
    callback(b'')
    assert fields == [(1_500_000_000, [b'x1'], (0.25,), (), ())]
    assert len(malformed) == 2
