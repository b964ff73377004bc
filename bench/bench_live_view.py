# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The loop with and without the live view (``ehs_launch --foxglove``), lockstep and real time.

Runs ``python -m ehs_bringup.launcher`` in these forms, interleaved (one run of each form per
round, ``--repeat`` rounds) so that the shared machine's load hits them alike:

- lockstep, case 1 / proposed, separate processes, no recorder, ``--duration`` simulated s:
  ``off`` (no live view); ``idle`` (``--foxglove``, no client: the view reads nothing);
  ``client`` (a WebSocket client subscribed to every channel from before time starts, at the
  view's defaults); ``client-nice0`` (the same at ``--foxglove-nice 0``: normal CPU priority);
  ``client-1hz`` (``--foxglove-max-rate 1``: the readers exist and DDS delivers every sample
  to them, but the view takes once a second: DDS's share alone); ``client-all``
  (``--foxglove-max-rate 0``: every message);
- real time, ``--realtime --compose --scenario case2 --controller proposed --duration
  --rt-duration`` (recorded into a temporary folder): ``rt-off`` and ``rt-client`` (the same
  client), ``rt-client-nice0``.

Per run it prints the launcher's ``meta.steps_per_s`` (lockstep) or the command timing of
its ``--json`` meta (real time: ``late_fraction``, latency p99 and max, overruns), the CPU
time over their lives (``/proc/<pid>/stat``, start-up included, per simulated sample) of the
loop's processes and of the live view (and its niceness), how many messages the client
received, and the load average; then the medians per form: lockstep steps/s and the
slowdown against ``off``, real-time late fraction and p99. A run that does not end within
``--run-timeout`` is stopped and run again (said in a line). Its own ROS domain (reserved
with domain_coordinator, or ``--domain``) and localhost-only discovery. Quote
``bench/bench_offline.py``'s figure beside the numbers.

Example::

    .venv/bin/python bench/bench_live_view.py --duration 5 --repeat 3
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, NamedTuple

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ('ehs_plant', 'ehs_observers', 'ehs_planner', 'ehs_controller', 'ehs_bringup')
_TICK = os.sysconf('SC_CLK_TCK')
VIEW_MODULE = 'ehs_bringup.live_view_node'
NOT_LOOP = (VIEW_MODULE, 'ehs_bringup.recorder_node')
LOCKSTEP_FORMS = ('off', 'idle', 'client', 'client-nice0', 'client-1hz', 'client-all')
REALTIME_FORMS = ('rt-off', 'rt-client', 'rt-client-nice0')
DEFAULT_FORMS = ('off', 'idle', 'client', 'client-nice0', 'rt-off', 'rt-client')


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return int(s.getsockname()[1])


async def _subscribe_all(port: int, stop: threading.Event, counts: list[int]) -> None:
    import websockets

    for _ in range(200):  # the server comes up a little after the launcher starts
        try:
            ws = await websockets.connect(
                f'ws://127.0.0.1:{port}', subprotocols=['foxglove.sdk.v1'], max_size=None
            )
            break
        except OSError:
            await asyncio.sleep(0.1)
    else:
        return
    async with ws:
        channels: set[int] = set()
        subscribed = False
        while not stop.is_set():
            try:
                frame = await asyncio.wait_for(ws.recv(), 0.2)
            except TimeoutError:
                continue
            except Exception:  # noqa: BLE001 - the server went away at the end of the run
                return
            if isinstance(frame, bytes):
                counts[0] += 1
                continue
            doc = json.loads(frame)
            if doc['op'] == 'advertise':
                channels |= {c['id'] for c in doc['channels']}
            if len(channels) >= 12 and not subscribed:
                subs = [{'id': i, 'channelId': c} for i, c in enumerate(sorted(channels))]
                await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))
                subscribed = True


class Run(NamedTuple):
    """What one launcher run measured."""

    meta: dict[str, Any]
    received: int  # messages the client received
    cpu: float  # live view CPU [s], 0 without one
    nice: int | None  # the live view's niceness
    loop_cpu: float  # CPU [s] of the loop's processes (the launcher's other children)


