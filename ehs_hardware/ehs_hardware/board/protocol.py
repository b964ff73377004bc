# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The I/O-board protocol over UDP, versions 1 and 2 (docs/hardware.md §1 is its reference).

Two frames carry the loop, both little-endian ``struct`` layouts:

- the **sensor frame** (board → driver, one per sample): boot id, sample sequence,
  board time [µs], encoder counts, two pressure ADC codes, the DAC code applied, the command
  sequence it came from and when it switched, status and latched fault bits, the board's
  command counters; version 2 adds the board's claim and authentication counters and the
  address of the latest intruder;
- the **command frame** (driver → board): the boot id and sensor sequence it answers, its
  own sequence, the DAC code and the arm flag.

**Version 2** (the default): every frame ends in a 16-byte MAC under the session's key
(:mod:`ehs_hardware.board.mac`; the claim frames that open a session are
:mod:`ehs_hardware.board.claim`). Pass the session's :class:`~ehs_hardware.board.mac.FrameMac`
as ``auth`` to the encoders and decoders. **Version 1** (``auth=None``, only behind an
explicit insecure mode) ends in a CRC-32 instead and authenticates nothing.

CRC (version 1): CRC-32/ISO-HDLC as computed by :func:`zlib.crc32` (polynomial 0x04C11DB7,
reflected input and output, init 0xFFFFFFFF, final xor 0xFFFFFFFF; check value 0xCBF43926
for the ASCII bytes ``123456789``), over every byte of the frame before the CRC field, stored
as a little-endian u32 in the last four bytes.

Sequences are u32 serial numbers (RFC 1982 arithmetic, :func:`seq_diff`): they wrap from
2³² − 1 to 0 and are compared by signed distance, never with ``<``.

