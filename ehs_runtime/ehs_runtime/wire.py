# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Serialized CDR of the node-graph messages (docs/spec.md §6), read and written directly.

The loop nodes take their inputs raw (``create_subscription(..., raw=True)``) and publish
bytes (``publisher.handle.publish_raw``): rclpy's message conversion runs the generated
classes' Python ``__init__``s and property setters, far dearer per message than the readers
and encoders here (docs/performance.md). They cover what the loop exchanges:

- sensor_msgs/JointState (encoder, valve/command, valve/applied, estimate, sim/truth;
  joint_states): :func:`read_joint_state`, :class:`JointStateEncoder` (one array filled),
  :class:`JointStatesEncoder` (all three);
- sensor_msgs/FluidPressure (pressure/a, pressure/b): :func:`read_fluid_pressure`,
  :class:`FluidPressureEncoder`;
- trajectory_msgs/JointTrajectory of one point (reference/raw, reference/planned):
  :func:`read_trajectory_point`, :class:`TrajectoryEncoder`;
- rosgraph_msgs/Clock (/clock): :func:`read_clock`, :class:`ClockEncoder`;
- std_msgs/Float64 (setpoint): :func:`read_float64`, :class:`Float64Encoder`.

Wire format. A serialized message starts with a 4-byte encapsulation header; ``00 01`` is
plain little-endian CDR (XCDR1), what rmw_fastrtps sends, and is read here directly.
Anything else (big-endian CDR, XCDR2, another middleware's choice) goes through rclpy's
``deserialize_message``, so a reader accepts every valid message. Offsets count from byte 4
(the CDR origin): 4-byte values are 4-aligned, doubles 8-aligned from the origin, strings
are a ``uint32`` length that counts a terminating NUL. A malformed buffer (truncated, a count
larger than the buffer, a string without its NUL) raises :class:`MalformedMessageError`, never
a wrong value.

Encoders hold the CDR of one message layout (names, frame_id and array sizes fixed when the
encoder is built), with zeroed padding, and refill only the stamp and the doubles per
message. Each encoder checks itself once, when it is built: its bytes for probe values
must deserialize through rclpy to the message rclpy builds from the same values, and rclpy's
serialization of that message must read back here bit for bit. If that check fails (another
rmw's serialization, a changed message definition) the encoder falls back to building the
message and calling ``serialize_message`` (:attr:`JointStateEncoder.fast` is then ``False``):
slower, never wrong.

Stamps are integer nanoseconds (``t_ns``), split into ``sec`` (int32) and ``nanosec`` as
:func:`ehs_runtime.contract.stamp_from_ns` does. Names come back as ``bytes`` (decoding them
would cost more than the rest of a read); compare them with ``'name'.encode()``.

Importing this module needs no ROS (the message types and rclpy's serialization are loaded
on first use), so cores and tests may use the readers without rclpy.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Sequence
from functools import cache
from typing import Any, TypeVar

from ehs_runtime.timebase import NS_PER_S

__all__ = [
    'JOINT_STATE_FIELDS',
    'ClockEncoder',
    'Decoded',
    'Float64Encoder',
    'FluidPressureEncoder',
    'JointStateEncoder',
    'JointStateFields',
    'JointStatesEncoder',
    'MalformedMessageError',
    'TrajectoryEncoder',
    'TrajectoryPointFields',
    'decoded',
    'is_plain_cdr',
    'labelled',
    'read_clock',
    'read_float64',
    'read_fluid_pressure',
    'read_joint_state',
    'read_trajectory_point',
]

#: ``(t_ns, names, position, velocity, effort)`` of a JointState: names as ``bytes``, the
#: arrays as tuples of floats.
JointStateFields = tuple[int, list[bytes], tuple[float, ...], tuple[float, ...], tuple[float, ...]]
#: ``(t_ns, joint_names, positions, velocities, accelerations)`` of a JointTrajectory's first
#: point (empty tuples when it has no point).
TrajectoryPointFields = tuple[
    int, list[bytes], tuple[float, ...], tuple[float, ...], tuple[float, ...]
]
#: The JointState arrays a :class:`JointStateEncoder` can fill.
JOINT_STATE_FIELDS = ('position', 'velocity', 'effort')

_CDR_LE = b'\x00\x01\x00\x00'  # encapsulation: plain little-endian CDR, no options
_HEAD = struct.Struct('<iII')  # header.stamp.sec, header.stamp.nanosec, len(frame_id) + 1
_STAMP = struct.Struct('<iI')  # builtin_interfaces/Time (and Duration)
_U32 = struct.Struct('<I')
_F64 = struct.Struct('<d')
_CLOCK = struct.Struct('<4siI')  # encapsulation, clock.sec, clock.nanosec
_FLOAT64 = struct.Struct('<4sd')  # encapsulation, data
_EMPTY: tuple[float, ...] = ()
_NAN = math.nan
_CACHED_COUNTS = 64  # double arrays up to this length reuse a compiled Struct
_DOUBLES = {n: struct.Struct(f'<{n}d') for n in range(1, 9)}


class MalformedMessageError(ValueError):
    """A serialized message that is not a valid CDR encoding of the expected type."""


def is_plain_cdr(buf: bytes) -> bool:
    """Whether ``buf`` starts with the plain little-endian CDR header (``00 01``)."""
    return len(buf) >= 4 and buf[0] == 0 and buf[1] == 1


def _doubles(count: int) -> struct.Struct:
    found = _DOUBLES.get(count)
    if found is None:
        found = struct.Struct(f'<{count}d')
        if count <= _CACHED_COUNTS:  # a hostile count must not grow the cache
            _DOUBLES[count] = found
    return found


def _skip_doubles(buf: bytes, o: int) -> int:
    """The offset after the ``float64[]`` at ``o``."""
    (count,) = _U32.unpack_from(buf, o)
    o += 4
    if not count:
        return o
    o = (o | 4) + 8 * count
    if o > len(buf):
        raise MalformedMessageError(f'float64[{count}] runs past the end of the buffer')
    return o


# -- rclpy, loaded on first use ---------------------------------------------------------


@cache
def _types() -> dict[str, Any]:
    from rclpy.serialization import deserialize_message, serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import FluidPressure, JointState
    from std_msgs.msg import Float64
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    return {
        'deserialize': deserialize_message,
        'serialize': serialize_message,
        'Clock': Clock,
        'FluidPressure': FluidPressure,
        'JointState': JointState,
        'Float64': Float64,
        'JointTrajectory': JointTrajectory,
        'JointTrajectoryPoint': JointTrajectoryPoint,
    }


def _deserialize(buf: bytes, type_name: str) -> Any:
    """rclpy's deserialization (the fallback for anything but plain little-endian CDR)."""
    types = _types()
    try:
        return types['deserialize'](bytes(buf), types[type_name])
    except Exception as exc:  # noqa: BLE001 - rclpy raises RMWError / RCLError / TypeError
        raise MalformedMessageError(f'not a serialized {type_name}: {exc}') from None


def _ns(stamp: Any) -> int:
    return stamp.sec * NS_PER_S + stamp.nanosec


def _set_stamp(stamp: Any, t_ns: int) -> None:
    stamp.sec, stamp.nanosec = divmod(t_ns, NS_PER_S)


# -- readers ----------------------------------------------------------------------------

_Fields = TypeVar('_Fields')


class Decoded:
    """The callback of a raw subscription: ``on_fields(read(buf))``, or ``on_malformed()``
    when ``buf`` is not the message that ``read`` decodes (:class:`MalformedMessageError`).

    An in-process publisher that has the message's fields already (an encoder's
    :meth:`~_Encoder.fields`, equal to what ``read`` returns for its bytes) hands them to
    :attr:`on_fields` directly (:class:`~ehs_runtime.intra_process.IntraProcessBus`).
    """

    __slots__ = ('on_fields', 'on_malformed', 'read')

    def __init__(
        self,
        read: Callable[[bytes], Any],
        on_fields: Callable[[Any], None],
        on_malformed: Callable[[], None],
    ) -> None:
        self.read = read
        self.on_fields = on_fields
        self.on_malformed = on_malformed

    def __call__(self, buf: bytes) -> None:
        try:
            fields = self.read(buf)
        except MalformedMessageError:
            self.on_malformed()
            return
        self.on_fields(fields)


def decoded(
    read: Callable[[bytes], _Fields],
    on_fields: Callable[[_Fields], None],
    on_malformed: Callable[[], None],
) -> Decoded:
    """The callback of a raw subscription: ``on_fields(read(buf))``, or ``on_malformed()``
    when ``buf`` is not the message that ``read`` decodes (a :class:`Decoded`)."""
    return Decoded(read, on_fields, on_malformed)


def read_joint_state(buf: bytes) -> JointStateFields:
    """``(t_ns, names, position, velocity, effort)`` of a serialized sensor_msgs/JointState.

    Parameters
    ----------
    buf : the serialized message (what a raw subscription receives).

    Returns
    -------
    JointStateFields
        The stamp [ns], the names as ``bytes`` and the three arrays as tuples.

    Raises
    ------
    MalformedMessageError
        ``buf`` is not a serialized JointState.
    """
    try:
        if buf[0] or buf[1] != 1:
            return _joint_state_rclpy(buf)
        t_ns, names, o = _stamp_and_names(buf, 'name')
        position, velocity, effort, _ = _three_arrays(buf, o)
    except (struct.error, IndexError) as exc:
        raise MalformedMessageError(f'truncated JointState: {exc}') from None
    return t_ns, names, position, velocity, effort


def _stamp_and_names(buf: bytes, what: str) -> tuple[int, list[bytes], int]:
    """The stamp [ns], the names and the offset after them of a little-endian CDR message
    that starts with a std_msgs/Header and a string[] (JointState, JointTrajectory)."""
    sec, nanosec, n = _HEAD.unpack_from(buf, 4)
    o = 16 + n
    if not n or buf[o - 1]:  # frame_id: its NUL (IndexError past the end)
        raise MalformedMessageError('header.frame_id without its terminating NUL')
    o = (o + 3) & ~3
    (count,) = _U32.unpack_from(buf, o)
    o += 4
    names = []
    for _ in range(count):  # each name takes 4 bytes at least: ends at the buffer's end
        (n,) = _U32.unpack_from(buf, o)
        end = o + 4 + n
        if not n or buf[end - 1]:
            raise MalformedMessageError(f'a {what} without its terminating NUL')
        names.append(buf[o + 4 : end - 1])
        o = (end + 3) & ~3
    return sec * NS_PER_S + nanosec, names, o


def _three_arrays(
    buf: bytes, o: int
) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...], int]:
    """Three float64[] at offset ``o`` and the offset after them."""
    arrays = []
    for _ in range(3):
        (count,) = _U32.unpack_from(buf, o)
        o += 4
        if count:
            o |= 4  # doubles sit at 4 mod 8 (0 mod 8 from the origin)
            arrays.append(_doubles(count).unpack_from(buf, o))
            o += 8 * count
        else:
            arrays.append(_EMPTY)
    return arrays[0], arrays[1], arrays[2], o


