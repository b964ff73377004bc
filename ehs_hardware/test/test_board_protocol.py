# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The board protocol, versions 1 and 2, against the layout tables of docs/hardware.md,
typed in here.

Frames are built byte by byte from the documented offsets (not with the module's struct
formats), the CRC is checked against the CRC-32/ISO-HDLC check value and a bitwise CRC
written here, the version-2 MAC against HMAC-SHA256 computed here and the documented test
vector, and sequence arithmetic against RFC 1982 cases worked by hand.
"""

from __future__ import annotations

import hashlib
import hmac
import random
import socket
import struct
from pathlib import Path

import pytest

from ehs_hardware.board.claim import (
    Claim,
    ClaimAccepted,
    ClaimRefused,
    Refusal,
    Release,
    decode_board_frame,
    decode_driver_frame,
    encode_accepted,
    encode_claim,
    encode_refused,
    encode_release,
)
from ehs_hardware.board.mac import FrameMac
from ehs_hardware.board.protocol import (
    COMMAND_SIZE,
    COMMAND_V2_SIZE,
    SENSOR_SIZE,
    SENSOR_V2_SIZE,
    CommandFrame,
    Fault,
    Reject,
    Rejected,
    SensorFrame,
    Status,
    crc32,
    decode_command,
    decode_sensor,
    encode_command,
    encode_sensor,
    seq_add,
    seq_diff,
)


def bitwise_crc32(data: bytes) -> int:
    """CRC-32/ISO-HDLC from its definition: reflected poly 0xEDB88320, init and xorout ~0."""
    crc = 0xFFFFFFFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0xEDB88320 if crc & 1 else crc >> 1
    return crc ^ 0xFFFFFFFF


def le(value: int, width: int, signed: bool = False) -> bytes:
    return value.to_bytes(width, 'little', signed=signed)


SENSOR = SensorFrame(
    boot_id=0xDEADBEEF,
    seq=0xFFFFFFFE,
    board_time_us=(1 << 40) + 123,
    encoder_counts=-123456,
    adc_a=40000,
    adc_b=-7,
    dac_applied=-32768,
    rx_command_seq=77,
    applied_seq=76,
    switch_time_us=(1 << 40) + 100,
    status=Status.AMP_ENABLED | Status.ARMED | Status.DAC_FROM_COMMAND,
    faults=Fault(0),
    commands_accepted=65535,
    commands_rejected=3,
)
COMMAND = CommandFrame(boot_id=0xDEADBEEF, seq=5, answers_seq=0xFFFFFFFE, dac=-1234, arm=True)


def sensor_bytes_by_hand(f: SensorFrame, version: int = 1) -> bytes:
    body = (
        b'EHSS'  # 0  magic
        + le(version, 1)  # 4  version
        + le(0, 1)  # 5  flags
        + le(72 if version == 1 else 96, 2)  # 6  length
        + le(f.boot_id, 4)  # 8
        + le(f.seq, 4)  # 12
        + le(f.board_time_us, 8)  # 16
        + le(f.encoder_counts, 4, True)  # 24
        + le(f.adc_a, 4, True)  # 28
        + le(f.adc_b, 4, True)  # 32
        + le(f.dac_applied, 4, True)  # 36
        + le(f.rx_command_seq, 4)  # 40
        + le(f.applied_seq, 4)  # 44
        + le(f.switch_time_us, 8)  # 48
        + le(int(f.status), 4)  # 56
        + le(int(f.faults), 4)  # 60
        + le(f.commands_accepted, 2)  # 64
        + le(f.commands_rejected, 2)  # 66
    )
    if version == 2:
        return body  # the caller appends the version-2 fields and the MAC
    return body + le(bitwise_crc32(body), 4)  # 68 crc


def command_bytes_by_hand(c: CommandFrame) -> bytes:
    body = (
        b'EHSC'
        + le(1, 1)
        + le(1 if c.arm else 0, 1)
        + le(28, 2)
        + le(c.boot_id, 4)
        + le(c.seq, 4)
        + le(c.answers_seq, 4)
        + le(c.dac, 4, True)
    )
    return body + le(bitwise_crc32(body), 4)


def test_crc_is_crc32_iso_hdlc() -> None:
    assert crc32(b'123456789') == 0xCBF43926
    assert bitwise_crc32(b'123456789') == 0xCBF43926
    assert crc32(b'') == 0


def test_sizes_and_layouts_match_the_documented_tables() -> None:
    assert (SENSOR_SIZE, COMMAND_SIZE) == (72, 28)
    assert encode_sensor(SENSOR) == sensor_bytes_by_hand(SENSOR)
    assert encode_command(COMMAND) == command_bytes_by_hand(COMMAND)


def test_round_trip() -> None:
    assert decode_sensor(sensor_bytes_by_hand(SENSOR)) == SENSOR
    assert decode_command(command_bytes_by_hand(COMMAND)) == COMMAND
    disarmed = CommandFrame(1, 0, 0, 0, False)
    assert decode_command(encode_command(disarmed)) == disarmed


@pytest.mark.parametrize(
    ('data', 'reason'),
    [
        (b'', Reject.LENGTH),
        (b'EHSS\x01\x00', Reject.LENGTH),
        (sensor_bytes_by_hand(SENSOR)[:-1], Reject.LENGTH),
        (sensor_bytes_by_hand(SENSOR) + b'\x00', Reject.LENGTH),
        (b'XHSS' + sensor_bytes_by_hand(SENSOR)[4:], Reject.MAGIC),
        (command_bytes_by_hand(COMMAND), Reject.MAGIC),  # a command is not a sensor frame
        (b'EHSS\x02' + sensor_bytes_by_hand(SENSOR)[5:], Reject.VERSION),
        (b'EHSS\x01\x00' + le(60, 2) + sensor_bytes_by_hand(SENSOR)[8:], Reject.LENGTH),
    ],
)
def test_sensor_rejections(data: bytes, reason: Reject) -> None:
    out = decode_sensor(data)
    assert isinstance(out, Rejected)
    assert out.reason is reason


def test_command_rejections() -> None:
    good = command_bytes_by_hand(COMMAND)
    assert decode_command(good[:20]).reason is Reject.LENGTH  # type: ignore[union-attr]
    assert decode_command(sensor_bytes_by_hand(SENSOR)).reason is Reject.MAGIC  # type: ignore[union-attr]
    assert decode_command(good[:4] + b'\x09' + good[5:]).reason is Reject.VERSION  # type: ignore[union-attr]


@pytest.mark.parametrize('which', ['sensor', 'command'])
def test_every_single_bit_flip_after_the_header_is_a_crc_rejection(which: str) -> None:
    good = sensor_bytes_by_hand(SENSOR) if which == 'sensor' else command_bytes_by_hand(COMMAND)
    decode = decode_sensor if which == 'sensor' else decode_command
    for i in range(8, len(good)):
        for bit in range(8):
            bad = bytearray(good)
            bad[i] ^= 1 << bit
            out = decode(bytes(bad))
            assert isinstance(out, Rejected), (i, bit)
            assert out.reason is Reject.CRC


def test_flag_bits_of_the_command_header_are_covered_by_the_crc() -> None:
    good = bytearray(command_bytes_by_hand(COMMAND))
    good[5] ^= 1  # arm flag flipped in transit: the CRC catches it
    assert decode_command(bytes(good)).reason is Reject.CRC  # type: ignore[union-attr]


def test_field_widths_are_enforced_on_encode() -> None:
    from dataclasses import replace

    with pytest.raises(ValueError, match='seq'):
        encode_sensor(replace(SENSOR, seq=1 << 32))
    with pytest.raises(ValueError, match='encoder_counts'):
        encode_sensor(replace(SENSOR, encoder_counts=1 << 31))
    with pytest.raises(ValueError, match='dac'):
        encode_command(replace(COMMAND, dac=-(1 << 31) - 1))
    with pytest.raises(TypeError):
        encode_command(replace(COMMAND, dac=1.5))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match='status 0x80 sets reserved bits 0x80'):
        encode_sensor(replace(SENSOR, status=Status(1 << 7)))
    with pytest.raises(ValueError, match='faults 0x40 sets reserved bits'):
        encode_sensor(replace(SENSOR, faults=Fault(1 << 6)), AUTH)


def test_serial_number_arithmetic_across_the_wrap() -> None:
    top = (1 << 32) - 1
    assert seq_add(top, 1) == 0
    assert seq_add(top, 3) == 2
    assert seq_diff(0, top) == 1  # 0 comes right after 2^32 - 1
    assert seq_diff(top, 0) == -1
    assert seq_diff(2, top - 1) == 4
    assert seq_diff(5, 5) == 0
    assert seq_diff(1 << 31, 0) == -(1 << 31)  # exactly half way: taken as older
    assert seq_diff((1 << 31) - 1, 0) == (1 << 31) - 1


def test_struct_reads_documented_offsets() -> None:
    data = encode_sensor(SENSOR)
    assert struct.unpack_from('<Q', data, 16)[0] == SENSOR.board_time_us
    assert struct.unpack_from('<i', data, 36)[0] == SENSOR.dac_applied
    assert struct.unpack_from('<Q', data, 48)[0] == SENSOR.switch_time_us
    assert struct.unpack_from('<I', data, 68)[0] == crc32(data[:68])


# -- version 2 -------------------------------------------------------------------------------
DOCS = Path(__file__).resolve().parents[2] / 'docs' / 'hardware.md'
#: The test vector of docs/hardware.md §1.12.
VECTOR_KEY = bytes(range(0x00, 0x20))
VECTOR_DRIVER_NONCE = bytes(range(0x20, 0x30))
VECTOR_BOARD_NONCE = bytes(range(0x30, 0x40))
VECTOR_SESSION_KEY = '5f332e13318e9702728c8e22791e675c8b1a6d6f639048746df514baf02a08b4'
VECTOR_CLAIM = '4548534802002800202122232425262728292a2b2c2d2e2fad14cd764f705cb677144a88343b47ce'
VECTOR_ACCEPTED = (
    '45485341020040000d0c0b0a00000000202122232425262728292a2b2c2d2e2f'
    '303132333435363738393a3b3c3d3e3fbb4721708dde0d9b1bba67884966f84c'
)
VECTOR_COMMAND = '45485343020128000d0c0b0a05000000070000002efbffff27d0725c9bb70abf7fe34cca43e5d616'
SENSOR_2 = SensorFrame(
    **{
        **SENSOR.__dict__,
        'claims_refused': 3,
        'unauthenticated': 65535,
        'intruder_ip': socket.inet_aton('192.168.1.77'),
        'intruder_port': 50123,
    }
)


def hmac16(key: bytes, data: bytes) -> bytes:
    """The MAC field by its definition: HMAC-SHA256, the first 16 bytes."""
    return hmac.new(key, data, hashlib.sha256).digest()[:16]


def session_key_by_hand(rig: bytes, driver_nonce: bytes, board_nonce: bytes) -> bytes:
    return hmac.new(rig, b'EHS2 session' + driver_nonce + board_nonce, hashlib.sha256).digest()


def sensor_v2_bytes_by_hand(f: SensorFrame, key: bytes) -> bytes:
    body = (
        sensor_bytes_by_hand(f, version=2)
        + le(f.claims_refused, 2)  # 68
        + le(f.unauthenticated, 2)  # 70
        + f.intruder_ip  # 72 (network order)
        + le(f.intruder_port, 2)  # 76
        + le(0, 2)  # 78 reserved
    )
    return body + hmac16(key, body)  # 80 mac


def command_v2_bytes_by_hand(c: CommandFrame, key: bytes) -> bytes:
    body = (
        b'EHSC'
        + le(2, 1)
        + le(1 if c.arm else 0, 1)
        + le(40, 2)
        + le(c.boot_id, 4)
        + le(c.seq, 4)
        + le(c.answers_seq, 4)
        + le(c.dac, 4, True)
    )
    return body + hmac16(key, body)  # 24 mac


SESSION = session_key_by_hand(VECTOR_KEY, VECTOR_DRIVER_NONCE, VECTOR_BOARD_NONCE)
AUTH = FrameMac(SESSION)


def test_v2_sizes_and_layouts_match_the_documented_tables() -> None:
    assert (SENSOR_V2_SIZE, COMMAND_V2_SIZE) == (96, 40)
    assert encode_sensor(SENSOR_2, AUTH) == sensor_v2_bytes_by_hand(SENSOR_2, SESSION)
    assert encode_command(COMMAND, AUTH) == command_v2_bytes_by_hand(COMMAND, SESSION)
    assert decode_sensor(sensor_v2_bytes_by_hand(SENSOR_2, SESSION), AUTH) == SENSOR_2
    assert decode_command(command_v2_bytes_by_hand(COMMAND, SESSION), AUTH) == COMMAND
    assert SENSOR_2.intruder == '192.168.1.77:50123'
    assert SENSOR.intruder is None


def test_the_documented_test_vector() -> None:
    session = FrameMac.session(VECTOR_KEY, VECTOR_DRIVER_NONCE, VECTOR_BOARD_NONCE)
    assert session.key.hex() == VECTOR_SESSION_KEY == SESSION.hex()
    rig = FrameMac(VECTOR_KEY)
    assert encode_claim(Claim(VECTOR_DRIVER_NONCE), rig).hex() == VECTOR_CLAIM
    accepted = ClaimAccepted(0x0A0B0C0D, VECTOR_DRIVER_NONCE, VECTOR_BOARD_NONCE)
    assert encode_accepted(accepted, rig).hex() == VECTOR_ACCEPTED
    command = CommandFrame(boot_id=0x0A0B0C0D, seq=5, answers_seq=7, dac=-1234, arm=True)
    assert encode_command(command, session).hex() == VECTOR_COMMAND
    assert command_v2_bytes_by_hand(command, SESSION).hex() == VECTOR_COMMAND
    docs = ''.join(DOCS.read_text(encoding='utf-8').split())  # hex may wrap in the docs
    for value in (VECTOR_SESSION_KEY, VECTOR_CLAIM, VECTOR_ACCEPTED, VECTOR_COMMAND):
        assert value in docs


@pytest.mark.parametrize('which', ['sensor', 'command'])
def test_every_single_bit_flip_of_a_v2_frame_is_rejected(which: str) -> None:
    if which == 'sensor':
        good, decode = sensor_v2_bytes_by_hand(SENSOR_2, SESSION), decode_sensor
    else:
        good, decode = command_v2_bytes_by_hand(COMMAND, SESSION), decode_command
    for i in range(len(good)):
        for bit in range(8):
            bad = bytearray(good)
            bad[i] ^= 1 << bit
            out = decode(bytes(bad), AUTH)
            assert isinstance(out, Rejected), (i, bit)
            expected = {4: Reject.VERSION, 6: Reject.LENGTH, 7: Reject.LENGTH}.get(i, Reject.MAC)
            assert out.reason is (Reject.MAGIC if i < 4 else expected), (i, bit)


def test_a_v2_frame_under_another_key_or_version_is_rejected() -> None:
    other = FrameMac(session_key_by_hand(VECTOR_KEY, VECTOR_DRIVER_NONCE, bytes(16)))
    assert decode_sensor(encode_sensor(SENSOR_2, other), AUTH).reason is Reject.MAC  # type: ignore[union-attr]
    assert decode_command(encode_command(COMMAND, other), AUTH).reason is Reject.MAC  # type: ignore[union-attr]
    # a version-1 frame is never taken in version 2, nor the other way round
    assert decode_command(encode_command(COMMAND), AUTH).reason is Reject.VERSION  # type: ignore[union-attr]
    assert decode_command(encode_command(COMMAND, AUTH)).reason is Reject.VERSION  # type: ignore[union-attr]


def test_claim_frames_round_trip_and_are_told_apart() -> None:
    rig = FrameMac(VECTOR_KEY)
    claim = Claim(VECTOR_DRIVER_NONCE)
    accepted = ClaimAccepted(7, VECTOR_DRIVER_NONCE, VECTOR_BOARD_NONCE)
    refused = ClaimRefused(
        7, socket.inet_aton('10.1.2.3'), 50700, Refusal.ARMED | Refusal.OWNER_LIVE, bytes(16)
    )
    release = Release(7, 42)
    command = encode_command(COMMAND, AUTH)
    assert decode_driver_frame(encode_claim(claim, rig), rig, None) == claim
    assert decode_driver_frame(encode_release(release, AUTH), rig, AUTH) == release
    assert decode_driver_frame(command, rig, AUTH) == COMMAND
    assert decode_board_frame(encode_accepted(accepted, rig), rig, None) == accepted
    assert decode_board_frame(encode_refused(refused, rig), rig, None) == refused
    assert refused.owner == '10.1.2.3:50700'
    sensor = encode_sensor(SENSOR_2, AUTH)
    assert decode_board_frame(sensor, rig, AUTH) == SENSOR_2
    # without the right key, or without a session, nothing is taken
    wrong = FrameMac(bytes(32))
    assert decode_driver_frame(encode_claim(claim, wrong), rig, None).reason is Reject.MAC  # type: ignore[union-attr]
    assert decode_driver_frame(command, rig, None).reason is Reject.MAC  # type: ignore[union-attr]
    assert decode_driver_frame(encode_release(release, AUTH), rig, None).reason is Reject.MAC  # type: ignore[union-attr]
    assert decode_board_frame(sensor, rig, None).reason is Reject.MAC  # type: ignore[union-attr]
    assert decode_board_frame(encode_accepted(accepted, wrong), rig, None).reason is Reject.MAC  # type: ignore[union-attr]
    # a claim is not what a driver receives, a sensor frame not what a board receives
    assert decode_board_frame(encode_claim(claim, rig), rig, AUTH).reason is Reject.MAGIC  # type: ignore[union-attr]
    assert decode_driver_frame(sensor, rig, AUTH).reason is Reject.MAGIC  # type: ignore[union-attr]


def test_the_dispatching_decoders_never_raise_on_bad_bytes() -> None:
    rig = FrameMac(VECTOR_KEY)
    rng = random.Random(26)
    heads = [b'EHSH', b'EHSA', b'EHSN', b'EHSX', b'EHSS', b'EHSC', b'XXXX']
    for _ in range(3000):
        head = rng.choice(heads) + bytes([rng.randrange(4), rng.randrange(256)])
        size = rng.choice([0, 8, 32, 40, 52, 64, 96, rng.randrange(200)])
        data = (head + struct.pack('<H', size) + rng.randbytes(size))[: rng.randrange(110)]
        for decode in (decode_driver_frame, decode_board_frame):
            out = decode(data, rig, rng.choice([None, AUTH]))
            assert isinstance(out, Rejected), data


def _set(frame: bytes, offset: int, value: bytes, key: bytes | None) -> bytes:
    """``frame`` with ``value`` at ``offset``, its CRC (``key`` None) or MAC made again: a
    valid frame of another protocol revision, not a corrupt one."""
    tail = 4 if key is None else 16
    body = bytearray(frame[:-tail])
    body[offset : offset + len(value)] = value
    if key is None:
        return bytes(body) + le(bitwise_crc32(bytes(body)), 4)
    return bytes(body) + hmac16(key, bytes(body))


def _reserved(out: object) -> str:
    assert isinstance(out, Rejected), out
    assert out.reason is Reject.RESERVED, out
    return out.detail


@pytest.mark.parametrize(
    ('offset', 'value', 'field'),
    [
        (5, b'\x80', 'flags'),
        (56, le(int(SENSOR.status) | 1 << 7, 4), 'status'),  # bits 7-31 reserved
        (60, le(1 << 6, 4), 'faults'),  # bits 6-31 reserved
    ],
)
@pytest.mark.parametrize('version', [1, 2])
def test_a_sensor_frame_with_a_reserved_bit_set_is_rejected(
    version: int, offset: int, value: bytes, field: str
) -> None:
    if version == 1:
        data, key, auth = sensor_bytes_by_hand(SENSOR), None, None
    else:
        data, key, auth = sensor_v2_bytes_by_hand(SENSOR_2, SESSION), SESSION, AUTH
    same = _set(data, offset, data[offset : offset + len(value)], key)
    assert isinstance(decode_sensor(same, auth), SensorFrame)
    assert _reserved(decode_sensor(_set(data, offset, value, key), auth)).startswith(field)


def test_the_reserved_field_of_a_v2_sensor_frame_must_be_0() -> None:
    data = sensor_v2_bytes_by_hand(SENSOR_2, SESSION)
    assert 'reserved 0x1 ' in _reserved(decode_sensor(_set(data, 78, le(1, 2), SESSION), AUTH))


@pytest.mark.parametrize('version', [1, 2])
def test_a_command_with_a_reserved_flag_bit_set_is_rejected(version: int) -> None:
    """Only bit 0 (ARM) of a command's flags has a meaning: a command asking for more than
    this driver knows moves nothing."""
    if version == 1:
        data, key, auth = command_bytes_by_hand(COMMAND), None, None
    else:
        data, key, auth = command_v2_bytes_by_hand(COMMAND, SESSION), SESSION, AUTH
    for flags in (0x00, 0x01):
        frame = decode_command(_set(data, 5, bytes([flags]), key), auth)
        assert isinstance(frame, CommandFrame)
        assert frame.arm is bool(flags)
    for flags in (0x02, 0x03, 0x80):
        detail = _reserved(decode_command(_set(data, 5, bytes([flags]), key), auth))
        assert detail == f'flags 0x{flags:x} sets reserved bits 0x{flags & ~1:x}'


def test_claim_phase_frames_with_a_reserved_bit_or_field_set_are_rejected() -> None:
    rig = FrameMac(VECTOR_KEY)
    claim = encode_claim(Claim(VECTOR_DRIVER_NONCE), rig)
    accepted = encode_accepted(ClaimAccepted(7, VECTOR_DRIVER_NONCE, VECTOR_BOARD_NONCE), rig)
    refused = encode_refused(
        ClaimRefused(7, socket.inet_aton('10.1.2.3'), 50700, Refusal.ARMED, bytes(16)), rig
    )
    release = encode_release(Release(7, 42), AUTH)
    bad = [
        (decode_driver_frame, _set(claim, 5, b'\x01', VECTOR_KEY), None, 'flags'),
        (decode_driver_frame, _set(release, 5, b'\x04', SESSION), AUTH, 'flags'),
        (decode_board_frame, _set(accepted, 5, b'\x01', VECTOR_KEY), None, 'flags'),
        (decode_board_frame, _set(accepted, 12, le(9, 4), VECTOR_KEY), None, 'reserved'),
        (decode_board_frame, _set(refused, 18, b'\x08', VECTOR_KEY), None, 'reasons'),
        (decode_board_frame, _set(refused, 19, b'\x01', VECTOR_KEY), None, 'reserved'),
    ]
    for decode, data, session, field in bad:
        assert _reserved(decode(data, rig, session)).startswith(field), (data.hex(), field)