:func:`decode_sensor` and :func:`decode_command` return either the typed frame or a
:class:`Rejected` with the :class:`Reject` reason; they never raise on bad bytes.
"""

from __future__ import annotations

import enum
import socket
import struct
import zlib
from dataclasses import dataclass
from typing import Any

from ehs_hardware.board.mac import FrameMac

__all__ = [
    'COMMAND_FORMAT',
    'COMMAND_MAGIC',
    'COMMAND_SIZE',
    'COMMAND_V2_FORMAT',
    'COMMAND_V2_SIZE',
    'FLAG_ARM',
    'HELLO_BOOT_ID',
    'PROTOCOL_VERSION',
    'SENSOR_FORMAT',
    'SENSOR_MAGIC',
    'SENSOR_SIZE',
    'SENSOR_V2_FORMAT',
    'SENSOR_V2_SIZE',
    'SEQ_MODULUS',
    'VERSION_1',
    'VERSION_2',
    'CommandFrame',
    'Fault',
    'Reject',
    'Rejected',
    'SensorFrame',
    'Status',
    'check_header',
    'check_mac',
    'check_reserved',
    'crc32',
    'decode_command',
    'decode_sensor',
    'encode_command',
    'encode_sensor',
    'seq_add',
    'seq_diff',
]

#: Version 1: CRC-32, no authentication (insecure mode only); version 2: MAC (the default).
VERSION_1 = 1
VERSION_2 = 2
PROTOCOL_VERSION = VERSION_2
SENSOR_MAGIC = b'EHSS'
COMMAND_MAGIC = b'EHSC'
#: Sequences and the board's command counters wrap at these moduli.
SEQ_MODULUS = 1 << 32
COUNTER_MODULUS = 1 << 16
#: Version 1: a command frame with this boot id is a HELLO: it claims the board for its
#: sender and is never a command (a board never boots with id 0). Version 2 claims with a
#: claim frame (:mod:`ehs_hardware.board.claim`).
HELLO_BOOT_ID = 0
#: Bit 0 of the command frame's flags byte: amplifier enable requested.
FLAG_ARM = 0x01

# magic, version, flags, length, boot_id, seq, board_time_us, encoder, adc_a, adc_b,
# dac_applied, rx_command_seq, applied_seq, switch_time_us, status, faults,
# commands_accepted, commands_rejected, (crc)
SENSOR_FORMAT = '<4sBBHIIQiiiiIIQIIHHI'
# magic, version, flags, length, boot_id, seq, answers_seq, dac, (crc)
COMMAND_FORMAT = '<4sBBHIIIiI'
# version 2: the version-1 fields up to commands_rejected, then claims_refused,
# unauthenticated, intruder_ip, intruder_port, reserved, (mac)
SENSOR_V2_FORMAT = '<4sBBHIIQiiiiIIQIIHHHH4sHH16s'
# version 2: magic, version, flags, length, boot_id, seq, answers_seq, dac, (mac)
COMMAND_V2_FORMAT = '<4sBBHIIIi16s'
SENSOR_SIZE = struct.calcsize(SENSOR_FORMAT)
COMMAND_SIZE = struct.calcsize(COMMAND_FORMAT)
SENSOR_V2_SIZE = struct.calcsize(SENSOR_V2_FORMAT)
COMMAND_V2_SIZE = struct.calcsize(COMMAND_V2_FORMAT)
_SENSOR = struct.Struct(SENSOR_FORMAT)
_COMMAND = struct.Struct(COMMAND_FORMAT)
_SENSOR_V2 = struct.Struct(SENSOR_V2_FORMAT[:-3])  # without the MAC
_COMMAND_V2 = struct.Struct(COMMAND_V2_FORMAT[:-3])
_HEADER = struct.Struct('<4sBBH')
_NO_ADDRESS = bytes(4)

_U16 = (0, (1 << 16) - 1)
_U32 = (0, (1 << 32) - 1)
_U64 = (0, (1 << 64) - 1)
_I32 = (-(1 << 31), (1 << 31) - 1)


class Status(enum.IntFlag):
    """Status bits of the sensor frame (the state at the sampling instant)."""

    AMP_ENABLED = 1 << 0  # amplifier enable output is high
    ARMED = 1 << 1  # the board accepted an arm request and holds no latched fault
    ESTOP = 1 << 2  # E-stop input pressed (loop open) right now
    WATCHDOG = 1 << 3  # no valid command for the watchdog time (or none since boot)
    DAC_FROM_COMMAND = 1 << 4  # the DAC holds the value of command `applied_seq`
    DAC_CLAMPED = 1 << 5  # that command's DAC code was clamped to the board's DAC range
    NEXT_TICK = 1 << 6  # the board applies commands at the next sample (else on arrival)


class Fault(enum.IntFlag):
    """Latched fault bits: set by the cause, cleared only by a disarmed command once the
    cause is gone. Any latched fault keeps the amplifier disabled and the DAC at 0 V."""

    ESTOP = 1 << 0  # the E-stop was pressed
    WATCHDOG = 1 << 1  # the board watchdog tripped while armed
    BOOT = 1 << 2  # the board (re)started; set at power-up
    ENCODER = 1 << 3  # encoder signal error (firmware: A/B illegal transition, line break)
    ADC = 1 << 4  # a pressure transducer out of its live range (4-20 mA: below 3.6 mA)
    AMPLIFIER = 1 << 5  # the amplifier's fault output is active


_STATUS_BITS = sum(Status)
_FAULT_BITS = sum(Fault)


class Reject(enum.Enum):
    """Why a datagram is not a frame."""

    LENGTH = 'length'
    MAGIC = 'magic'
    VERSION = 'version'
    CRC = 'crc'
    MAC = 'mac'  # version 2: no valid MAC (forged, corrupt, another session, or none)
    RESERVED = 'reserved'  # a valid frame with a reserved bit or field not 0 (another revision)


@dataclass(frozen=True)
class Rejected:
    """A datagram that is not a valid frame, and why."""

    reason: Reject
    detail: str


@dataclass(frozen=True)
class SensorFrame:
    """One sample as the board reports it (raw codes; calibration makes SI of them)."""

    boot_id: int
    seq: int
    board_time_us: int
    encoder_counts: int
    adc_a: int
    adc_b: int
    dac_applied: int
    rx_command_seq: int
    applied_seq: int
    switch_time_us: int
    status: Status
    faults: Fault
    commands_accepted: int = 0
    commands_rejected: int = 0
    #: Version 2 only (0 in version 1): claims the board refused since boot, mod 2¹⁶;
    #: datagrams it dropped as unauthenticated since boot, mod 2¹⁶; the IPv4 address (4
    #: bytes, network order) and port of the latest sender of either, other than the owner.
    claims_refused: int = 0
    unauthenticated: int = 0
    intruder_ip: bytes = _NO_ADDRESS
    intruder_port: int = 0

    @property
    def intruder(self) -> str | None:
        """``'HOST:PORT'`` of the latest intruder the board reports (None: none)."""
        if self.intruder_ip == _NO_ADDRESS and self.intruder_port == 0:
            return None
        return f'{socket.inet_ntoa(self.intruder_ip)}:{self.intruder_port}'


@dataclass(frozen=True)
class CommandFrame:
    """One valve command as the driver sends it."""

    boot_id: int
    seq: int
    answers_seq: int
    dac: int
    arm: bool

    @property
    def is_hello(self) -> bool:
        return self.boot_id == HELLO_BOOT_ID


def crc32(data: bytes) -> int:
    """CRC-32/ISO-HDLC of ``data`` (zlib's CRC-32; see the module docstring)."""
    return zlib.crc32(data) & 0xFFFFFFFF


def seq_diff(a: int, b: int) -> int:
    """Signed serial distance ``a − b`` of two u32 sequences, in [−2³¹, 2³¹).

    Positive: ``a`` is newer than ``b``. Correct across the wrap from 2³² − 1 to 0 as long
    as the two are less than 2³¹ apart (RFC 1982).
    """
    return ((a - b + (1 << 31)) % SEQ_MODULUS) - (1 << 31)


def seq_add(a: int, n: int) -> int:
    """``a + n`` modulo 2³²."""
    return (a + n) % SEQ_MODULUS


def _check(name: str, value: int, bounds: tuple[int, int]) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f'{name} must be an integer, got {value!r}')
    if not bounds[0] <= value <= bounds[1]:
        raise ValueError(f'{name} = {value} does not fit [{bounds[0]}, {bounds[1]}]')
    return value