def _joint_state_rclpy(buf: bytes) -> JointStateFields:
    msg = _deserialize(buf, 'JointState')
    return (
        _ns(msg.header.stamp),
        [name.encode() for name in msg.name],
        tuple(msg.position),
        tuple(msg.velocity),
        tuple(msg.effort),
    )


def read_fluid_pressure(buf: bytes) -> tuple[int, float, float]:
    """``(t_ns, fluid_pressure, variance)`` of a serialized sensor_msgs/FluidPressure [Pa, Pa²].

    Raises :class:`MalformedMessageError` when ``buf`` is not one.
    """
    try:
        if buf[0] or buf[1] != 1:
            msg = _deserialize(buf, 'FluidPressure')
            return _ns(msg.header.stamp), msg.fluid_pressure, msg.variance
        sec, nanosec, n = _HEAD.unpack_from(buf, 4)
        o = 16 + n
        if not n or buf[o - 1]:
            raise MalformedMessageError('header.frame_id without its terminating NUL')
        pressure, variance = _DOUBLES[2].unpack_from(buf, ((o + 3) & ~3) | 4)
    except (struct.error, IndexError) as exc:
        raise MalformedMessageError(f'truncated FluidPressure: {exc}') from None
    return sec * NS_PER_S + nanosec, pressure, variance


