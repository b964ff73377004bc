# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Lockstep throughput of the whole node graph, CPU per process, and where the time goes.

Runs ``ehs_launch`` (``python -m ehs_bringup.launcher``) for case 1 with the proposed
controller as a subprocess: plant, estimator, planner and controller plus the launcher's own
monitor node, without the recorder (``--record`` adds it), in the two bring-up forms:

- ``separate``: one process per node;
- ``compose``: the loop nodes in one process (``--compose``, :mod:`ehs_bringup.container`).

Per run it prints the launcher's steps/s (``meta.steps_per_s`` of its ``--json``: first to
last sample, no start-up), the CPU of every process of the graph over the running phase
(utime + stime from ``/proc/<pid>/stat`` between the launcher's "starting time" and
"scenario complete" lines, as µs per step and as % of one core) and the load average, which
says how quiet the machine was. ``--profile`` then runs each form once more with
``EHS_PROFILE`` set (:func:`ehs_runtime.lifecycle.profiled`: every node's spin loop under
cProfile) and prints the top entries of the estimator (separate) and of the container
(composed); profiled runs are slower and are not counted in the throughput.

Everything runs on localhost-only discovery in its own ROS domain (``--domain``), with this
interpreter and the repository's sources first on ``PYTHONPATH``.

Example::

    .venv/bin/python bench/bench_lockstep.py --duration 10 --repeat 3 --profile
