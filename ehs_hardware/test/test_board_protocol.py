# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The board protocol v1 against the layout tables of docs/hardware.md, typed in here.

Frames are built byte by byte from the documented offsets (not with the module's struct
formats), the CRC is checked against the CRC-32/ISO-HDLC check value and a bitwise CRC
written here, and sequence arithmetic against RFC 1982 cases worked by hand.
"""

from __future__ import annotations

import struct

import pytest

from ehs_hardware.board.protocol import (
    COMMAND_SIZE,
    SENSOR_SIZE,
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


def sensor_bytes_by_hand(f: SensorFrame) -> bytes:
    body = (
        b'EHSS'  # 0  magic
        + le(1, 1)  # 4  version
        + le(0, 1)  # 5  flags
        + le(72, 2)  # 6  length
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