def read_trajectory_point(buf: bytes) -> TrajectoryPointFields:
    """``(t_ns, joint_names, positions, velocities, accelerations)`` of the first point of a
    serialized trajectory_msgs/JointTrajectory (empty tuples when it has no point).

    Every point is checked to be complete, only the first is returned (the contract sends
    one). Raises :class:`MalformedMessageError` when ``buf`` is not a JointTrajectory.
    """
    try:
        if buf[0] or buf[1] != 1:
            return _trajectory_rclpy(buf)
        t_ns, names, o = _stamp_and_names(buf, 'joint name')
        (points,) = _U32.unpack_from(buf, o)
        o += 4
        if not points:
            return t_ns, names, _EMPTY, _EMPTY, _EMPTY
        # positions, velocities, accelerations of the first point
        positions, velocities, accelerations, o = _three_arrays(buf, o)
        (count,) = _U32.unpack_from(buf, o)  # effort: skipped
        o += 4
        if count:
            o = (o | 4) + 8 * count
        o += 8  # time_from_start
        if points > 1:  # the others: complete, not returned
            if points > (len(buf) - o) >> 4:  # a point takes 4 counts and a Duration
                raise MalformedMessageError(f'{points} points run past the end of the buffer')
            for _ in range(points - 1):
                for _array in range(4):
                    o = _skip_doubles(buf, o)
                o += 8
        if o > len(buf):
            raise MalformedMessageError('time_from_start runs past the end of the buffer')
    except (struct.error, IndexError) as exc:
        raise MalformedMessageError(f'truncated JointTrajectory: {exc}') from None
    return t_ns, names, positions, velocities, accelerations