"""

from __future__ import annotations

import argparse
import json
import os
import pstats
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from ehs_runtime.version import EHS_PACKAGES

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = EHS_PACKAGES
FORMS = ('separate', 'compose')
_TICK = os.sysconf('SC_CLK_TCK')
_STARTED = 'graph connected: starting time'
_COMPLETE = 'scenario complete'
#: ``python -m <module>`` of a child -> the name printed.
_NAMES = {
    'ehs_plant.plant_node': 'plant',
    'ehs_observers.estimator_node': 'estimator',
    'ehs_planner.planner_node': 'planner',
    'ehs_controller.controller_node': 'controller',
    'ehs_bringup.container': 'container',
    'ehs_bringup.recorder_node': 'recorder',
}
#: Profiles printed after ``--profile``: (form, profile file, title).
_PROFILES = (
    ('separate', 'estimator', 'estimator process (separate)'),
    ('compose', 'container', 'container process (composed: all four loop nodes)'),
)


# -- /proc ------------------------------------------------------------------------------


def cpu_seconds(pid: int) -> float | None:
    """utime + stime [s] of a process (None once it is gone)."""
    try:
        with open(f'/proc/{pid}/stat', encoding='ascii') as stream:
            stat = stream.read()
    except OSError:
        return None
    fields = stat[stat.rindex(')') + 2 :].split()  # after "pid (comm) "
    return (int(fields[11]) + int(fields[12])) / _TICK  # fields 14 and 15 of stat(5)


def children(pid: int) -> list[int]:
    """Direct children of ``pid``."""
    try:
        with open(f'/proc/{pid}/task/{pid}/children', encoding='ascii') as stream:
            return [int(p) for p in stream.read().split()]
    except OSError:
        return []


def process_name(pid: int) -> str:
    try:
        with open(f'/proc/{pid}/cmdline', 'rb') as stream:
            argv = stream.read().decode(errors='replace').split('\0')
    except OSError:
        return f'pid {pid}'
    if '-m' in argv:
        module = argv[argv.index('-m') + 1]
        return _NAMES.get(module, module)
    return Path(argv[0]).name if argv and argv[0] else f'pid {pid}'


class CpuWatch:
    """Samples the CPU time of a process tree; snapshots on demand."""

    def __init__(self, root: int) -> None:
        self.root = root
        self.names: dict[int, str] = {root: 'launcher (monitor)'}
        self.last: dict[int, float] = {}
        self.marks: dict[str, dict[int, float]] = {}

    def sample(self) -> dict[int, float]:
        pids = [self.root, *children(self.root)]
        now = {}
        for pid in pids:
            if pid not in self.names:
                self.names[pid] = process_name(pid)
            cpu = cpu_seconds(pid)
            if cpu is not None:
                now[pid] = self.last[pid] = cpu
        return now

    def mark(self, name: str) -> None:
        self.sample()
        self.marks[name] = dict(self.last)

    def between(self, start: str, end: str) -> dict[str, float]:
        """CPU [s] per process name from mark ``start`` to ``end`` (last sample if gone)."""
        a, b = self.marks.get(start, {}), self.marks.get(end, self.last)
        out: dict[str, float] = {}
        for pid, cpu0 in a.items():
            cpu1 = b.get(pid, self.last.get(pid, cpu0))
            name = self.names.get(pid, str(pid))
            out[name] = out.get(name, 0.0) + cpu1 - cpu0
        return out


# -- one run ----------------------------------------------------------------------------


def bench_env(domain: int, log_dir: Path, profile_dir: Path | None) -> dict[str, str]:
    """A copy of this environment with the sources, localhost discovery and the domain."""
    env = dict(os.environ)
    sources = [str(ROOT / pkg) for pkg in PACKAGES]
    if env.get('PYTHONPATH'):
        sources.append(env['PYTHONPATH'])
    env['PYTHONPATH'] = os.pathsep.join(sources)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(domain)
    env['ROS_LOG_DIR'] = str(log_dir)
    env.pop('ROS_LOCALHOST_ONLY', None)
    env.pop('EHS_PROFILE', None)
    if profile_dir is not None:
        env['EHS_PROFILE'] = str(profile_dir)
    return env


def run_once(
    form: str, args: argparse.Namespace, work: Path, profile_dir: Path | None = None
) -> dict[str, Any]:
    """One launcher run: steps/s, CPU per process over the running phase, load average."""
    out_json = work / f'{form}_{time.monotonic_ns()}.json'
    cmd = [
        sys.executable,
        '-m',
        'ehs_bringup.launcher',
        '--scenario',
        'case1',
        '--controller',
        'proposed',
        '--duration',
        f'{args.duration:g}',
        '--json',
        str(out_json),
        '--bag-dir',
        str(work / 'bags'),
    ]
    if not args.record:
        cmd.append('--no-record')
    if form == 'compose':
        cmd.append('--compose')
    env = bench_env(args.domain, work / 'ros_log', profile_dir)
    load_before = os.getloadavg()
    proc = subprocess.Popen(
        cmd,
        cwd=str(ROOT),
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    watch = CpuWatch(proc.pid)
    lines: list[str] = []

    def read_stderr() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            lines.append(line.rstrip('\n'))
            if _STARTED in line:
                watch.mark('start')
            elif _COMPLETE in line:
                watch.mark('end')

    reader = threading.Thread(target=read_stderr, daemon=True)
    reader.start()
    try:
        while proc.poll() is None:
            watch.sample()
            time.sleep(0.1)
    except KeyboardInterrupt:
        proc.terminate()
        raise
    reader.join(timeout=5.0)
    load_after = os.getloadavg()
    if proc.returncode != 0 or not out_json.exists():
        tail = '\n'.join(lines[-20:])
        raise RuntimeError(f'{form}: ehs_launch exited with {proc.returncode}:\n{tail}')
    meta = json.loads(out_json.read_text(encoding='utf-8'))['meta']
    samples = round(args.duration / args.period)
    cpu = watch.between('start', 'end')
    return {
        'form': form,
        'steps_per_s': meta['steps_per_s'],
        'wall_s': meta['wall_s'],
        'samples': samples,
        'cpu_s': cpu,
        'cpu_us_per_step': {name: 1e6 * s / samples for name, s in cpu.items()},
        'run_s': samples / meta['steps_per_s'] if meta['steps_per_s'] else None,
        'load_before': load_before,
        'load_after': load_after,
    }


# -- output -----------------------------------------------------------------------------


def print_run(run: dict[str, Any]) -> None:
    load = ' '.join(f'{x:.2f}' for x in run['load_before'])
    print(
        f'{run["form"]:>8}: {run["steps_per_s"]:7.0f} steps/s  ({run["samples"]} samples, '
        f'wall {run["wall_s"]:.1f} s, load average before {load})'
    )
    span = run['run_s'] or 0.0
    for name, us in sorted(run['cpu_us_per_step'].items(), key=lambda kv: -kv[1]):
        share = 100.0 * run['cpu_s'][name] / span if span else 0.0
        print(f'          {name:<20} {us:7.1f} µs/step  {share:5.1f} % of a core')
    total = sum(run['cpu_us_per_step'].values())
    print(f'          {"all":<20} {total:7.1f} µs/step')


def print_summary(runs: list[dict[str, Any]]) -> None:
    print('\n== summary (median of the runs) ==')
    for form in FORMS:
        rates = [r['steps_per_s'] for r in runs if r['form'] == form]
        if not rates:
            continue
        names = sorted({n for r in runs if r['form'] == form for n in r['cpu_us_per_step']})
        cpu = {
            n: statistics.median(
                r['cpu_us_per_step'].get(n, 0.0) for r in runs if r['form'] == form
            )
            for n in names
        }
        per = ', '.join(f'{n} {v:.0f}' for n, v in sorted(cpu.items(), key=lambda kv: -kv[1]))
        print(
            f'{form:>8}: {statistics.median(rates):6.0f} steps/s '
            f'(min {min(rates):.0f}, max {max(rates):.0f}, n = {len(rates)}); '
            f'CPU µs/step: {per}'
        )


#: Blocking calls: idle time, not work (the wait for messages, the final acknowledgements).
_IDLE = ('rclpy._rclpy_pybind11.wait>', 'rclpy._rclpy_pybind11.wait_for_all_acked>')


def print_profile(path: Path, title: str, top: int, samples: int) -> None:
    """The top entries by own time, as % of the busy time (the spin loop less its waits)."""
    stats = pstats.Stats(str(path))
    total = stats.total_tt  # type: ignore[attr-defined]
    rows = []
    idle = 0.0
    for (file, line, func), (_cc, ncalls, tt, ct, _callers) in stats.stats.items():  # type: ignore[attr-defined]
        if func.endswith(_IDLE):
            idle += tt
            continue
        where = f'{Path(file).name}:{line}({func})' if line else func
        rows.append((tt, ct, ncalls, where))
    busy = max(total - idle, 1e-9)
    print(
        f'\n== profile: {title}: {total:.2f} s in the spin loop, {idle:.2f} s of it blocked '
        f'(wait, final acks); busy {busy:.2f} s = {1e6 * busy / samples:.0f} µs/step '
        '(with cProfile overhead) =='
    )
    print(f'{"tottime":>8} {"% busy":>6} {"cumtime":>8} {"calls":>9}  function')
    for tt, ct, ncalls, where in sorted(rows, reverse=True)[:top]:
        print(f'{tt:8.3f} {100.0 * tt / busy:6.1f} {ct:8.3f} {ncalls:9d}  {where}')


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=10.0, help='simulated seconds')
    parser.add_argument('--period', type=float, default=1e-3, help="case 1's period [s]")
    parser.add_argument('--repeat', type=int, default=3, help='runs per form')
    parser.add_argument('--forms', default=','.join(FORMS), help='separate, compose or both')
    parser.add_argument('--record', action='store_true', help='with the recorder')
    parser.add_argument('--profile', action='store_true', help='profile one run per form')
    parser.add_argument('--profile-duration', type=float, default=3.0, help='[s] simulated')
    parser.add_argument('--top', type=int, default=20, help='profile entries printed')
    parser.add_argument('--domain', type=int, default=171, help='ROS_DOMAIN_ID')
    parser.add_argument('--json', metavar='PATH', help='write the runs as JSON')
    args = parser.parse_args(argv)
    forms = [f for f in args.forms.split(',') if f]
    if any(f not in FORMS for f in forms):
        parser.error(f'--forms takes {", ".join(FORMS)}')

    with tempfile.TemporaryDirectory(prefix='ehs_bench_lockstep_') as tmp:
        work = Path(tmp)
        runs = []
        print(f'case 1 / proposed, {args.duration:g} s, recorder {"on" if args.record else "off"}')
        for _ in range(args.repeat):
            for form in forms:  # interleaved: a change of load hits both forms alike
                run = run_once(form, args, work)
                runs.append(run)
                print_run(run)
        print_summary(runs)
        if args.profile:
            profiled = argparse.Namespace(**{**vars(args), 'duration': args.profile_duration})
            for form, name, title in _PROFILES:
                if form not in forms:
                    continue
                folder = work / f'profile_{form}'
                run_once(form, profiled, work, profile_dir=folder)
                path = folder / f'{name}.prof'
                if path.exists():
                    samples = round(args.profile_duration / args.period)
                    print_profile(path, title, args.top, samples)
                else:
                    print(f'\n(no profile written at {path})')
        if args.json:
            Path(args.json).write_text(json.dumps(runs, indent=2), encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())
