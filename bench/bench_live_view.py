# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The loop with and without the live view (``ehs_launch --foxglove``), lockstep and real time.

Runs ``python -m ehs_bringup.launcher`` in these forms, interleaved (one run of each form per
round, ``--repeat`` rounds, the order rotated by one form each round) so that the shared
machine's load hits them alike:

- lockstep, case 1 / proposed, separate processes, ``--duration`` simulated s, no recorder
  (the view in its own process, with a DDS reader per subscribed topic): ``off`` (no live
  view); ``idle`` (``--foxglove``, no client); ``client`` (a WebSocket client subscribed to
  every channel from before time starts, the view's defaults); ``client-nice0``
  (``--foxglove-nice 0``); ``client-1hz`` (``--foxglove-max-rate 1``: DDS delivers every
  sample to the readers, the view takes once a second); ``client-all``
  (``--foxglove-max-rate 0``: every message);
- lockstep recorded (into a temporary folder): ``rec`` (no live view); ``rec-idle`` and
  ``rec-client`` (the view served from the recorder's process, the default with a
  recorder); ``rec-client-process`` (``--foxglove-process``: the view in its own process
  beside the recorder);
- real time, recorded, ``--realtime --compose --scenario case2 --controller proposed
  --duration --rt-duration --period --rt-period``: ``rt-off``, ``rt-client`` (served from the
  recorder), ``rt-client-process``; and the same on the emulated board (``--emulate``):
  ``emu-off``, ``emu-client``.

Per run it prints the launcher's ``meta.steps_per_s`` (lockstep) or the command timing of
its ``--json`` meta (real time: late commands and their fraction of the engaged samples,
latency p99 and max, actuator overruns), the CPU time over their lives (``/proc/<pid>/stat``,
start-up included, per simulated sample) of the loop's processes, of the recorder and of
the live view's own process, the recorder's own figure of CPU per message between its first
and last message (its whole process: with the view served from it, the view's threads too),
how many messages the client received and its CPU, and the 1-minute load average. The
client is a Python ``websockets`` client on a thread of this process, at niceness
``--client-nice`` (19: it stands for the Foxglove app, which takes what the loop leaves or
runs on the user's own computer; 0: it competes with the loop for the two cores). Each
round starts with the machine's speed: one offline case-1 / proposed run
(``bench_offline.py``'s ``best_wall``, simulated s per wall s). Then per form the median and
the range; for each form with a baseline (``off``, ``rec``, ``rt-off``, ``emu-off``) the
ratio of steps/s to the baseline's *in the same round* (median and range over the rounds:
the pairing cancels most of the load's drift) or the difference of late commands. A
lockstep run that does not end within ``--run-timeout``, or fails, is run again (said in a
line); a real-time run that fails (a loaded machine can latch the actuator's watchdog before
the engagement) is counted as failed, with its reason. Its own ROS domain (reserved with
domain_coordinator, or ``--domain``) and localhost-only discovery.

``--sdk-only HZ`` measures only the foxglove-sdk server's CPU per message sent, in this
process, with no launcher run (:func:`sdk_cost`).

Example::

    .venv/bin/python bench/bench_live_view.py --forms rec,rec-client --duration 5 --repeat 6
    .venv/bin/python bench/bench_live_view.py --sdk-only 100
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import re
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

from ehs_runtime.version import EHS_PACKAGES

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = EHS_PACKAGES
_TICK = os.sysconf('SC_CLK_TCK')
VIEW_MODULE = 'ehs_bringup.live_view_node'
RECORDER_MODULE = 'ehs_bringup.recorder_node'
#: The recorder's closing line: its process's CPU per message between its first and last
#: message (every thread: with the view served from its process, the view's too).
RECORDER_FIGURES = re.compile(r'\[recorder\].*closed .* CPU [\d.]+ s \(([\d.]+) us/message')


class Form(NamedTuple):
    """What a form runs: the mode, the recorder, the live view, a client, extra options."""

    mode: str  # 'lockstep', 'realtime' or 'emulate'
    record: bool
    view: bool
    client: bool
    options: tuple[str, ...] = ()
    baseline: str = ''  # the form it is paired with


FORMS = {
    'off': Form('lockstep', False, False, False),
    'idle': Form('lockstep', False, True, False, baseline='off'),
    'client': Form('lockstep', False, True, True, baseline='off'),
    'client-nice0': Form('lockstep', False, True, True, ('--foxglove-nice', '0'), 'off'),
    'client-1hz': Form('lockstep', False, True, True, ('--foxglove-max-rate', '1'), 'off'),
    'client-all': Form('lockstep', False, True, True, ('--foxglove-max-rate', '0'), 'off'),
    'rec': Form('lockstep', True, False, False),
    'rec-idle': Form('lockstep', True, True, False, baseline='rec'),
    'rec-client': Form('lockstep', True, True, True, baseline='rec'),
    'rec-client-process': Form('lockstep', True, True, True, ('--foxglove-process',), 'rec'),
    'rt-off': Form('realtime', True, False, False),
    'rt-client': Form('realtime', True, True, True, baseline='rt-off'),
    'rt-client-process': Form('realtime', True, True, True, ('--foxglove-process',), 'rt-off'),
    'emu-off': Form('emulate', True, False, False),
    'emu-client': Form('emulate', True, True, True, baseline='emu-off'),
}
DEFAULT_FORMS = ('rec', 'rec-client', 'rec-client-process', 'off', 'client')


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return int(s.getsockname()[1])


def _client_thread(port: int, stop: threading.Event, counts: list[int], nice: int) -> None:
    """The client, on its own thread at niceness ``nice``; CPU seconds in ``counts[1]``."""
    os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), nice)
    start = time.thread_time()
    try:
        asyncio.run(_subscribe_all(port, stop, counts))
    finally:
        counts[1] = time.thread_time() - start


async def _subscribe_all(port: int, stop: threading.Event, counts: list[Any]) -> None:
    import websockets

    for _ in range(300):  # the server comes up a little after the launcher starts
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
    client_cpu: float  # CPU [s] of the client's thread
    view_cpu: float  # CPU [s] of the live view's own process, 0 without one
    recorder_cpu: float  # CPU [s] of the recorder (with the hosted view), 0 without one
    loop_cpu: float  # CPU [s] of the loop's processes (the launcher's other children)
    load: float  # 1-minute load average at the end
    samples: float  # simulated samples of the run
    recorder_us: float | None  # the recorder's CPU per message between its first and last


def _command(name: str, args: argparse.Namespace, tmp: Path, port: int) -> list[str]:
    form = FORMS[name]
    cmd = [sys.executable, '-m', 'ehs_bringup.launcher', '--json', str(tmp / 'run.json')]
    if form.mode == 'lockstep':
        cmd += ['--duration', str(args.duration)]
    else:
        cmd += ['--realtime', '--compose', '--scenario', 'case2', '--controller', 'proposed']
        cmd += ['--duration', str(args.rt_duration), '--period', str(args.rt_period)]
        if form.mode == 'emulate':
            cmd += ['--emulate']
    cmd += ['--bag-dir', str(tmp / 'bags')] if form.record else ['--no-record']
    if form.view:
        cmd += ['--foxglove', str(port), *form.options]
    return cmd


class StalledError(Exception):
    """A lockstep run that did not end within ``--run-timeout`` (the lockstep graph that
    loses its first sample on a loaded machine, docs/reliability.md) or failed: it is run
    again."""


STALLS: dict[str, int] = {}


def _run(name: str, args: argparse.Namespace, env: dict[str, str]) -> Run:
    for _ in range(3):
        try:
            return _run_once(name, args, env)
        except StalledError:
            STALLS[name] = STALLS.get(name, 0) + 1
            print(
                f'      {name}: no end after {args.run_timeout:g} s or failed; again', flush=True
            )
    raise SystemExit(f'{name}: stalled three times')


def _run_once(name: str, args: argparse.Namespace, env: dict[str, str]) -> Run:
    form = FORMS[name]
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        port = _free_port()
        cmd = _command(name, args, tmp, port)
        counts: list[Any] = [0, 0.0]
        stop = threading.Event()
        client = None
        if form.client:
            client = threading.Thread(
                target=_client_thread, args=(port, stop, counts, args.client_nice), daemon=True
            )
            client.start()
        log = tmp / 'out.txt'
        with open(log, 'w') as sink:
            proc = subprocess.Popen(cmd, env=env, stdout=sink, stderr=subprocess.STDOUT)
            seen: dict[int, tuple[str, float]] = {}
            deadline = time.monotonic() + args.run_timeout
            next_scan = 0.0
            while proc.poll() is None and time.monotonic() < deadline:
                if time.monotonic() >= next_scan:  # new processes: a scan of /proc, ~1/s
                    next_scan = time.monotonic() + 1.0
                    for pid, (module, cpu) in _descendants(proc.pid).items():
                        seen[pid] = (module or seen.get(pid, ('',))[0], cpu)
                for pid, (module, _) in list(seen.items()):  # the known ones: their stat
                    cpu = _cpu_of(pid)
                    if cpu is not None:  # an exited child has no stat left: its last value
                        seen[pid] = (module, cpu)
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
            raise StalledError(name)
        if proc.returncode != 0:
            lines = [ln for ln in log.read_text().splitlines() if ' t = ' not in ln]
            why = next((ln for ln in lines if 'FAULT' in ln or 'refused' in ln), lines[-1])
            if form.mode == 'lockstep' or not (tmp / 'run.json').is_file():
                if form.mode != 'lockstep':  # a real-time run that failed is a figure too
                    print(f'      {name}: launcher exit {proc.returncode}: {why}', flush=True)
                    load = os.getloadavg()[0]
                    return Run({}, counts[0], counts[1], 0.0, 0.0, 0.0, load, 1.0, None)
                print(f'      {name}: launcher exit {proc.returncode}: {lines[-1]}', flush=True)
                raise StalledError(name)  # a lockstep run that failed is run again
        doc = json.loads((tmp / 'run.json').read_text())
        figures = RECORDER_FIGURES.search(log.read_text())

        def cpu_of(module: str) -> float:
            return sum(cpu for m, cpu in seen.values() if m == module)

        loop = sum(cpu for m, cpu in seen.values() if m not in (VIEW_MODULE, RECORDER_MODULE))
        duration = args.duration if form.mode == 'lockstep' else args.rt_duration
        period = 0.001 if form.mode == 'lockstep' else args.rt_period
        return Run(
            doc['meta'],
            counts[0],
            counts[1],
            cpu_of(VIEW_MODULE),
            cpu_of(RECORDER_MODULE),
            loop,
            os.getloadavg()[0],
            duration / period,
            float(figures.group(1)) if figures else None,
        )


def _descendants(launcher: int) -> dict[int, tuple[str, float]]:
    """pid -> (module run with ``-m``, CPU seconds so far) of the launcher's children (and
    theirs: a ``chrt`` prefix execs, a ``-m`` module is found in the command line)."""
    out = {}
    parents = {launcher}
    stats = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / 'stat').read_text().rsplit(')', 1)[1].split()
            argv = (entry / 'cmdline').read_bytes().split(b'\0')
        except OSError:
            continue
        stats.append((int(entry.name), int(fields[1]), fields, argv))
    for pid, ppid, fields, argv in sorted(stats):
        if ppid not in parents:
            continue
        parents.add(pid)
        module = argv[argv.index(b'-m') + 1].decode() if b'-m' in argv else ''
        out[pid] = (module, (int(fields[11]) + int(fields[12])) / _TICK)
    return out


def _cpu_of(pid: int) -> float | None:
    """CPU seconds so far of process ``pid`` (``None`` once it is gone)."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / _TICK


def _machine_speed() -> float:
    """Simulated s per wall s of one offline case-1 / proposed run (bench_offline.py)."""
    sys.path.insert(0, str(ROOT / 'bench'))
    from bench_offline import best_wall

    from ehs_workbench.scenario import load_scenario

    scenario = load_scenario('case1')
    return scenario.duration / best_wall(scenario, 'proposed', 1)


_SDK_CLIENT = """
import asyncio, json, sys, websockets
async def main():
    url = 'ws://127.0.0.1:' + sys.argv[1]
    async with websockets.connect(url, subprotocols=['foxglove.sdk.v1'], max_size=None) as ws:
        ids = set()
        while len(ids) < int(sys.argv[2]):
            doc = json.loads(await ws.recv())
            if doc['op'] == 'advertise':
                ids |= {c['id'] for c in doc['channels']}
        subs = [{'id': n, 'channelId': c} for n, c in enumerate(sorted(ids))]
        await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))
        async for _ in ws:
            pass