def _trajectory_rclpy(buf: bytes) -> TrajectoryPointFields:
    msg = _deserialize(buf, 'JointTrajectory')
    names = [name.encode() for name in msg.joint_names]
    if not msg.points:
        return _ns(msg.header.stamp), names, _EMPTY, _EMPTY, _EMPTY
    p = msg.points[0]
    return (
        _ns(msg.header.stamp),
        names,
        tuple(p.positions),
        tuple(p.velocities),
        tuple(p.accelerations),
    )


def read_clock(buf: bytes) -> int:
    """``t_ns`` of a serialized rosgraph_msgs/Clock.

    Raises :class:`MalformedMessageError` when ``buf`` is not one.
    """
    if len(buf) >= 12 and buf[0] == 0 and buf[1] == 1:
        _, sec, nanosec = _CLOCK.unpack_from(buf)
        return sec * NS_PER_S + nanosec
    if len(buf) < 4 or (buf[0] == 0 and buf[1] == 1):
        raise MalformedMessageError(f'{len(buf)} bytes: not a serialized Clock')
    return _ns(_deserialize(buf, 'Clock').clock)


def read_float64(buf: bytes) -> float:
    """``data`` of a serialized std_msgs/Float64.

    Raises :class:`MalformedMessageError` when ``buf`` is not one.
    """
    if len(buf) >= 12 and buf[0] == 0 and buf[1] == 1:
        return _FLOAT64.unpack_from(buf)[1]
    if len(buf) < 4 or (buf[0] == 0 and buf[1] == 1):
        raise MalformedMessageError(f'{len(buf)} bytes: not a serialized Float64')
    return _deserialize(buf, 'Float64').data


def labelled(names: Sequence[bytes], values: Sequence[float], label: bytes) -> float:
    """The value labelled ``label`` in a named array; NaN when there is none.

    With no names, ``values[0]`` (NaN when empty), as the contract allows an unnamed
    single-value message. ``names`` are ``bytes`` as the readers return them.
    """
    if names and names[0] != label:
        try:
            return values[names.index(label)]
        except (ValueError, IndexError):
            return _NAN
    return values[0] if values else _NAN


# -- encoders ---------------------------------------------------------------------------


class _Builder:
    """Appends CDR fields to a buffer that starts with the encapsulation header."""

    def __init__(self) -> None:
        self.buf = bytearray(_CDR_LE)

    def align(self, n: int) -> None:
        self.buf.extend(bytes(-(len(self.buf) - 4) % n))

    def u32(self, value: int) -> None:
        self.align(4)
        self.buf += _U32.pack(value)

    def time(self) -> int:
        """A zero Time/Duration; returns its offset."""
        self.align(4)
        offset = len(self.buf)
        self.buf += _STAMP.pack(0, 0)
        return offset

    def string(self, text: str) -> None:
        data = text.encode() + b'\x00'
        self.u32(len(data))
        self.buf += data

    def strings(self, texts: Sequence[str]) -> None:
        self.u32(len(texts))
        for text in texts:
            self.string(text)

    def doubles(self, n: int) -> int | None:
        """A ``float64[n]`` of zeros; returns the offset of its values (None when empty)."""
        self.u32(n)
        if not n:
            return None
        self.align(8)
        offset = len(self.buf)
        self.buf += bytes(8 * n)
        return offset

    def header(self, frame_id: str) -> int:
        offset = self.time()
        self.string(frame_id)
        return offset


def _bits(values: Sequence[float]) -> bytes:
    return b''.join(_F64.pack(v) for v in values)


