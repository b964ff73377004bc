# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Identification on the shipped ``identify`` experiment: errors, interval coverage and time.

For each of ``--seeds`` noise seeds, the shipped experiment on the example deviated rig
(scenario ``identify_deviated``: J +25 %, B +11 %, Af +20 %, βe −40 %, kt +8.6 %, Ct ×2, a
0.15 V null offset; encoder quantum 1.5e-4 rad and pressure noise σ = 2e4 Pa per chamber) runs
offline, is written as the bag the node graph records, and ``identify`` fits it. Prints each
parameter's error (median, worst and mean over the seeds), how often its 95 % interval covered
the truth, and the fit's wall time with the machine's offline speed beside it
(``bench/bench_offline.py``). A seed changes the pressure noise only: the trajectory, and so
the encoder's quantisation error, is nearly the same in every seed (its share of an error is
common to all seeds, see docs/identification.md §6); ``--vary-start`` starts the experiment a
little later in each seed, so each has its own trajectory and quantisation error::

    .venv/bin/python bench/bench_identify.py [--seeds 20] [--vary-start] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from ehs_runtime.config import load_model
from ehs_workbench.bag.offline import write_offline_bag
from ehs_workbench.identify.run import identify
from ehs_workbench.offline import run_offline
from ehs_workbench.scenario import load_scenario

#: The example deviated rig of the shipped scenario (absolute values): what to find.
SCENARIO = 'identify_deviated'


def offline_speed() -> float:
    """Simulated seconds per wall second of case 1 with the proposed controller."""
    scenario = load_scenario('case1')
    began = time.perf_counter()
    run_offline(scenario, 'proposed')
    return scenario.duration / (time.perf_counter() - began)


def _shifted(reference: dict, shift: float) -> dict:
    """The experiment's terms started ``shift`` seconds later."""
    terms = [{**t, 'start': t.get('start', 0.0) + shift} for t in reference['terms']]
    return {**reference, 'terms': terms}


def one_seed(seed: int, folder: Path, vary_start: bool) -> dict:
    base = load_scenario(SCENARIO)
    scenario = replace(base, plant=replace(base.plant, seed=seed))
    if vary_start:  # another trajectory, so another quantisation error, in every seed
        scenario = replace(scenario, reference=_shifted(base.reference, 0.0137 * seed))
    truths = dict(base.true_model)
    record = run_offline(scenario, 'proposed')
    bag = folder / f'identify_seed{seed}'
    write_offline_bag(record, scenario, bag)
    began = time.perf_counter()
    ident = identify([bag], load_model())
    wall = time.perf_counter() - began
    row = {'seed': seed, 'wall_s': wall, 'parameters': {}}
    for name, truth in truths.items():
        iv = ident.intervals[name]
        err = iv.value - truth if name == 'valve_null_offset' else iv.value / truth - 1.0
        row['parameters'][name] = {
            'error': err,
            'covered': iv.low <= truth <= iv.high,
            'identifiable': iv.identifiable,
        }
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seeds', type=int, default=20)
    parser.add_argument('--json', metavar='FILE')
    parser.add_argument(
        '--vary-start',
        action='store_true',
        help='start the excitation 13.7 ms later per seed: independent quantisation errors',
    )
    args = parser.parse_args()
    speed = offline_speed()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(args.seeds):
            rows.append(one_seed(seed, Path(tmp), args.vary_start))
            print(f'seed {seed}: {rows[-1]["wall_s"]:.1f} s', file=sys.stderr, flush=True)
    print(f'offline bench: {speed:.1f} simulated s per wall s (case 1, proposed)')
    walls = [r['wall_s'] for r in rows]
    print(f'identify wall time: median {statistics.median(walls):.1f} s, max {max(walls):.1f} s')
    print(f'{"parameter":<18} {"median |err|":>12} {"max |err|":>10} {"mean err":>10} covered')
    print('(errors relative, the null offset in V)')
    for name in rows[0]['parameters']:
        signed = [r['parameters'][name]['error'] for r in rows]
        errs = [abs(e) for e in signed]
        cover = sum(r['parameters'][name]['covered'] for r in rows)
        print(
            f'{name:<18} {statistics.median(errs):>12.3g} {max(errs):>10.3g} '
            f'{statistics.mean(signed):>10.3g} {cover}/{len(rows)}'
        )
    if args.json:
        Path(args.json).write_text(json.dumps({'speed': speed, 'rows': rows}, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
