# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The latency floor of this machine: the emulated board against a host that does nothing.

A real-time run's latency (the launcher's ``--json`` meta, docs/realtime.md section 4) runs
from the sample instant, the board's tick, to the valve switch, when the command answering
that sample reaches the board. Part of it is not the control loop's: the board waking for
its tick, building and signing its frame, the datagram waking the host, the command
waking the board. This bench measures that part alone: it starts ``ehs_board_emulator``
(protocol v2, a fresh key, the same SCHED_FIFO priorities as ``ehs_launch --realtime``)
and answers every sensor frame with an armed zero-volt command straight away, through the
driver's own :class:`~ehs_hardware.board.link.BoardLink`, optionally after busy-waiting
``--work-us`` [µs] per frame (a host path of that length). The board's per-sample record
gives, per answered sample:

- *wake*: how late the board woke for its tick;
- *latency*: tick → the command's arrival at the board (what the meta's latency is, with
  the board's ``dac_update: immediate``);
- *round trip*: the frame leaving the board → the command arriving.

The host's own time from frame received to command sent is printed beside it, and first what
one datagram costs its sender: sent to a process asleep in ``select`` (the kernel wakes it
in the send) and to a socket nobody waits on. What is left
of a latency goal once this floor is taken is what the control loop may spend. Quote
``bench/bench_offline.py`` beside these figures: the machine's load shifts them.

Usage::

    .venv/bin/python bench/bench_board_floor.py [--duration 5] [--work-us 0 150]
