# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Before a rig run: can this machine hold the control period, and which period does it hold
with margin? (docs/realtime.md section 2)

Two checks per candidate period, on the machine as it is (run it under the load the rig run
will have):

1. **Timer jitter**: a loop that sleeps to each period's deadline (``--jitter-s`` seconds, at
   ``SCHED_FIFO`` priority 50 when this user may ask for it, else at normal priority: it
   says which) and measures how late it wakes: p50, p99, max.
2. **The latency floor** (``bench/bench_board_floor.py``): the emulated board against a host
   that answers each frame at once, for ``--floor-s`` seconds: the latency (tick → valve
   switch) that the board, the network and the wake-ups cost before the loop does any work.
   A latency goal below it is not reachable on this machine.
3. **The real loop**: ``ehs_launch --realtime --emulate --compose`` on case 2 for
   ``--duration`` seconds (the direct loop against the emulated board, recorded): the late
   fraction, the latency p99, the loop processes' share of a core, the loop's own path.
   At 1 kHz with the proposed controller; at the slower periods with DESO-BC (the proposed
   controller's paper gains diverge at 2 ms: a timing check needs a run that holds).

A period is held **with margin** when the wake-up p99 is under 20 % of it, at most half of
``ehs_launch``'s ``--max-late`` of the commands are late, and the loop needs at most half a
core (room for the kernel's real-time throttling, docs/realtime.md). Quote the result with the
machine's offline speed (``bench/bench_offline.py``)::

    .venv/bin/python bench/check_machine.py [--periods 0.001 0.002 0.004] [--duration 10]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_board_floor import measure as measure_floor

from ehs_bringup.launch_plan import MAX_LATE

#: Margins: wake-up p99 under this fraction of the period, at most this fraction of
#: ``--max-late`` late, at most this share of a core for the loop.
JITTER_MARGIN, LATE_MARGIN, CPU_MARGIN = 0.2, 0.5, 0.5


def timer_jitter(period: float, seconds: float) -> tuple[dict[str, float], str]:
    """Wake-up lateness [s] of a loop sleeping to each deadline, and the priority it ran at."""
    priority = 'normal priority (no rtprio right)'
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
        priority = 'SCHED_FIFO 50'
    except (PermissionError, OSError):
        pass
    late = []
    period_ns = round(period * 1e9)
    due = time.monotonic_ns() + period_ns
    end = due + round(seconds * 1e9)
    while due < end:
        now = time.monotonic_ns()
        if due > now:
            time.sleep((due - now) / 1e9)
        late.append(time.monotonic_ns() - due)
        due += period_ns
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    ns = np.array(late, dtype=float)
    return {q: float(np.percentile(ns, v)) / 1e9 for q, v in (('p50', 50), ('p99', 99))} | {
        'max': float(ns.max()) / 1e9
    }, priority


def real_loop(period: float, duration: float, folder: Path) -> dict:
    """The meta of one composed real-time run on the emulated board at ``period``."""
    out = folder / f'run_{period:g}.json'
    controller = 'proposed' if period <= 1e-3 else 'deso_bc'
    argv = [sys.executable, '-m', 'ehs_bringup.launcher', '--realtime', '--emulate']
    argv += ['--compose', '--scenario', 'case2', '--controller', controller]
    argv += ['--period', str(period), '--duration', str(duration), '--json', str(out)]
    argv += ['--bag-dir', str(folder / 'bags')]
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=600)
    if not out.is_file():
        tail = ' | '.join((proc.stderr or proc.stdout).strip().splitlines()[-2:])
        return {'error': f'ehs_launch exit {proc.returncode}: {tail}', 'controller': controller}
    return json.loads(out.read_text())['meta'] | {'controller': controller}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--periods', type=float, nargs='+', default=[1e-3, 2e-3, 4e-3])
    parser.add_argument('--duration', type=float, default=10.0, help='each real run [s]')
    parser.add_argument('--jitter-s', type=float, default=5.0, help='each timer check [s]')
    parser.add_argument('--floor-s', type=float, default=3.0, help='each floor run [s]')
    args = parser.parse_args(argv)
    load = os.getloadavg()
    print(f'{len(os.sched_getaffinity(0))} cores for this process, load average {load[0]:.2f}')
    held = []
    with tempfile.TemporaryDirectory(prefix='check_machine_') as tmp:
        for period in sorted(args.periods):
            jitter, priority = timer_jitter(period, args.jitter_s)
            floor = measure_floor(period, args.floor_s)['latency']
            meta = real_loop(period, args.duration, Path(tmp))
            print(f'\nT = {period * 1e3:g} ms')
            print(
                f'  timer ({priority}): wake-up late p50 {jitter["p50"] * 1e6:.0f} us, p99 '
                f'{jitter["p99"] * 1e6:.0f} us, max {jitter["max"] * 1e6:.0f} us'
            )
            if floor.size:
                p50, p99 = np.percentile(floor, [50, 99])
                print(
                    f'  latency floor (the board, the network, the wake-ups; a host that '
                    f'answers at once): p50 {p50:.0f} us, p99 {p99:.0f} us'
                )
            if 'error' in meta:
                print(f'  real loop ({meta["controller"]}): {meta["error"]}')
                continue
            late, cpu = meta.get('late_fraction'), meta.get('loop_cpu_fraction')
            print(
                f'  real loop ({meta["controller"]}): late {late:.2%}, latency p99 '
                f'{meta["latency_p99_s"] * 1e3:.2f} ms, loop CPU {cpu:.2f} of a core, path '
                f'p50/p99 {meta.get("loop_path_p50_us")}/{meta.get("loop_path_p99_us")} us'
            )
            ok = (
                jitter['p99'] <= JITTER_MARGIN * period
                and late is not None
                and late <= LATE_MARGIN * MAX_LATE
                and cpu is not None
                and cpu <= CPU_MARGIN
            )
            print(f'  {"holds" if ok else "does NOT hold"} {period * 1e3:g} ms with margin')
            if ok:
                held.append(period)
    if held:
        print(f'\nthe shortest period held with margin: {min(held) * 1e3:g} ms')
        return 0
    print('\nno period held with margin: see docs/realtime.md section 1')
    return 1


if __name__ == '__main__':
    sys.exit(main())