def _same(a: Any, b: Any) -> bool:
    """Whether two rclpy messages (or their fields) are equal, floats compared bit for bit."""
    fields = getattr(a, 'get_fields_and_field_types', None)
    if fields is not None:
        return type(a) is type(b) and all(_same(getattr(a, f), getattr(b, f)) for f in fields())
    if isinstance(a, float):
        return isinstance(b, float) and _F64.pack(a) == _F64.pack(b)
    if isinstance(a, (str, bytes, int)):
        return a == b
    if len(a) != len(b):  # sequences: list, array.array, numpy arrays
        return False
    return all(_same(x, y) for x, y in zip(a, b, strict=True))


def _same_fields(a: Any, b: Any) -> bool:
    """Whether two readers' results are equal: the same types and shapes, floats bit for bit."""
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return _F64.pack(a) == _F64.pack(b)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_same_fields(x, y) for x, y in zip(a, b, strict=True))
    return bool(a == b)


#: Probe values of the self-check: signs, a large and a subnormal magnitude, -0.0, no NaN
#: (rclpy compares messages by value).
_PROBE = (-1.25e300, 3.5, -0.0, 5e-324, 2.0**-40, -7.0, 1e9, 0.1, -2.5e-7, 42.0)
_PROBE_NS = 1_700_000_000 * NS_PER_S + 123_456_789


class _Encoder:
    """An encoder over one template; subclasses define the layout and the rclpy message."""

    type_name = ''
    size = 0  # doubles per message
    #: The reader of this encoder's messages (None: none hands out fields, see :meth:`fields`).
    reader: Callable[[bytes], Any] | None = None

    def __init__(self, buf: bytearray, stamp_offset: int | None, offset: int | None) -> None:
        self._buf = buf
        self._stamp_offset = stamp_offset
        self._offset = offset
        self._values = _doubles(self.size) if self.size else None
        #: True when the template passed its self-check (else rclpy serializes each message).
        self.fast = self._check()
        #: True when :meth:`fields` builds the fields itself (its self-check passed).
        self.fast_fields = self._check_fields()

    def fields(self, t_ns: int, *values: float) -> Any:
        """What :attr:`reader` returns for ``encode(t_ns, *values)``, built without reading
        the bytes (the encoder checked once that the two agree bit for bit; else it reads
        them)."""
        if self.fast_fields:
            return self._fields(t_ns, values)
        assert self.reader is not None
        return self.reader(self.encode(t_ns, *values))  # type: ignore[attr-defined]

    def _fields(self, t_ns: int, values: tuple[float, ...]) -> Any:
        raise NotImplementedError

    def _check_fields(self) -> bool:
        if self.reader is None:
            return False
        values = tuple(_PROBE[i % len(_PROBE)] for i in range(self.size))
        try:
            read = self.reader(self.encode(_PROBE_NS, *values))  # type: ignore[attr-defined]
            return _same_fields(self._fields(_PROBE_NS, values), read)
        except Exception:  # noqa: BLE001 - any failure means: read the bytes instead
            return False

    def _fill(self, t_ns: int, values: tuple[float, ...]) -> bytes:
        buf = self._buf
        try:
            if self._stamp_offset is not None:
                sec, nanosec = divmod(t_ns, NS_PER_S)
                _STAMP.pack_into(buf, self._stamp_offset, sec, nanosec)
            if self._values is not None and self._offset is not None:
                self._values.pack_into(buf, self._offset, *values)
        except struct.error as exc:
            raise ValueError(f'cannot encode {self.type_name} at t = {t_ns} ns: {exc}') from None
        return bytes(buf)

    def _serialize(self, t_ns: int, values: tuple[float, ...]) -> bytes:
        if len(values) != self.size:
            raise ValueError(f'{self.type_name} takes {self.size} values, got {len(values)}')
        return _types()['serialize'](self.message(t_ns, values))

    def message(self, t_ns: int, values: Sequence[float]) -> Any:
        """The rclpy message this encoder's bytes stand for."""
        raise NotImplementedError

    def _read(self, buf: bytes) -> tuple[int, tuple[float, ...]]:
        """``(t_ns, values)`` read back with this module's reader (for the self-check)."""
        raise NotImplementedError

    def _check(self) -> bool:
        values = tuple(_PROBE[i % len(_PROBE)] for i in range(self.size))
        t_ns = _PROBE_NS if self._stamp_offset is not None else 0
        try:
            types = _types()
            ours = self._fill(t_ns, values)
            expected = self.message(t_ns, values)
            if not _same(types['deserialize'](ours, type(expected)), expected):
                return False
            theirs = types['serialize'](expected)
            back_t, back = self._read(theirs)
            return (
                back_t == t_ns
                and _bits(back) == _bits(values)
                and self._read(ours)
                == (
                    back_t,
                    back,
                )
            )
        except Exception:  # noqa: BLE001 - any failure means: use rclpy instead
            return False


