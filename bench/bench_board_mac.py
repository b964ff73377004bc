# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Cost of the board protocol's authentication per frame, against the loop's period.

Times (``timeit``, best of ``--repeat`` rounds of ``--number`` calls) the encode and the
decode of one sensor frame (the board encodes, the driver decodes) and of one command
frame (the driver encodes, the board decodes), in protocol version 2 (HMAC-SHA256 MAC
under the session key) and version 1 (CRC-32, unauthenticated), and prints µs per frame
and per period: every period costs one sensor and one command frame, each encoded once
and decoded once, against the 1 ms period of the loop. Quote ``bench_offline.py`` beside
these numbers: the machine's speed and load shift them.

Usage::

    .venv/bin/python bench/bench_board_mac.py [--number 20000 --repeat 5 --period 1e-3]
"""

from __future__ import annotations

import argparse
import platform
import secrets
import timeit
from collections.abc import Callable

from ehs_hardware.board.claim import decode_board_frame, decode_driver_frame
from ehs_hardware.board.mac import FrameMac
from ehs_hardware.board.protocol import (
    CommandFrame,
    Fault,
    SensorFrame,
    Status,
    decode_command,
    decode_sensor,
    encode_command,
    encode_sensor,
)

SENSOR = SensorFrame(
    boot_id=0x12345678,
    seq=123_456,
    board_time_us=123_456_000,
    encoder_counts=-4321,
    adc_a=20_000,
    adc_b=19_000,
    dac_applied=1234,
    rx_command_seq=99_999,
    applied_seq=99_998,
    switch_time_us=123_455_300,
    status=Status.AMP_ENABLED | Status.ARMED | Status.DAC_FROM_COMMAND,
    faults=Fault(0),
    commands_accepted=500,
    commands_rejected=2,
)
COMMAND = CommandFrame(boot_id=0x12345678, seq=100_000, answers_seq=123_456, dac=1300, arm=True)


def best_us(call: Callable[[], object], number: int, repeat: int) -> float:
    """Best µs per call over ``repeat`` rounds of ``number`` calls."""
    return min(timeit.repeat(call, number=number, repeat=repeat)) / number * 1e6


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--number', type=int, default=20_000)
    parser.add_argument('--repeat', type=int, default=5)
    parser.add_argument('--period', type=float, default=1e-3, help='loop period [s]')
    a = parser.parse_args()
    rig = FrameMac(secrets.token_bytes(32))
    auth = FrameMac.session(rig.key, secrets.token_bytes(16), secrets.token_bytes(16))
    sensor_v2, command_v2 = encode_sensor(SENSOR, auth), encode_command(COMMAND, auth)
    sensor_v1, command_v1 = encode_sensor(SENSOR), encode_command(COMMAND)
    assert decode_board_frame(sensor_v2, rig, auth) == SENSOR
    assert decode_driver_frame(command_v2, rig, auth) == COMMAND
    n, r = a.number, a.repeat
    rows = {
        'v2': (
            best_us(lambda: encode_sensor(SENSOR, auth), n, r),
            best_us(lambda: decode_board_frame(sensor_v2, rig, auth), n, r),
            best_us(lambda: encode_command(COMMAND, auth), n, r),
            best_us(lambda: decode_driver_frame(command_v2, rig, auth), n, r),
        ),
        'v1': (
            best_us(lambda: encode_sensor(SENSOR), n, r),
            best_us(lambda: decode_sensor(sensor_v1), n, r),
            best_us(lambda: encode_command(COMMAND), n, r),
            best_us(lambda: decode_command(command_v1), n, r),
        ),
    }
    mac_only = best_us(lambda: auth.tag(sensor_v2[:-16]), n, r)
    print(f'python {platform.python_version()}, {n} calls x {r} rounds (best), µs per call')
    print('version  sensor enc  sensor dec  command enc  command dec  per period  of period')
    period_us = a.period * 1e6
    for version, (se, sd, ce, cd) in rows.items():
        total = se + sd + ce + cd
        print(
            f'{version:7}  {se:10.2f}  {sd:10.2f}  {ce:11.2f}  {cd:11.2f}  {total:10.2f}'
            f'  {100.0 * total / period_us:8.2f} %'
        )
    extra = sum(rows['v2']) - sum(rows['v1'])
    print(f'one HMAC-SHA256 tag of a sensor frame: {mac_only:.2f} µs')
    print(
        f'authentication adds {extra:.2f} µs per period ({100.0 * extra / period_us:.2f} % of '
        f'the {period_us:g} µs period), split between the board and the driver'
    )
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
