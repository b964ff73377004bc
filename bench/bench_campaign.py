# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Throughput of ``ehs_campaign`` against bare offline runs, in simulated seconds per wall
second.

One campaign (case 2, ``--duration`` s simulated, J, B, βe, kt, Af ±20 %, ``--draws`` Latin
hypercube draws × the three controllers) is run three ways on each engine (``--engines``:
``scalar``, ``batch``), and the same runs once bare:

- bare: :func:`ehs_workbench.offline.run_offline` on each (draw, controller), one after the
  other in this process (no pool, no files);
- the campaign on 1 and on 2 local worker processes (``ehs_campaign run --workers N``, in
  this process, from the start of the command to the merged Parquet file: pool start-up,
  row writing and all);
- the campaign on a local Dask cluster (``distributed.LocalCluster``: 2 worker processes, 1
  thread each, on 127.0.0.1) through ``--scheduler``; the cluster is started beforehand (it
  stands for a cluster that already runs).

Overhead = 1 − (scalar campaign on 1 worker)/(bare); speed-up = (2 workers)/(1 worker); the
batch engine's rows against the scalar ones give its gain through the whole campaign machinery.
The campaign issue's goals: overhead ≤ 5 %, speed-up ≥ 1.8. Both need an otherwise idle machine
with two cores: on a shared machine, quote ``bench/bench_offline.py`` beside these figures.

Usage::

    .venv/bin/python bench/bench_campaign.py [--draws 8] [--duration 10]
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import yaml

from ehs_runtime.config import config_dir, load_yaml
from ehs_workbench.campaign.cli import main as campaign_main
from ehs_workbench.campaign.sampling import apply_draw, draws, noise_seed
from ehs_workbench.campaign.spec import load_campaign
from ehs_workbench.campaign.store import read_rows
from ehs_workbench.offline import run_offline


def write_campaign(folder: Path, draws_n: int, duration: float) -> Path:
    case2 = load_yaml(config_dir('ehs_workbench') / 'scenarios' / 'case2.yaml')
    case2['scenario'].update(name='case2_bench', duration=duration)
    case2['scenario']['metrics'] = {'windows': [[min(1.0, duration / 2), duration]]}
    (folder / 'case2_bench.yaml').write_text(yaml.safe_dump(case2))
    factors = {
        name: {'dist': 'uniform', 'percent': 20} for name in ('J', 'B', 'beta_e', 'kt', 'Af')
    }
    doc = {
        'campaign': {
            'name': 'bench',
            'scenario': 'case2_bench.yaml',
            'controllers': ['proposed', 'deso_bc', 'seso_bc'],
            'sampling': {'method': 'lhs', 'samples': draws_n, 'seed': 1},
            'factors': factors,
        }
    }
    path = folder / 'bench.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


def bare(path: Path) -> tuple[float, float]:
    """(simulated s, wall s) of every run, one after the other, no campaign machinery."""
    campaign = load_campaign(path)
    sim = wall = 0.0
    for d in draws(campaign):
        scenario = apply_draw(
            campaign.scenario, dict(d.values), noise_seed(campaign.seed, d.index)
        )
        for c in campaign.controllers:
            t0 = time.perf_counter()
            run_offline(scenario, c)
            wall += time.perf_counter() - t0
            sim += scenario.duration
    return sim, wall


def campaign(path: Path, out: Path, extra: list[str]) -> tuple[float, float, float]:
    """(simulated s, wall s, summed in-run wall s) of one ``ehs_campaign run``."""
    t0 = time.perf_counter()
    code = campaign_main(['run', str(path), '--out', str(out), '--no-progress', *extra])
    wall = time.perf_counter() - t0
    if code != 0:
        raise SystemExit(f'ehs_campaign run failed with {code}')
    rows = read_rows(out).to_pylist()
    return sum(r['sim_s'] for r in rows), wall, sum(r['wall_s'] for r in rows)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--draws', type=int, default=8, help='draws (x 3 controllers)')
    parser.add_argument('--duration', type=float, default=10.0, help='simulated s per run')
    parser.add_argument(
        '--engines', nargs='+', choices=('scalar', 'batch'), default=['scalar', 'batch']
    )
    args = parser.parse_args(argv)
    cores = len(os.sched_getaffinity(0))
    load = os.getloadavg()[0]
    print(
        f'ehs_campaign throughput, Python {platform.python_version()} on {platform.machine()}, '
        f'{cores} cores, load average {load:.1f} at start; {args.draws} draws x 3 controllers '
        f'of {args.duration:g} s (case 2, ±20 % on J, B, βe, kt, Af)'
    )
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        path = write_campaign(folder, args.draws, args.duration)
        results: list[tuple[str, int, float, float, float]] = []
        sim, wall = bare(path)
        results.append(('bare run_offline, sequential', 1, sim, wall, wall))
        for engine in args.engines:
            for n in (1, 2):
                out = folder / f'local{n}_{engine}'
                sim, wall, inrun = campaign(path, out, ['--workers', str(n), '--engine', engine])
                results.append((f'campaign {engine}, {n} local worker(s)', n, sim, wall, inrun))
        from distributed import LocalCluster

        with LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host='127.0.0.1',
            dashboard_address=None,
        ) as cluster:
            for engine in args.engines:
                sim, wall, inrun = campaign(
                    path,
                    folder / f'dask_{engine}',
                    ['--scheduler', cluster.scheduler_address, '--engine', engine],
                )
                results.append((f'campaign {engine}, Dask (2 workers)', 2, sim, wall, inrun))
    print(
        f'{"how":<42} {"sim [s]":>8} {"wall [s]":>9} {"sim s/wall s":>12} {"in runs [s]":>11} '
        f'{"busy":>5}'
    )
    for name, n, sim, wall, inrun in results:
        print(
            f'{name:<42} {sim:8.1f} {wall:9.2f} {sim / wall:12.2f} {inrun:11.2f} '
            f'{100 * inrun / (n * wall):4.0f}%'
        )
    print(
        "in runs: the runs' own wall time, summed (a run is slower when the cores are shared); "
        'busy: in runs / (workers x wall), the share of the time the workers were running'
    )
    rate = {name: sim / wall for name, _n, sim, wall, _ in results}
    names = [r[0] for r in results]
    overhead = 1.0 - rate[names[1]] / rate[names[0]]
    speedup = rate[names[2]] / rate[names[1]]
    dask_ratio = rate[names[3]] / rate[names[2]]
    print(
        f'overhead of the campaign on 1 worker over bare runs: {100 * overhead:.1f} % '
        f'(goal <= 5 %); 2 workers / 1 worker: {speedup:.2f}x (goal >= 1.8x); '
        f'Dask / 2 local workers: {dask_ratio:.2f}x'
    )


if __name__ == '__main__':
    main()