class JointStatesEncoder(_Encoder):
    """sensor_msgs/JointState with fixed names and all three arrays filled (``joint_states``).

    ``encode(t_ns, *positions, *velocities, *efforts)``: one of each per name, in that order.
    """

    type_name = 'JointState'
    reader = staticmethod(read_joint_state)

    def __init__(self, names: Sequence[str], frame_id: str = '') -> None:
        self.names = tuple(names)
        self._names_b = [n.encode() for n in self.names]
        self.frame_id = frame_id
        self.size = 3 * len(self.names)
        b = _Builder()
        stamp = b.header(frame_id)
        b.strings(self.names)
        self._offsets = [b.doubles(len(self.names)) for _ in JOINT_STATE_FIELDS]
        self._array = _doubles(len(self.names))
        super().__init__(b.buf, stamp, None)

    def encode(self, t_ns: int, *values: float) -> bytes:
        """The message stamped ``t_ns``: positions, velocities, efforts in ``values``."""
        if self.fast:
            return self._fill(t_ns, values)
        return self._serialize(t_ns, values)

    def _fill(self, t_ns: int, values: tuple[float, ...]) -> bytes:
        buf = self._buf
        n = len(self.names)
        try:
            if self._stamp_offset is not None:
                _STAMP.pack_into(buf, self._stamp_offset, *divmod(t_ns, NS_PER_S))
            for i, offset in enumerate(self._offsets):
                if offset is not None:
                    self._array.pack_into(buf, offset, *values[i * n : (i + 1) * n])
        except struct.error as exc:
            raise ValueError(f'cannot encode {self.type_name} at t = {t_ns} ns: {exc}') from None
        return bytes(buf)

    def _fields(self, t_ns: int, values: tuple[float, ...]) -> JointStateFields:
        if len(values) != self.size:
            raise ValueError(f'{self.type_name} takes {self.size} values, got {len(values)}')
        n = len(self.names)
        floats = tuple(map(float, values))
        return t_ns, list(self._names_b), floats[:n], floats[n : 2 * n], floats[2 * n :]

    def message(self, t_ns: int, values: Sequence[float]) -> Any:
        msg = _types()['JointState']()
        _set_stamp(msg.header.stamp, t_ns)
        msg.header.frame_id = self.frame_id
        msg.name = list(self.names)
        n = len(self.names)
        msg.position, msg.velocity, msg.effort = (
            [float(v) for v in values[i * n : (i + 1) * n]] for i in range(3)
        )
        return msg

    def _read(self, buf: bytes) -> tuple[int, tuple[float, ...]]:
        t_ns, names, *arrays = read_joint_state(buf)
        if names != [n.encode() for n in self.names]:
            raise MalformedMessageError('names differ')
        if any(len(a) != len(self.names) for a in arrays):
            raise MalformedMessageError('arrays of another length')
        return t_ns, tuple(v for a in arrays for v in a)


