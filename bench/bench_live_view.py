# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Lockstep throughput with and without the live view (``ehs_launch --foxglove``).

Runs ``python -m ehs_bringup.launcher`` for case 1 / proposed (separate processes, no
recorder) in three forms, interleaved so that the machine's load hits them alike:

- ``off``: no live view;
- ``idle``: ``--foxglove`` with no client (the view subscribes to nothing);
- ``client``: ``--foxglove`` with a WebSocket client subscribed to every channel from before
  time starts (the view's default ``max_rate: 0``: every message).

Per run it prints the launcher's ``meta.steps_per_s`` (first to last sample) and, with a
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
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ('ehs_plant', 'ehs_observers', 'ehs_planner', 'ehs_controller', 'ehs_bringup')
FORMS = ('off', 'idle', 'client')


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


def _run(form: str, args: argparse.Namespace, env: dict[str, str]) -> tuple[float, int]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'run.json'
        cmd = [sys.executable, '-m', 'ehs_bringup.launcher', '--duration', str(args.duration)]
        cmd += ['--no-record', '--json', str(out)]
        port = _free_port()
        if form != 'off':
            cmd += ['--foxglove', str(port)]
        counts = [0]
        stop = threading.Event()
        client = None
        if form == 'client':
            client = threading.Thread(
                target=lambda: asyncio.run(_subscribe_all(port, stop, counts)), daemon=True
            )
            client.start()
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
        stop.set()
        if client is not None:
            client.join(5.0)
        if proc.returncode != 0:
            lines = [ln for ln in proc.stdout.splitlines() if ' t = ' not in ln]
            tail = '\n'.join(lines[-40:])
            raise SystemExit(f'{form}: launcher exit {proc.returncode}\n{tail}')
        doc = json.loads(out.read_text())
        return float(doc['meta']['steps_per_s']), counts[0]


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
            rate, received = _run(form, args, env)
            rates[form].append(rate)
            extra = f', {received} messages to the client' if form == 'client' else ''
            load = os.getloadavg()[0]
            print(f'run {n + 1} {form:6s}: {rate:7.0f} steps/s{extra} (load {load:.1f})')
    base = statistics.median(rates['off']) if rates.get('off') else None
    print()
    for form, values in rates.items():
        median = statistics.median(values)
        rel = f', {100.0 * (median / base - 1.0):+.1f} % against off' if base else ''
        spread = f'{min(values):.0f}-{max(values):.0f}'
        print(f'{form:6s}: median {median:.0f} steps/s (range {spread}){rel}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