def _bits(name: str, value: int, allowed: int) -> int:
    _check(name, value, _U32)
    if value & ~allowed:
        raise ValueError(f'{name} 0x{value:x} sets reserved bits 0x{value & ~allowed:x}')
    return value


def _sensor_fields(f: SensorFrame) -> tuple[int, ...]:
    """The checked fields of ``f`` common to both versions, after the header."""
    return (
        _check('boot_id', f.boot_id, _U32),
        _check('seq', f.seq, _U32),
        _check('board_time_us', f.board_time_us, _U64),
        _check('encoder_counts', f.encoder_counts, _I32),
        _check('adc_a', f.adc_a, _I32),
        _check('adc_b', f.adc_b, _I32),
        _check('dac_applied', f.dac_applied, _I32),
        _check('rx_command_seq', f.rx_command_seq, _U32),
        _check('applied_seq', f.applied_seq, _U32),
        _check('switch_time_us', f.switch_time_us, _U64),
        _bits('status', int(f.status), _STATUS_BITS),
        _bits('faults', int(f.faults), _FAULT_BITS),
        _check('commands_accepted', f.commands_accepted, _U16),
        _check('commands_rejected', f.commands_rejected, _U16),
    )


def encode_sensor(frame: SensorFrame, auth: FrameMac | None = None) -> bytes:
    """The wire bytes of a sensor frame: version 2 with the MAC of ``auth`` (the session's
    key), version 1 without (raises on a field that does not fit its width)."""
    f = frame
    if auth is not None:
        if not isinstance(f.intruder_ip, bytes) or len(f.intruder_ip) != 4:
            raise ValueError(f'intruder_ip must be 4 bytes, got {f.intruder_ip!r}')
        body = _SENSOR_V2.pack(
            SENSOR_MAGIC,
            VERSION_2,
            0,
            SENSOR_V2_SIZE,
            *_sensor_fields(f),
            _check('claims_refused', f.claims_refused, _U16),
            _check('unauthenticated', f.unauthenticated, _U16),
            f.intruder_ip,
            _check('intruder_port', f.intruder_port, _U16),
            0,
        )
        return auth.sign(body)
    body = _SENSOR.pack(SENSOR_MAGIC, VERSION_1, 0, SENSOR_SIZE, *_sensor_fields(f), 0)
    return body[:-4] + struct.pack('<I', crc32(body[:-4]))


def encode_command(frame: CommandFrame, auth: FrameMac | None = None) -> bytes:
    """The wire bytes of a command frame: version 2 with the MAC of ``auth`` (the session's
    key), version 1 without (raises on a field that does not fit its width)."""
    f = frame
    fields = (
        _check('boot_id', f.boot_id, _U32),
        _check('seq', f.seq, _U32),
        _check('answers_seq', f.answers_seq, _U32),
        _check('dac', f.dac, _I32),
    )
    flags = FLAG_ARM if f.arm else 0
    if auth is not None:
        return auth.sign(
            _COMMAND_V2.pack(COMMAND_MAGIC, VERSION_2, flags, COMMAND_V2_SIZE, *fields)
        )
    body = _COMMAND.pack(COMMAND_MAGIC, VERSION_1, flags, COMMAND_SIZE, *fields, 0)
    return body[:-4] + struct.pack('<I', crc32(body[:-4]))