def _command(form: str, args: argparse.Namespace, tmp: Path, port: int) -> list[str]:
    cmd = [sys.executable, '-m', 'ehs_bringup.launcher', '--json', str(tmp / 'run.json')]
    if form.startswith('rt-'):
        cmd += ['--realtime', '--compose', '--scenario', 'case2', '--controller', 'proposed']
        cmd += ['--duration', str(args.rt_duration), '--bag-dir', str(tmp / 'bags')]
    else:
        cmd += ['--duration', str(args.duration), '--no-record']
    if form not in ('off', 'rt-off'):
        cmd += ['--foxglove', str(port)]
    if form.endswith('client-all'):
        cmd += ['--foxglove-max-rate', '0']
    if form.endswith('client-1hz'):
        cmd += ['--foxglove-max-rate', '1']
    if form.endswith('nice0'):
        cmd += ['--foxglove-nice', '0']
    return cmd


class StalledError(Exception):
    """A run that did not end within ``--run-timeout`` (the lockstep graph that loses its
    first sample on a loaded machine, docs/reliability.md): it is stopped and run again."""


STALLS: dict[str, int] = {}


def _run(form: str, args: argparse.Namespace, env: dict[str, str]) -> Run:
    for _ in range(3):
        try:
            return _run_once(form, args, env)
        except StalledError:
            STALLS[form] = STALLS.get(form, 0) + 1
            print(f'      {form}: no end after {args.run_timeout:g} s, stopped; again', flush=True)
    raise SystemExit(f'{form}: stalled three times')


def _run_once(form: str, args: argparse.Namespace, env: dict[str, str]) -> Run:
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        port = _free_port()
        cmd = _command(form, args, tmp, port)
        counts = [0]
        stop = threading.Event()
        client = None
        if 'client' in form:
            client = threading.Thread(
                target=lambda: asyncio.run(_subscribe_all(port, stop, counts)), daemon=True
            )
            client.start()
        log = tmp / 'out.txt'
        with open(log, 'w') as sink:
            proc = subprocess.Popen(cmd, env=env, stdout=sink, stderr=subprocess.STDOUT)
            seen: dict[int, tuple[str, float, int]] = {}
            deadline = time.monotonic() + args.run_timeout
            while proc.poll() is None and time.monotonic() < deadline:
                for pid, (module, cpu, nice) in _children(proc.pid).items():
                    # An exited child (a zombie until reaped) has no command line left.
                    seen[pid] = (module or seen.get(pid, ('',))[0], cpu, nice)
                time.sleep(0.1)
            stalled = proc.poll() is None
            if stalled:
                proc.send_signal(signal.SIGINT)  # the launcher stops its children
                try:
                    proc.wait(30.0)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
        stop.set()
        if client is not None:
            client.join(5.0)
        if stalled:
            raise StalledError(form)
        if proc.returncode != 0:
            lines = [ln for ln in log.read_text().splitlines() if ' t = ' not in ln]
            tail = '\n'.join(lines[-40:])
            raise SystemExit(f'{form}: launcher exit {proc.returncode}\n{tail}')
        doc = json.loads((tmp / 'run.json').read_text())
        view = [(cpu, nice) for module, cpu, nice in seen.values() if module == VIEW_MODULE]
        loop = sum(cpu for module, cpu, _ in seen.values() if module not in NOT_LOOP)
        cpu, nice = view[0] if view else (0.0, None)
        return Run(doc['meta'], counts[0], cpu, nice, loop)


def _children(launcher: int) -> dict[int, tuple[str, float, int]]:
    """pid -> (module run with ``-m``, CPU seconds so far, niceness) of the launcher's children."""
    out = {}
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / 'stat').read_text().rsplit(')', 1)[1].split()
            if int(fields[1]) != launcher:
                continue
            argv = (entry / 'cmdline').read_bytes().split(b'\0')
        except OSError:
            continue
        module = argv[argv.index(b'-m') + 1].decode() if b'-m' in argv else ''
        cpu = (int(fields[11]) + int(fields[12])) / _TICK
        out[int(entry.name)] = (module, cpu, int(fields[16]))
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=5.0, help='lockstep simulated s')
    parser.add_argument('--rt-duration', type=float, default=4.0, help='real-time s')
    parser.add_argument('--repeat', type=int, default=3, help='rounds (runs per form)')
    parser.add_argument(
        '--run-timeout', type=float, default=90.0, help='wall s before a run counts as stalled'
    )
    parser.add_argument(
        '--forms',
        default=','.join(DEFAULT_FORMS),
        help=f'of {", ".join(LOCKSTEP_FORMS + REALTIME_FORMS)}',
    )
    parser.add_argument(
        '--domain', type=int, help='ROS_DOMAIN_ID (default: a free one from domain_coordinator)'
    )
    args = parser.parse_args()
    unknown = set(args.forms.split(',')) - set(LOCKSTEP_FORMS + REALTIME_FORMS) - {''}
    if unknown:
        parser.error(f'unknown forms: {", ".join(sorted(unknown))}')
    if args.domain is None:
        import domain_coordinator

        with domain_coordinator.domain_id() as domain:  # held while the runs use it
            args.domain = domain
            return _bench(args)
    return _bench(args)