asyncio.run(main())
"""


def sdk_cost(rate: float, seconds: float = 5.0, topics: int = 11) -> None:
    """``--sdk-only``: the foxglove-sdk server's CPU per message sent, alone.

    This process logs ``topics`` channels of 184-byte messages ``rate`` times a second to
    one client (a ``websockets`` client in another process) subscribed to all of them, and
    prints its own CPU (every thread: the ``Channel.log`` calls and the SDK's) per message.
    """
    import foxglove

    context = foxglove.Context()
    schema = foxglove.Schema(name='t', encoding='ros2msg', data=b'float64 data')
    channels = [
        foxglove.Channel(f'/t{n}', schema=schema, message_encoding='cdr', context=context)
        for n in range(topics)
    ]
    server = foxglove.start_server(host='127.0.0.1', port=0, context=context)
    client = subprocess.Popen([sys.executable, '-c', _SDK_CLIENT, str(server.port), str(topics)])
    try:
        while not all(c.has_sinks() for c in channels):
            time.sleep(0.05)
        data = b'\x00\x01\x00\x00' + bytes(180)
        cpu0, start, sent = time.process_time(), time.monotonic(), 0
        tick = start
        while time.monotonic() - start < seconds:
            tick += 1.0 / rate
            time.sleep(max(0.0, tick - time.monotonic()))
            for channel in channels:
                channel.base.log(data, sent)
                sent += 1
        cpu = time.process_time() - cpu0
    finally:
        server.stop()
        client.kill()
        client.wait()
    print(
        f'foxglove-sdk alone: {topics} channels at {rate:g} Hz, {sent} messages: process CPU '
        f'{cpu:.3f} s = {1e6 * cpu / sent:.1f} µs/message, {100.0 * cpu / seconds:.1f} % of a core'
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=5.0, help='lockstep simulated s')
    parser.add_argument('--rt-duration', type=float, default=4.0, help='real-time s')
    parser.add_argument(
        '--rt-period', type=float, default=0.001, help='real-time period [s] (0.002: 500 Hz)'
    )
    parser.add_argument('--repeat', type=int, default=3, help='rounds (runs per form)')
    parser.add_argument(
        '--run-timeout', type=float, default=120.0, help='wall s before a run counts as stalled'
    )
    parser.add_argument('--forms', default=','.join(DEFAULT_FORMS), help=f'of {", ".join(FORMS)}')
    parser.add_argument(
        '--client-nice',
        type=int,
        default=19,
        help="niceness of the client's thread (default 19: the client stands for the Foxglove "
        "app, which takes what the loop leaves or runs on the user's own computer; 0: it "
        'competes with the loop)',
    )
    parser.add_argument(
        '--sdk-only',
        metavar='HZ',
        type=float,
        help="only the foxglove-sdk server's CPU per message, alone: 11 channels at HZ to one "
        'client (no launcher run)',
    )
    parser.add_argument(
        '--no-speed', action='store_true', help='skip the offline speed run of each round'
    )
    parser.add_argument(
        '--domain', type=int, help='ROS_DOMAIN_ID (default: a free one from domain_coordinator)'
    )
    args = parser.parse_args()
    if args.sdk_only is not None:
        sdk_cost(args.sdk_only)
        return 0
    unknown = set(args.forms.split(',')) - set(FORMS) - {''}
    if unknown:
        parser.error(f'unknown forms: {", ".join(sorted(unknown))}')
    if args.domain is None:
        import domain_coordinator

        with domain_coordinator.domain_id() as domain:  # held while the runs use it
            args.domain = domain
            return _bench(args)
    return _bench(args)


def _stats(values: list[float], spec: str) -> str:
    """Median (range) of ``values``."""
    if not values:
        return 'n/a'
    return f'{statistics.median(values):{spec}} ({min(values):{spec}}-{max(values):{spec}})'


def _per_sample(runs: list[Run], field: str) -> str:
    """Median (range) of a CPU field of ``runs`` in µs per simulated sample."""
    return _stats([1e6 * getattr(r, field) / r.samples for r in runs], '.0f')


def _late(meta: dict[str, Any]) -> float | None:
    """Late commands of a real-time run (its late fraction of the engaged samples); None for
    a run that failed or engaged no sample."""
    fraction = meta.get('late_fraction')
    return None if fraction is None else fraction * meta.get('engaged_samples', 0)


def _describe(name: str, run: Run) -> str:
    form, meta = FORMS[name], run.meta
    if not meta:
        return 'failed'
    if form.mode == 'lockstep':
        text = f'{meta["steps_per_s"]:5.0f} steps/s'
    else:
        late = _late(meta)
        text = (
            f'late {"n/a" if late is None else f"{late:.0f}"} of {meta["engaged_samples"]} '
            f'engaged ({_fmt(meta["late_fraction"], 1.0, ".4f")}), p99 '
            f'{_fmt(meta["latency_p99_s"], 1e3, ".1f")} ms, max '
            f'{_fmt(meta["latency_max_s"], 1e3, ".1f")} ms, {meta["overruns"]} overruns'
        )
    text += f', CPU/sample: loop {1e6 * run.loop_cpu / run.samples:.0f} µs'
    if form.record:
        text += f', recorder {1e6 * run.recorder_cpu / run.samples:.0f} µs'
        if run.recorder_us is not None:
            text += f' (running: {run.recorder_us:.1f} µs/message)'
    if run.view_cpu:
        text += f', view process {1e6 * run.view_cpu / run.samples:.0f} µs'
    if form.client:
        text += f'; {run.received} messages to the client (its CPU {run.client_cpu:.2f} s)'
    return text


def _fmt(value: float | None, scale: float, spec: str) -> str:
    return 'n/a' if value is None else format(scale * value, spec)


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
    speeds: list[float] = []
    for n in range(args.repeat):
        if not args.no_speed:
            speeds.append(_machine_speed())
            speed = f'offline case1/proposed {speeds[-1]:.1f} simulated s/s'
            print(f'round {n + 1}: {speed}', flush=True)
        for name in forms[n % len(forms) :] + forms[: n % len(forms)]:
            run = _run(name, args, env)
            runs[name].append(run)
            line = f'run {n + 1} {name:18s}: {_describe(name, run)} (load {run.load:.1f})'
            print(line, flush=True)
    loads = [r.load for v in runs.values() for r in v]
    print(f'\nload average (1 min) after the runs: {min(loads):.1f}-{max(loads):.1f}')
    if speeds:
        print(f'offline case1/proposed per round: {_stats(speeds, ".1f")} simulated s/s')
    if STALLS:
        print('stalled and run again: ' + ', '.join(f'{f} {n}x' for f, n in STALLS.items()))
    for name, values in runs.items():
        form = FORMS[name]
        done = [r for r in values if r.meta]  # a failed real-time run has no figures
        cpu = f'loop {_per_sample(done, "loop_cpu")}'
        if form.record:
            cpu += f', recorder {_per_sample(done, "recorder_cpu")}'
            running = [r.recorder_us for r in done if r.recorder_us is not None]
            cpu += f' (running: {_stats(running, ".1f")} µs/message)'
        if any(r.view_cpu for r in done):
            cpu += f', view {_per_sample(done, "view_cpu")}'
        base = runs.get(form.baseline, [])
        if form.mode == 'lockstep':
            text = f'steps/s {_stats([r.meta["steps_per_s"] for r in values], ".0f")}'
            if base:
                ratios = [
                    r.meta['steps_per_s'] / b.meta['steps_per_s']
                    for r, b in zip(values, base, strict=False)
                ]
                text += f'; ÷ {form.baseline} in the same round {_stats(ratios, ".3f")}'
        else:
            late = [v for v in map(_late, (r.meta for r in done)) if v is not None]
            p99 = [1e3 * r.meta['latency_p99_s'] for r in done if r.meta['latency_p99_s']]
            text = f'failed {len(values) - len(done)} of {len(values)}; '
            text += f'late commands {_stats(late, ".0f")}, p99 {_stats(p99, ".1f")} ms'
            text += f', overruns {_stats([float(r.meta["overruns"]) for r in done], ".0f")}'
            if base:
                pairs = [
                    (_late(r.meta), _late(b.meta)) for r, b in zip(values, base, strict=False)
                ]
                diffs = [a - b for a, b in pairs if a is not None and b is not None]
                text += f'; late − {form.baseline} in the same round {_stats(diffs, "+.0f")}'
        print(f'{name:18s}: {text}; CPU/sample µs: {cpu}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