class JointStateEncoder(_Encoder):
    """sensor_msgs/JointState with fixed names (and frame_id), one array filled.

    Parameters
    ----------
    names : ``name``; one value per name goes into ``field``.
    field : 'position', 'velocity' or 'effort'; the other two arrays are empty.
    frame_id : ``header.frame_id``.

    ``encode(t_ns, *values)`` returns the serialized message stamped ``t_ns``.
    """

    type_name = 'JointState'
    reader = staticmethod(read_joint_state)

    def __init__(self, names: Sequence[str], field: str = 'position', frame_id: str = '') -> None:
        if field not in JOINT_STATE_FIELDS:
            raise ValueError(f'field must be one of {", ".join(JOINT_STATE_FIELDS)}: {field!r}')
        self.names = tuple(names)
        self._names_b = [n.encode() for n in self.names]
        self._index = JOINT_STATE_FIELDS.index(field)
        self.field = field
        self.frame_id = frame_id
        self.size = len(self.names)
        b = _Builder()
        stamp = b.header(frame_id)
        b.strings(self.names)
        offset = None
        for name in JOINT_STATE_FIELDS:
            at = b.doubles(self.size if name == field else 0)
            if name == field:
                offset = at
        super().__init__(b.buf, stamp, offset)

    def encode(self, t_ns: int, *values: float) -> bytes:
        """The message stamped ``t_ns`` with ``values`` in :attr:`field` (one per name)."""
        if self.fast:
            return self._fill(t_ns, values)
        return self._serialize(t_ns, values)

    def _fields(self, t_ns: int, values: tuple[float, ...]) -> JointStateFields:
        if len(values) != self.size:
            raise ValueError(f'{self.type_name} takes {self.size} values, got {len(values)}')
        floats = tuple(map(float, values))
        names = list(self._names_b)
        index = self._index
        if index == 0:
            return t_ns, names, floats, _EMPTY, _EMPTY
        if index == 1:
            return t_ns, names, _EMPTY, floats, _EMPTY
        return t_ns, names, _EMPTY, _EMPTY, floats

    def message(self, t_ns: int, values: Sequence[float]) -> Any:
        msg = _types()['JointState']()
        _set_stamp(msg.header.stamp, t_ns)
        msg.header.frame_id = self.frame_id
        msg.name = list(self.names)
        setattr(msg, self.field, [float(v) for v in values])
        return msg

    def _read(self, buf: bytes) -> tuple[int, tuple[float, ...]]:
        t_ns, names, *arrays = read_joint_state(buf)
        if names != [n.encode() for n in self.names]:
            raise MalformedMessageError('names differ')
        index = JOINT_STATE_FIELDS.index(self.field)
        if any(arrays[i] for i in range(3) if i != index):
            raise MalformedMessageError('unexpected values')
        return t_ns, arrays[index]


class FluidPressureEncoder(_Encoder):
    """sensor_msgs/FluidPressure with a fixed frame_id and variance.

    ``encode(t_ns, pressure)`` returns the serialized message stamped ``t_ns``.
    """

    type_name = 'FluidPressure'
    size = 1
    reader = staticmethod(read_fluid_pressure)

    def __init__(self, frame_id: str = '', variance: float = 0.0) -> None:
        self.frame_id = frame_id
        self.variance = float(variance)
        b = _Builder()
        stamp = b.header(frame_id)
        b.align(8)
        offset = len(b.buf)
        b.buf += _F64.pack(0.0) + _F64.pack(self.variance)
        super().__init__(b.buf, stamp, offset)

    def encode(self, t_ns: int, pressure: float) -> bytes:
        """The message stamped ``t_ns`` with ``fluid_pressure`` = ``pressure`` [Pa]."""
        if self.fast:
            return self._fill(t_ns, (pressure,))
        return self._serialize(t_ns, (pressure,))

    def _fields(self, t_ns: int, values: tuple[float, ...]) -> tuple[int, float, float]:
        (pressure,) = values
        return t_ns, float(pressure), self.variance

    def message(self, t_ns: int, values: Sequence[float]) -> Any:
        msg = _types()['FluidPressure']()
        _set_stamp(msg.header.stamp, t_ns)
        msg.header.frame_id = self.frame_id
        msg.fluid_pressure = float(values[0])
        msg.variance = self.variance
        return msg

    def _read(self, buf: bytes) -> tuple[int, tuple[float, ...]]:
        t_ns, pressure, variance = read_fluid_pressure(buf)
        if _bits((variance,)) != _bits((self.variance,)):
            raise MalformedMessageError('variance differs')
        return t_ns, (pressure,)