def _num(value: float | None, scale: float, spec: str) -> str:
    return 'n/a' if value is None else format(scale * value, spec)


def _summary(values: list[float | None], scale: float, spec: str) -> str:
    """Median (range) of the values that exist, and how many runs had none."""
    known = sorted(scale * v for v in values if v is not None)
    if not known:
        return 'n/a'
    text = f'{statistics.median(known):{spec}} (range {known[0]:{spec}}-{known[-1]:{spec}})'
    missing = len(values) - len(known)
    return text + (f', {missing} runs without' if missing else '')


def _describe(form: str, run: Run, args: argparse.Namespace) -> str:
    meta = run.meta
    if form.startswith('rt-'):
        text = (
            f'late {_num(meta["late_fraction"], 1.0, ".4f")}, p99 '
            f'{_num(meta["latency_p99_s"], 1e3, ".1f")} ms, max '
            f'{_num(meta["latency_max_s"], 1e3, ".1f")} ms, {meta["overruns"]} overruns, '
            f'{meta["engaged_samples"]} engaged samples'
        )
        samples = args.rt_duration * 1000.0
    else:
        text = f'{meta["steps_per_s"]:5.0f} steps/s'
        samples = args.duration * 1000.0
    text += f', loop CPU {1e6 * run.loop_cpu / samples:.0f} µs/sample'
    if 'client' in form:
        text += f', {run.received} messages to the client'
    if form not in ('off', 'rt-off'):
        text += (
            f', live view CPU {run.cpu:.2f} s = {1e6 * run.cpu / samples:.0f} µs/sample'
            f' (nice {run.nice})'
        )
    return text


def _bench(args: argparse.Namespace) -> int:
    forms = [f for f in args.forms.split(',') if f]
    env = dict(os.environ)
    env.update(
        {
            'ROS_DOMAIN_ID': str(args.domain),
            'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
            'PYTHONPATH': os.pathsep.join(
                [str(ROOT / p) for p in PACKAGES] + [env.get('PYTHONPATH', '')]
            ),
        }
    )
    runs: dict[str, list[Run]] = {f: [] for f in forms}
    loads = []
    for n in range(args.repeat):
        for form in forms:
            run = _run(form, args, env)
            runs[form].append(run)
            loads.append(os.getloadavg()[0])
            line = f'run {n + 1} {form:15s}: {_describe(form, run, args)} (load {loads[-1]:.1f})'
            print(line, flush=True)
    print(f'\nload average (1 min) during the runs: {min(loads):.1f}-{max(loads):.1f}')
    if STALLS:
        print('stalled and run again: ' + ', '.join(f'{f} {n}x' for f, n in STALLS.items()))
    lockstep = {f: [r.meta['steps_per_s'] for r in v] for f, v in runs.items() if f[:3] != 'rt-'}
    base = statistics.median(lockstep['off']) if lockstep.get('off') else None
    samples = 1000.0 * args.duration
    for form, values in lockstep.items():
        median = statistics.median(values)
        rel = f', {100.0 * (median / base - 1.0):+.1f} % against off' if base else ''
        spread = f'{min(values):.0f}-{max(values):.0f}'
        loop = statistics.median(1e6 * r.loop_cpu / samples for r in runs[form])
        view = statistics.median(1e6 * r.cpu / samples for r in runs[form])
        print(
            f'{form:15s}: median {median:.0f} steps/s (range {spread}){rel}; CPU per sample, '
            f'median: loop {loop:.0f} µs, live view {view:.0f} µs'
        )
    for form, values in runs.items():
        if form[:3] != 'rt-':
            continue
        late = _summary([r.meta['late_fraction'] for r in values], 1.0, '.4f')
        p99 = _summary([r.meta['latency_p99_s'] for r in values], 1e3, '.1f')
        overruns = _summary([r.meta['overruns'] for r in values], 1.0, '.0f')
        print(f'{form:15s}: late fraction {late}, latency p99 {p99} ms, overruns {overruns}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