"""

from __future__ import annotations

import argparse
import os
import re
import select
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ehs_bringup.rt_priority import board_priority
from ehs_hardware.board.calibration import load_calibration
from ehs_hardware.board.keys import load_key, write_new_key
from ehs_hardware.board.link import BoardLink

_LISTENING = re.compile(r'listening on udp (?P<host>\S+):(?P<port>\d+)')


def _set_fifo(pid: int, priority: int) -> bool:
    try:
        os.sched_setscheduler(pid, os.SCHED_FIFO, os.sched_param(priority))
        return True
    except (OSError, AttributeError):
        return False


def send_cost(count: int = 2000, priority: int = 50) -> dict[str, np.ndarray]:
    """µs per ``send`` of a 48-byte datagram, one a millisecond: to a child process asleep in
    ``select`` on it (at the board's priority above ``priority``) and to a socket nobody waits
    on."""
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(('127.0.0.1', 0))
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx.connect(rx.getsockname())
    out = {}
    child = os.fork()
    if child == 0:  # the sleeper: wakes for each datagram until a b'q'
        if priority > 0:
            _set_fifo(0, board_priority(priority))
        while select.select([rx], [], [], 2.0)[0] and rx.recv(64) != b'q':
            pass
        os._exit(0)
    rx.close()
    try:
        out['to a sleeper'] = _timed_sends(tx, count)
    finally:
        tx.send(b'q')
        os.waitpid(child, 0)
    idle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    idle.bind(('127.0.0.1', 0))
    tx.connect(idle.getsockname())
    idle.setblocking(False)
    out['to no one'] = _timed_sends(tx, count, drain=idle)
    idle.close()
    tx.close()
    return out


def _timed_sends(tx: socket.socket, count: int, drain: socket.socket | None = None) -> np.ndarray:
    data = b'x' * 48
    times = []
    for _ in range(count):
        time.sleep(0.001)
        t = time.perf_counter_ns()
        tx.send(data)
        times.append(time.perf_counter_ns() - t)
        if drain is not None:
            drain.recv(64)
    return np.asarray(times) / 1e3


def _start_board(
    folder: Path, period: float, duration: float, spin_us: float
) -> tuple[subprocess.Popen, int]:
    key = folder / 'rig.key'
    write_new_key(key)
    argv = [
        sys.executable, '-m', 'ehs_plant.emulator.cli', '--port', '0', '--scenario', 'case2',
        '--period', repr(period), '--key-file', str(key), '--record', str(folder / 'board.npz'),
        '--duration', repr(duration), '--spin-us', repr(spin_us),
    ]  # fmt: skip
    board = subprocess.Popen(argv, stdout=subprocess.PIPE, text=True)
    assert board.stdout is not None
    for line in board.stdout:
        match = _LISTENING.search(line)
        if match:
            return board, int(match['port'])
    raise SystemExit(f'the board emulator exited with code {board.wait()} at start')


def _serve(
    link: BoardLink, duration: float, work_ns: int, zero: int
) -> tuple[list[int], dict[int, int]]:
    """Answer each newest frame (first disarmed, to clear the boot fault, then armed):
    the host's time from received to sent per answer [ns], and the sample each command
    answered (command seq: frame seq)."""
    host_ns: list[int] = []
    answered: dict[int, int] = {}
    end = time.monotonic() + duration
    armed = False
    while time.monotonic() < end:
        frames = link.poll_all(0.01)
        if not frames:
            continue
        received = link.last_received_ns or time.monotonic_ns()
        frame = frames[-1]
        while time.monotonic_ns() - received < work_ns:
            pass
        cmd = link.send_command(zero, armed, frame.boot_id, frame.seq)
        host_ns.append(time.monotonic_ns() - received)
        answered[cmd.seq] = frame.seq
        armed = True
    link.send_command(zero, False, frame.boot_id, frame.seq)
    return host_ns, answered


def _floor(record: Path, answered: dict[int, int]) -> dict[str, np.ndarray]:
    """Wake, latency (tick → switch: the first frame that reports a command applied gives
    its switch time) and round trip [µs] of the answered samples."""
    d = np.load(record)
    sent = d['sent'] == 1
    tick_of = dict(zip(d['seq'].astype(np.int64).tolist(), d['board_time_us'], strict=True))
    latency = []
    last = -1
    for a, switch in zip(d['applied_seq'].astype(np.int64).tolist(), d['switch_time_us'],
                         strict=True):  # fmt: skip
        sample = answered.get(a)
        if a != last and sample in tick_of:
            latency.append(switch - tick_of[sample])
        last = a
    trip = d['latency_us'][sent]
    return {
        'wake': d['send_late_us'][sent],
        'latency': np.asarray(latency),
        'round trip': trip[np.isfinite(trip)],
    }


def _row(name: str, values: np.ndarray) -> str:
    if values.size == 0:
        return f'  {name:<12} (none)'
    p50, p99 = np.percentile(values, [50, 99])
    return f'  {name:<12} p50 {p50:7.1f}  p99 {p99:7.1f}  max {values.max():7.1f} µs'


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=5.0, help='seconds per run')
    parser.add_argument('--period', type=float, default=1e-3, help='board period [s]')
    parser.add_argument(
        '--work-us', type=float, nargs='+', default=[0.0], help='host path(s) to emulate [µs]'
    )
    parser.add_argument('--priority', type=int, default=50, help='host SCHED_FIFO (0: none)')
    parser.add_argument(
        '--spin-us', type=float, default=0.0, help='ehs_board_emulator --spin-us [µs]'
    )
    args = parser.parse_args()
    fifo = args.priority > 0 and _set_fifo(0, args.priority)
    print(f'python {sys.version.split()[0]}, {os.cpu_count()} CPUs, host SCHED_FIFO: {fifo}')
    print("one datagram's send, one a millisecond:")
    for name, values in send_cost(priority=args.priority).items():
        print(_row(name, values))
    for work in args.work_us:
        figures = measure(args.period, args.duration, work, args.spin_us, args.priority)
        print(
            f'host path {work:g} µs (busy-wait), board --spin-us {args.spin_us:g}, '
            f'{args.duration:g} s at {args.period:g} s:'
        )
        for name, values in figures.items():
            print(_row(name, values))
    return 0


def measure(
    period: float, duration: float, work_us: float = 0.0, spin_us: float = 0.0, priority: int = 50
) -> dict[str, np.ndarray]:
    """One run: the host's time (received → sent), the board's wake-up, the latency (tick →
    switch) and the round trip (frame out → command in), each per answered sample [µs]."""
    zero = load_calibration().valve.zero_volt_code
    fifo = priority > 0 and _set_fifo(0, priority)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        board, port = _start_board(folder, period, duration + 2.0, spin_us)
        if fifo:
            _set_fifo(board.pid, board_priority(priority))
        link = BoardLink('127.0.0.1', port, key=load_key(folder / 'rig.key'))
        try:
            if not link.claim(2.0):
                raise SystemExit('the board did not answer the claim')
            host_ns, answered = _serve(link, duration, round(work_us * 1e3), zero)
            link.release()
        finally:
            link.close()
        board.wait(timeout=duration + 10.0)
        return {'host': np.asarray(host_ns) / 1e3, **_floor(folder / 'board.npz', answered)}


if __name__ == '__main__':
    sys.exit(main())
