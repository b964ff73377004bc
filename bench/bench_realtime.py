# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Real-time timing of ``ehs_launch --realtime``: composed and separate, 1 kHz and 500 Hz,
with and without the recorder (docs/realtime.md).

Forms: ``composed`` (the control nodes, and with a board the driver, in one process, their loop
topics passed in-process, recorded from the process's ``record_feed``; with a board the direct
loop of :mod:`ehs_runtime.direct_loop`), ``composed-spin`` (the same on the spin loop, the
driver reading the board in a thread of its own, ``EHS_DIRECT_LOOP=0``: what the composed form
did before the direct loop), ``composed-topics`` (the same, recorded from the topics
themselves, ``EHS_RECORD_FEED=0``: what the composed form did before the feed; with the
recorder only), ``composed-dds`` (the same process with the loop topics through DDS,
``EHS_INTRA_PROCESS=0``: what the composed form did before the in-process delivery) and
``separate`` (a process per node). Each configuration is one short run of case 2
(``--scenario``) with the proposed controller against the emulated board (``--emulate``: the
valve driver, composed beside the controllers or in its own process; ``--plant``: the simulated
plant in real-time mode instead). Per run it prints the command timing at the actuator (late
fraction, latency p50/p99/max: see :mod:`ehs_workbench.timing`), the plant's tick jitter and
overruns, and the CPU seconds of each process, the loop's share of a core over the engaged run
(``loop_cpu_fraction``), the direct loop's own path (frame in → command out) p50/p99, and Me
against the lockstep run of the same scenario (the same cores offline) and against that run
with the encoder quantised as the emulated board counts it (``Me/sensed``: the like-for-like
reference, so the ratio is what the timing cost, not the board's sensors); with ``--rounds``
also each configuration's medians. A figure means little without the machine's speed and
load: the script prints the load average, and docs/performance.md quotes
``bench/bench_offline.py`` beside it::

    .venv/bin/python bench/bench_realtime.py [--duration 4] [--only composed-1000-rec]
        [--scenario case2] [--plant] [--rt-priority 50] [--rounds 1]

``--rounds N`` runs the selected configurations N times, one after another in turn (so that
a change of the machine's speed during the batch falls on all of them alike).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from ehs_bringup.compose_options import DIRECT_LOOP_ENV, INTRA_PROCESS_ENV, RECORD_FEED_ENV

CONFIGS = [
    (form, rate, record)
    for form in ('composed', 'composed-spin', 'composed-topics', 'composed-dds', 'separate')
    for rate in (1000, 500)
    for record in (True, False)
    if record or form != 'composed-topics'
]


def _name(form: str, rate: int, record: bool) -> str:
    return f'{form}-{rate}-{"rec" if record else "norec"}'


def _run(
    form: str, rate: int, record: bool, duration: float, folder: Path, extra: list[str]
) -> dict:
    out = folder / f'{_name(form, rate, record)}.json'
    argv = [sys.executable, '-m', 'ehs_bringup.launcher', '--realtime']
    argv += ['--controller', 'proposed', '--duration', str(duration)]
    argv += ['--period', str(1.0 / rate), '--json', str(out), '--bag-dir', str(folder / 'bags')]
    if form.startswith('composed'):
        argv.append('--compose')
    if not record:
        argv.append('--no-record')
    argv += extra
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env[INTRA_PROCESS_ENV] = '0' if form == 'composed-dds' else '1'
    env[RECORD_FEED_ENV] = '0' if form == 'composed-topics' else '1'
    env[DIRECT_LOOP_ENV] = '0' if form == 'composed-spin' else '1'
    proc = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=300)
    if not out.is_file():
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
        return {'error': f'exit {proc.returncode}: ' + ' | '.join(tail)}
    doc = json.loads(out.read_text())
    meta = doc['meta']
    result = next(iter(next(iter(doc.values())).values()))
    meta['Me'] = result.get('Me')
    meta['funnel'] = result.get('funnel_max_ratio')
    return meta


#: The fixed command latency [s] of the lockstep reference printed beside the others (about
#: the real-time runs' median, docs/performance.md).
REFERENCE_LATENCY = 0.3e-3


def _lockstep_me(
    scenario: str, duration: float, rate: int, encoder: float = 0.0, latency: float = 0.0
) -> float:
    """Me of the offline (lockstep) run of the same scenario, length and rate; with
    ``encoder`` [rad] the plant's encoder quantised to that resolution, with ``latency`` [s]
    a fixed command latency (the scenario's ``latency: fixed``)."""
    from dataclasses import replace

    from ehs_workbench.latency import LatencyParams
    from ehs_workbench.offline import run_offline
    from ehs_workbench.scenario import load_scenario

    sc = load_scenario(scenario)
    sc = replace(sc, duration=duration, period=1.0 / rate)
    if encoder:
        sc = replace(sc, plant=replace(sc.plant, encoder_resolution=encoder))
    if latency:
        sc = replace(sc, latency=LatencyParams(fixed=latency))
    return float(run_offline(sc, 'proposed').metrics['Me'])


def _board_encoder() -> float:
    """The emulated board's encoder resolution [rad] (board.yaml's calibration)."""
    from ehs_hardware.board.calibration import load_calibration

    return load_calibration().encoder.resolution


def _medians(rows: dict[str, list[dict[str, float]]]) -> None:
    """Each configuration's medians over its rounds."""
    print('medians over the rounds:')
    for name, runs in rows.items():
        keys = runs[0].keys()
        text = ', '.join(f'{k} {statistics.median(r[k] for r in runs):.4g}' for k in keys)
        print(f'  {name:26} ({len(runs)} runs) {text}')


def _ratio(value: float | None) -> str:
    return '—' if value is None else f'{value:.2f}'


def _ms(value: float | None) -> str:
    return '—' if value is None else f'{value * 1e3:.1f}'


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=4.0, help='run length [s]')
    parser.add_argument('--only', action='append', help='a configuration, e.g. composed-1000-rec')
    parser.add_argument(
        '--plant', action='store_true', help='the simulated plant, not the emulated board'
    )
    parser.add_argument('--rt-priority', type=int, default=50, help='ehs_launch --rt-priority')
    parser.add_argument('--rounds', type=int, default=1, help='runs of each configuration')
    parser.add_argument('--scenario', default='case2', help='the scenario of every run')
    args = parser.parse_args(argv)
    extra = ['--rt-priority', str(args.rt_priority)] + ([] if args.plant else ['--emulate'])
    extra += ['--scenario', args.scenario]
    lockstep = {rate: _lockstep_me(args.scenario, args.duration, rate) for rate in (1000, 500)}
    # like for like: the board's encoder counts, which the offline plant lacks, cost Me too
    encoder = 0.0 if args.plant else _board_encoder()
    sensed = {r: _lockstep_me(args.scenario, args.duration, r, encoder) for r in (1000, 500)}
    late = _lockstep_me(args.scenario, args.duration, 1000, latency=REFERENCE_LATENCY)
    print(
        f'lockstep Me at 1 kHz [1e-4 rad]: {lockstep[1000] * 1e4:.3f} (exact sensors), '
        f'{late * 1e4:.3f} (a fixed {REFERENCE_LATENCY * 1e3:g} ms command latency), '
        f'{sensed[1000] * 1e4:.3f} (the encoder counted as the board counts it)'
    )
    print(
        f'load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} on {os.cpu_count()} '
        'cores; compare with bench/bench_offline.py on the same machine'
    )
    actuator = 'simulated plant' if args.plant else 'emulated board + valve driver'
    print(f'actuator: {actuator}; SCHED_FIFO priority {args.rt_priority} (0: normal)')
    header = (
        f'{"configuration":26} {"late":>7} {"p50 ms":>7} {"p99 ms":>7} {"max ms":>7} '
        f'{"missed":>7} {"loop cpu":>8} {"path p50/p99 us":>15} {"Me/lockstep":>11} '
        f'{"Me/sensed":>9} {"funnel":>6} '
        f'{"jitter max ms":>13}  CPU s per process'
    )
    print(header)
    print('-' * len(header))
    rows: dict[str, list[dict[str, float]]] = {}
    with tempfile.TemporaryDirectory(prefix='bench_realtime_') as tmp:
        selected = [c for c in CONFIGS if not args.only or _name(*c) in args.only]
        for form, rate, record in selected * max(1, args.rounds):
            name = _name(form, rate, record)
            meta = _run(form, rate, record, args.duration, Path(tmp), extra)
            if 'error' in meta or meta.get('late_fraction') is None:
                print(f'{name:26} {meta.get("error", "no engaged sample")}')
                continue
            samples = meta['engaged_samples'] + meta['overruns']
            cpu = ', '.join(
                f'{k} {v:.1f}' for k, v in sorted(meta.get('cpu_s', {}).items()) if v is not None
            )
            loop = meta.get('loop_cpu_fraction')
            path = (
                f'{meta["loop_path_p50_us"]}/{meta["loop_path_p99_us"]}'
                if 'loop_path_p50_us' in meta
                else '—'
            )
            me = meta.get('Me')
            ratio = '—' if me is None else f'{me / lockstep[rate]:.2f}'
            like = '—' if me is None else f'{me / sensed[rate]:.2f}'
            if me is not None and loop is not None:
                rows.setdefault(name, []).append(
                    {
                        'late': meta['late_fraction'],
                        'p50_ms': meta['latency_p50_s'] * 1e3,
                        'p99_ms': meta['latency_p99_s'] * 1e3,
                        'loop_cpu': loop,
                        'Me/lockstep': me / lockstep[rate],
                        'Me/sensed': me / sensed[rate],
                        'funnel': meta.get('funnel') or math.nan,
                    }
                )
            print(
                f'{name:26} {meta["late_fraction"]:7.2%} {_ms(meta["latency_p50_s"]):>7} '
                f'{_ms(meta["latency_p99_s"]):>7} {_ms(meta["latency_max_s"]):>7} '
                f'{meta["overruns"] / samples:7.2%} '
                f'{"—" if loop is None else f"{loop:.2f}":>8} {path:>15} {ratio:>11} {like:>9} '
                f'{_ratio(meta.get("funnel")):>6} '
                f'{_ms(meta.get("plant_jitter_max_s")):>13}  {cpu}'
            )
    print('late: commands not applied by the next sample; latency: command stamp to the valve')
    print("switching to it, exact from the board's reports (the simulated plant: to the first")
    print('period applying it, whole periods); missed: actuator samples not published (overruns')
    print("and superseded); loop cpu: the loop processes' share of a core over the engaged run;")
    print("path: the direct loop's frame in -> command out; Me/lockstep: against the offline run")
    print('of the same scenario; Me/sensed: against it with the encoder quantised as the board')
    print("counts it (the like-for-like reference: what timing alone cost); jitter: the plant's")
    print('tick lateness (last diagnostics window); funnel: max |e1|/rho of the proposed')
    print('controller (under 1: the funnel held).')
    if rows:
        _medians(rows)
    return 0


if __name__ == '__main__':
    sys.exit(main())
