# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Trip time of the emulated board's watchdog, and the sensor→command latency over loopback.

Starts ``ehs_board_emulator`` (a real process, UDP on 127.0.0.1), and ``--repeat`` times:
clears the power-up latch with disarmed commands, arms with a small command, streams for
0.2 s, then stops sending. The trip time is measured on the board's own clock, from the
switch time of the last command applied to the switch time of the safe value the board
wrote when its watchdog tripped (both in the sensor frames), and the emulator's own figure
(trip instant − arrival of the last valid command) is printed beside it. Then the latency of
every answered sample (emulator record) is summarised. Quote ``bench_offline.py`` beside
these numbers: the machine's speed and load shift them.

Usage::

    .venv/bin/python bench/bench_board_watchdog.py [--watchdog-ms 50 --repeat 5]
"""

from __future__ import annotations

import argparse
import re
import signal
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from ehs_hardware.board.calibration import load_calibration
from ehs_hardware.board.keys import load_key, write_new_key
from ehs_hardware.board.link import BoardLink
from ehs_hardware.board.protocol import Fault, Status


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--watchdog-ms', type=float, default=50.0)
    parser.add_argument('--repeat', type=int, default=5)
    parser.add_argument('--dac-update', default='immediate', choices=['immediate', 'next_tick'])
    args = parser.parse_args()
    valve = load_calibration().valve
    zero, small = valve.zero_volt_code, valve.to_dac(0.1)[0]
    with tempfile.TemporaryDirectory() as tmp:
        record = Path(tmp) / 'record.npz'
        key_file = write_new_key(Path(tmp) / 'rig.key')
        cmd = [sys.executable, '-m', 'ehs_plant.emulator.cli', '--port', '0',
               '--no-disturbance', '--watchdog-ms', str(args.watchdog_ms),
               '--dac-update', args.dac_update, '--record', str(record),
               '--key-file', str(key_file)]  # fmt: skip
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert proc.stdout is not None
        port = int(re.search(r'udp [\d.]+:(\d+)', proc.stdout.readline()).group(1))  # type: ignore[union-attr]
        trips = []
        early = 0
        with BoardLink('127.0.0.1', port, key=load_key(key_file)) as link:
            for _ in range(args.repeat):
                link.serve(lambda f: (zero, False), 5.0, until=lambda f: f.faults == Fault(0))
                link.serve(
                    lambda f: (small, True), 5.0, until=lambda f: Status.AMP_ENABLED in f.status
                )
                last = link.serve(lambda f: (small, True), 0.2)[-1]
                # the last command answered `last`; the frames after it show its switch
                waited = link.serve(None, 5.0, until=lambda f: Status.AMP_ENABLED not in f.status)
                tripped = waited[-1]
                before = waited[-2] if len(waited) > 1 else last
                if Status.AMP_ENABLED not in before.status:
                    early += 1  # tripped while streaming: this process stalled > watchdog
                elif Fault.WATCHDOG in tripped.faults:
                    trips.append((tripped.switch_time_us - before.switch_time_us) / 1000.0)
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=10)
        with np.load(record) as data:
            lat = data['latency_us'][np.isfinite(data['latency_us'])]
            board_trip = data['summary_watchdog_trip_ms_max']
            overruns, samples = data['summary_overruns'], data['summary_samples']
    print(f'watchdog {args.watchdog_ms:g} ms, period 1 ms, dac_update {args.dac_update}')
    if trips:
        print(
            f'  trip after the last applied command (board clock): min {min(trips):.3f} '
            f'median {statistics.median(trips):.3f} max {max(trips):.3f} ms over {len(trips)}'
        )
    if early:
        print(f'  {early} trip(s) while still streaming (the bench process stalled), not timed')
    print(f'  emulator: last trip {float(board_trip):.3f} ms after the last valid command')
    print(
        f'  sensor->command latency over loopback: median {np.median(lat):.0f} us, '
        f'p99 {np.percentile(lat, 99):.0f} us, max {lat.max():.0f} us ({lat.size} samples)'
    )
    print(f'  emulator ticks late by more than a period: {int(overruns)} of {int(samples)}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
