# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Lockstep throughput with and without the live view (``ehs_launch --foxglove``).

Runs ``python -m ehs_bringup.launcher`` for case 1 / proposed (separate processes, no
recorder) in three forms, interleaved so that the machine's load hits them alike:

- ``off``: no live view;
- ``idle``: ``--foxglove`` with no client (the view subscribes to nothing);
- ``client``: ``--foxglove`` with a WebSocket client subscribed to every channel from before
  time starts, at the view's default ``max_rate`` (config/live_view.yaml);
- ``client-all``: the same with ``--foxglove-max-rate 0`` (every message forwarded).

Per run it prints the launcher's ``meta.steps_per_s`` (first to last sample), the live
view process's CPU time over its life (``/proc/<pid>/stat``, start-up included) and, with a
client, how many messages it received; then the median per form and the slowdown against
``off``. Its own ROS domain (reserved with domain_coordinator, or ``--domain``) and
localhost-only discovery.

Example::

    .venv/bin/python bench/bench_live_view.py --duration 5 --repeat 3
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ('ehs_plant', 'ehs_observers', 'ehs_planner', 'ehs_controller', 'ehs_bringup')
_TICK = os.sysconf('SC_CLK_TCK')
FORMS = ('off', 'idle', 'client', 'client-all')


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


def _run(form: str, args: argparse.Namespace, env: dict[str, str]) -> tuple[float, int, float]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'run.json'
        cmd = [sys.executable, '-m', 'ehs_bringup.launcher', '--duration', str(args.duration)]
        cmd += ['--no-record', '--json', str(out)]
        port = _free_port()
        if form != 'off':
            cmd += ['--foxglove', str(port)]
        if form == 'client-all':
            cmd += ['--foxglove-max-rate', '0']
        counts = [0]
        stop = threading.Event()
        client = None
        if form.startswith('client'):
            client = threading.Thread(
                target=lambda: asyncio.run(_subscribe_all(port, stop, counts)), daemon=True
            )
            client.start()
        log = Path(tmp) / 'out.txt'
        with open(log, 'w') as sink:
            proc = subprocess.Popen(cmd, env=env, stdout=sink, stderr=subprocess.STDOUT)
            cpu = 0.0
            while proc.poll() is None:
                cpu = max(cpu, _view_cpu(proc.pid))
                time.sleep(0.25)
        stop.set()
        if client is not None:
            client.join(5.0)
        if proc.returncode != 0:
            lines = [ln for ln in log.read_text().splitlines() if ' t = ' not in ln]
            tail = '\n'.join(lines[-40:])
            raise SystemExit(f'{form}: launcher exit {proc.returncode}\n{tail}')
        doc = json.loads(out.read_text())
        return float(doc['meta']['steps_per_s']), counts[0], cpu


def _view_cpu(launcher: int) -> float:
    """CPU seconds (user + system) so far of the launcher's live view child, 0 if none."""
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if b'ehs_bringup.live_view_node' not in (entry / 'cmdline').read_bytes():
                continue
            fields = (entry / 'stat').read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == launcher:
            return (int(fields[11]) + int(fields[12])) / _TICK
    return 0.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=5.0, help='simulated seconds')
    parser.add_argument('--repeat', type=int, default=3, help='runs per form')
    parser.add_argument('--forms', default=','.join(FORMS), help='of off, idle, client')
    parser.add_argument(
        '--domain', type=int, help='ROS_DOMAIN_ID (default: a free one from domain_coordinator)'
    )
    args = parser.parse_args()
    if args.domain is None:
        import domain_coordinator

        with domain_coordinator.domain_id() as domain:  # held while the runs use it
            args.domain = domain
            return _bench(args)
    return _bench(args)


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
    rates: dict[str, list[float]] = {f: [] for f in forms}
    for n in range(args.repeat):
        for form in forms:
            rate, received, cpu = _run(form, args, env)
            rates[form].append(rate)
            extra = f', {received} messages to the client' if form.startswith('client') else ''
            if form != 'off':
                samples = args.duration * 1000.0
                extra += f', live view CPU {cpu:.2f} s = {1e6 * cpu / samples:.0f} µs/sample'
            load = os.getloadavg()[0]
            line = f'run {n + 1} {form:10s}: {rate:5.0f} steps/s{extra} (load {load:.1f})'
            print(line, flush=True)
    base = statistics.median(rates['off']) if rates.get('off') else None
    print()
    for form, values in rates.items():
        median = statistics.median(values)
        rel = f', {100.0 * (median / base - 1.0):+.1f} % against off' if base else ''
        spread = f'{min(values):.0f}-{max(values):.0f}'
        print(f'{form:10s}: median {median:.0f} steps/s (range {spread}){rel}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
