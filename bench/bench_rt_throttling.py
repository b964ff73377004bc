# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""What the kernel's real-time throttling does to a SCHED_FIFO process that wants a whole
core (docs/realtime.md, section 1; the record: docs/notes/2026-realtime-notebook.md).

Linux gives the ``SCHED_FIFO`` tasks of a CPU at most ``sched_rt_runtime_us`` of every
``sched_rt_period_us`` (950 ms of 1 s by default) and stops them for the rest of the
period once they have used it. A real-time loop that needs a whole core (this machine's
composed 1 kHz process, when the machine is slow) is then stopped for about 50 ms once a
second: the stalls that trip the stale-sensor and watchdog limits.

Each of ``--processes`` children spins at ``SCHED_FIFO`` ``--priority`` for ``--duration``
seconds, reading the monotonic clock, and reports every stop longer than ``--gap`` (the
process was not running): how many, the longest and their sum, and how many were shorter
than 20 ms (not the throttling, which stops for the rest of a period: whatever else took
the CPU, on a VM also its host) and how long those were. Needs the right to ask for
SCHED_FIFO (root, CAP_SYS_NICE or an RLIMIT_RTPRIO limit)::

    .venv/bin/python bench/bench_rt_throttling.py [--processes 1] [--duration 3]
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import sys
import time
from pathlib import Path

#: Stops shorter than this are not the throttling (it stops a task for the rest of its
#: 1 s period, ~50 ms with the default 95 %).
_THROTTLE_MS = 20.0


def _spin(priority: int, duration: float, gap_ns: int, out: multiprocessing.Queue) -> None:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        out.put(None)
        return
    stops: list[int] = []
    last = time.monotonic_ns()
    end = last + round(duration * 1e9)
    while last < end:
        now = time.monotonic_ns()
        if now - last > gap_ns:
            stops.append(now - last)
        last = now
    out.put(stops)


def _kernel_setting(name: str) -> str:
    try:
        return Path('/proc/sys/kernel', name).read_text().strip()
    except OSError:
        return 'unknown'


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--processes', type=int, default=1, help='spinning processes')
    parser.add_argument('--duration', type=float, default=3.0, help='spin this long [s]')
    parser.add_argument('--priority', type=int, default=10, help='their SCHED_FIFO priority')
    parser.add_argument('--gap', type=float, default=1e-3, help='report stops longer [s]')
    args = parser.parse_args(argv)
    runtime, period = _kernel_setting('sched_rt_runtime_us'), _kernel_setting('sched_rt_period_us')
    load = ', '.join(f'{v:.2f}' for v in os.getloadavg())
    print(
        f'kernel: sched_rt_runtime_us {runtime} of sched_rt_period_us {period} '
        f'(-1: no throttling); load average {load}; {os.cpu_count()} CPUs'
    )
    queue: multiprocessing.Queue = multiprocessing.Queue()
    children = [
        multiprocessing.Process(
            target=_spin, args=(args.priority, args.duration, round(args.gap * 1e9), queue)
        )
        for _ in range(args.processes)
    ]
    for child in children:
        child.start()
    results = [queue.get() for _ in children]
    for child in children:
        child.join()
    if any(r is None for r in results):
        print('SCHED_FIFO not permitted here: nothing measured', file=sys.stderr)
        return 1
    for i, stops in enumerate(results):
        ms = sorted(s / 1e6 for s in stops)
        longest = f'{ms[-1]:.1f}' if ms else '0'
        short = [m for m in ms if m < _THROTTLE_MS]
        print(
            f'process {i}: {len(ms)} stops over {args.gap * 1e3:g} ms in {args.duration:g} s, '
            f'longest {longest} ms, {sum(ms):.1f} ms in all '
            f'({sum(ms) / (args.duration * 1e3):.1%} of the time); {len(short)} of them '
            f'under {_THROTTLE_MS:g} ms'
            + (f' ({min(short):.1f}-{max(short):.1f} ms)' if short else '')
        )
    return 0


if __name__ == '__main__':
    sys.exit(main())