def check_header(data: bytes, magic: bytes, version: int, size: int) -> Rejected | None:
    """Why ``data`` is not a frame of this magic, version and size by its header (None: it
    may be one; its CRC or MAC is checked next)."""
    if len(data) < _HEADER.size:
        return Rejected(Reject.LENGTH, f'{len(data)} bytes, shorter than the 8-byte header')
    got_magic, got_version, _flags, length = _HEADER.unpack_from(data)
    if got_magic != magic:
        return Rejected(Reject.MAGIC, f'magic {got_magic!r}, expected {magic!r}')
    if got_version != version:
        return Rejected(Reject.VERSION, f'version {got_version}, expected {version}')
    if length != size or len(data) != size:
        return Rejected(
            Reject.LENGTH, f'{len(data)} bytes, length field {length}, expected {size}'
        )
    return None


def check_mac(data: bytes, auth: FrameMac | None) -> Rejected | None:
    """Why the MAC of the version-2 frame ``data`` is not valid under ``auth`` (None: valid;
    no key at all is a rejection too: a sender without a session)."""
    if auth is None:
        return Rejected(Reject.MAC, 'no session: nothing is authenticated')
    if not auth.verify(data):
        return Rejected(Reject.MAC, 'MAC does not verify')
    return None


def check_reserved(field: str, value: int, allowed: int = 0) -> Rejected | None:
    """Why ``value`` of a frame's ``field`` sets a reserved bit (one outside ``allowed``;
    None: it sets none). A frame of another protocol revision is not guessed at."""
    extra = value & ~allowed
    if extra:
        return Rejected(Reject.RESERVED, f'{field} 0x{value:x} sets reserved bits 0x{extra:x}')
    return None


def _sensor_reserved(v: tuple[Any, ...], reserved: int) -> Rejected | None:
    for bad in (
        check_reserved('flags', v[2]),
        check_reserved('status', v[14], _STATUS_BITS),
        check_reserved('faults', v[15], _FAULT_BITS),
        check_reserved('reserved', reserved),
    ):
        if bad is not None:
            return bad
    return None


def _validate(data: bytes, magic: bytes, size: int) -> Rejected | None:
    bad = check_header(data, magic, VERSION_1, size)
    if bad is not None:
        return bad
    (stored,) = struct.unpack_from('<I', data, size - 4)
    computed = crc32(data[: size - 4])
    if stored != computed:
        return Rejected(Reject.CRC, f'crc 0x{stored:08x}, computed 0x{computed:08x}')
    return None


def _validate_v2(data: bytes, magic: bytes, size: int, auth: FrameMac | None) -> Rejected | None:
    bad = check_header(data, magic, VERSION_2, size)
    return bad if bad is not None else check_mac(data, auth)


def decode_sensor(data: bytes, auth: FrameMac | None = None) -> SensorFrame | Rejected:
    """A sensor frame from its wire bytes, or why they are not one: version 2 under the
    session key ``auth``, version 1 (CRC, insecure mode) without."""
    if auth is not None:
        bad = _validate_v2(data, SENSOR_MAGIC, SENSOR_V2_SIZE, auth)
        if bad is not None:
            return bad
        v = _SENSOR_V2.unpack_from(data)
        v2, reserved = v[18:22], v[22]
    else:
        bad = _validate(data, SENSOR_MAGIC, SENSOR_SIZE)
        if bad is not None:
            return bad
        v = _SENSOR.unpack(data)
        v2, reserved = (0, 0, _NO_ADDRESS, 0), 0
    bad = _sensor_reserved(v, reserved)
    if bad is not None:
        return bad
    return SensorFrame(
        boot_id=v[4],
        seq=v[5],
        board_time_us=v[6],
        encoder_counts=v[7],
        adc_a=v[8],
        adc_b=v[9],
        dac_applied=v[10],
        rx_command_seq=v[11],
        applied_seq=v[12],
        switch_time_us=v[13],
        status=Status(v[14]),
        faults=Fault(v[15]),
        commands_accepted=v[16],
        commands_rejected=v[17],
        claims_refused=v2[0],
        unauthenticated=v2[1],
        intruder_ip=v2[2],
        intruder_port=v2[3],
    )


def decode_command(data: bytes, auth: FrameMac | None = None) -> CommandFrame | Rejected:
    """A command frame from its wire bytes, or why they are not one: version 2 under the
    session key ``auth``, version 1 (CRC, insecure mode) without."""
    if auth is not None:
        bad = _validate_v2(data, COMMAND_MAGIC, COMMAND_V2_SIZE, auth)
        if bad is not None:
            return bad
        v = _COMMAND_V2.unpack_from(data)
    else:
        bad = _validate(data, COMMAND_MAGIC, COMMAND_SIZE)
        if bad is not None:
            return bad
        v = _COMMAND.unpack(data)
    bad = check_reserved('flags', v[2], FLAG_ARM)
    if bad is not None:
        return bad
    return CommandFrame(boot_id=v[4], seq=v[5], answers_seq=v[6], dac=v[7], arm=bool(v[2] & 1))