class TrajectoryEncoder(_Encoder):
    """trajectory_msgs/JointTrajectory of one point for fixed joints (and frame_id).

    The point has one position, velocity and acceleration per joint, no effort and
    ``time_from_start`` 0. ``encode(t_ns, *positions, *velocities, *accelerations)``
    (``encode(t_ns, p, v, a)`` for one joint) returns the serialized message stamped ``t_ns``.
    """

    type_name = 'JointTrajectory'
    reader = staticmethod(read_trajectory_point)

    def __init__(self, joint_names: Sequence[str], frame_id: str = '') -> None:
        self.joint_names = tuple(joint_names)
        self._names_b = [n.encode() for n in self.joint_names]
        self.frame_id = frame_id
        n = len(self.joint_names)
        self.size = 3 * n
        b = _Builder()
        stamp = b.header(frame_id)
        b.strings(self.joint_names)
        b.u32(1)  # one point
        offsets = [b.doubles(n) for _ in range(3)]
        b.doubles(0)  # effort
        b.time()  # time_from_start
        self._segments = [(o, _doubles(n)) for o in offsets if o is not None]
        if stamp is None:
            raise ValueError('a JointTrajectory template has a header stamp')
        self._header_stamp: int = stamp
        super().__init__(b.buf, stamp, None)

    def _fill(self, t_ns: int, values: tuple[float, ...]) -> bytes:
        buf = self._buf
        n = self.size // 3
        if len(values) != self.size:
            raise ValueError(f'{self.type_name} takes {self.size} values, got {len(values)}')
        try:
            sec, nanosec = divmod(t_ns, NS_PER_S)
            _STAMP.pack_into(buf, self._header_stamp, sec, nanosec)
            if n == 1:
                (p, values_p), (v, values_v), (a, values_a) = self._segments
                values_p.pack_into(buf, p, values[0])
                values_v.pack_into(buf, v, values[1])
                values_a.pack_into(buf, a, values[2])
            else:
                for i, (offset, fmt) in enumerate(self._segments):
                    fmt.pack_into(buf, offset, *values[i * n : (i + 1) * n])
        except struct.error as exc:
            raise ValueError(f'cannot encode {self.type_name} at t = {t_ns} ns: {exc}') from None
        return bytes(buf)

    def encode(self, t_ns: int, *values: float) -> bytes:
        """The message stamped ``t_ns``: positions, then velocities, then accelerations."""
        if self.fast:
            return self._fill(t_ns, values)
        return self._serialize(t_ns, values)

    def _fields(self, t_ns: int, values: tuple[float, ...]) -> TrajectoryPointFields:
        if len(values) != self.size:
            raise ValueError(f'{self.type_name} takes {self.size} values, got {len(values)}')
        n = self.size // 3
        floats = tuple(map(float, values))
        return t_ns, list(self._names_b), floats[:n], floats[n : 2 * n], floats[2 * n :]

    def message(self, t_ns: int, values: Sequence[float]) -> Any:
        types = _types()
        n = len(self.joint_names)
        msg = types['JointTrajectory']()
        _set_stamp(msg.header.stamp, t_ns)
        msg.header.frame_id = self.frame_id
        msg.joint_names = list(self.joint_names)
        point = types['JointTrajectoryPoint']()
        point.positions = [float(v) for v in values[:n]]
        point.velocities = [float(v) for v in values[n : 2 * n]]
        point.accelerations = [float(v) for v in values[2 * n :]]
        msg.points = [point]
        return msg

    def _read(self, buf: bytes) -> tuple[int, tuple[float, ...]]:
        t_ns, names, positions, velocities, accelerations = read_trajectory_point(buf)
        if names != [n.encode() for n in self.joint_names]:
            raise MalformedMessageError('joint names differ')
        return t_ns, positions + velocities + accelerations


class ClockEncoder(_Encoder):
    """rosgraph_msgs/Clock; ``encode(t_ns)`` returns the serialized message."""

    type_name = 'Clock'
    size = 0

    def __init__(self) -> None:
        b = _Builder()
        stamp = b.time()
        super().__init__(b.buf, stamp, None)

    def encode(self, t_ns: int) -> bytes:
        """The Clock at ``t_ns``."""
        if self.fast:
            sec, nanosec = divmod(t_ns, NS_PER_S)
            try:
                return _CLOCK.pack(_CDR_LE, sec, nanosec)
            except struct.error as exc:
                raise ValueError(f'cannot encode Clock at t = {t_ns} ns: {exc}') from None
        return self._serialize(t_ns, ())

    def message(self, t_ns: int, values: Sequence[float]) -> Any:
        msg = _types()['Clock']()
        _set_stamp(msg.clock, t_ns)
        return msg

    def _read(self, buf: bytes) -> tuple[int, tuple[float, ...]]:
        return read_clock(buf), ()


class Float64Encoder(_Encoder):
    """std_msgs/Float64; ``encode(value)`` returns the serialized message."""

    type_name = 'Float64'
    size = 1

    def __init__(self) -> None:
        b = _Builder()
        b.align(8)
        offset = len(b.buf)
        b.buf += _F64.pack(0.0)
        super().__init__(b.buf, None, offset)

    def encode(self, value: float) -> bytes:
        """The Float64 holding ``value``."""
        if self.fast:
            return _FLOAT64.pack(_CDR_LE, value)
        return self._serialize(0, (value,))

    def message(self, t_ns: int, values: Sequence[float]) -> Any:
        return _types()['Float64'](data=float(values[0]))

    def _read(self, buf: bytes) -> tuple[int, tuple[float, ...]]:
        return 0, (read_float64(buf),)
