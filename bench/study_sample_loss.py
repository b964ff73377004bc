# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""How much sample loss the proposed controller's funnel survives, offline
(docs/notes/2026-realtime-notebook.md).

The offline cores (:func:`ehs_workbench.setup_loop.build_loop`) in the loop of
:func:`ehs_workbench.offline.run_offline`, with what a real-time run does when the actuator's
process stalls: in a stall of ``N`` periods (a gap of ``N·T`` between two answered samples)
the ``N − 1`` samples inside it are superseded (no sensors
published: the estimator and the controller take one step over the gap, with ``dt`` the
stamp difference; the planner advances one period at a time over it; the valve holds the
last command), as ``ehs_hardware.actuator`` and the loop nodes do. Commands take
effect ``--latency`` after their sample (the board writes its DAC on arrival). Printed:

- **one stall** of ``N`` periods starting at each instant of a grid (``--every``): the
  largest max |ε1|/ρ over the grid, its instant, and the median;
- **clusters** (``--clusters 3x4``): ``M`` gaps of ``N`` periods back to back (what this
  machine's real-time runs show: answered samples 3-4 ms apart for 10-15 ms), on the same
  grid: the worst, the median, and at how many starts the error left the funnel;
- **kicks** (``--kicks``): the plant's velocity kicked by ``δ`` at each start of the grid,
  no sample lost: how far out of the funnel's middle the loop recovers from;
- **missing samples**: each sample superseded with probability ``p`` (seeded), the max
  |ε1|/ρ of each seed;
- **a replay** (``--replay BAG …``, instead of the above): a real-time bag's own superseded
  samples (the engaged samples without an encoder reading in the bag), up to where the run
  left the funnel if it did (what followed is not the gaps' doing), against the run's own
  max |ε1|/ρ: with the fixed ``--latency``, and with each command's latency as the valve
  driver measured it (its switch reports on ``valve/applied``).

``--lambda-margin`` sets the controller's saturation margin (docs/spec.md §4) and
``--estimator-sees-all`` gives the estimator every sample's sensors (a superseded one's
too) while the planner and the controller answer only the others: the two changes
docs/notes/2026-realtime-notebook.md weighs.

|ε1| is measured at every sample (the superseded ones too: the plant moves on), against the
paper's funnel ρ(t), for the shortened scenarios of ``test/test_realtime.py`` (3 s, case 1's
step at 0.25 s) or the full ones (``--full``). ROS-free::

    .venv/bin/python bench/study_sample_loss.py [--case case2] [--stalls 2,4,8,16]
        [--clusters 3x4] [--missing 0.01,0.05,0.1] [--full]
    .venv/bin/python bench/study_sample_loss.py --replay BAG [BAG ...]
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from ehs_controller.variants import VARIANTS
from ehs_hardware.board.calibration import load_calibration
from ehs_runtime import contract, wire
from ehs_runtime.model import x3_from_pressures
from ehs_runtime.timebase import sample_time
from ehs_workbench.bag.reader import bag_mcap_file
from ehs_workbench.bag.run import load_run
from ehs_workbench.latency import CommandPath, LatencyParams
from ehs_workbench.scenario import Scenario, load_scenario, write_shortened
from ehs_workbench.setup_loop import build_loop
from ehs_workbench.timing import note_applied


def measured_latencies(bag: Path, period_ns: int) -> dict[int, float]:
    """Sample index after the engagement → the latency [s] of its command, from the
    driver's switch reports on ``valve/applied`` (:mod:`ehs_workbench.timing`)."""
    from rosbags.rosbag2 import Reader

    applied_topic = contract.resolve(contract.TOPIC_VALVE_APPLIED)
    reference_topic = contract.resolve(contract.TOPIC_REFERENCE_RAW)
    applied: dict[int, float] = {}
    effect: dict[int, int] = {}
    first_reference: int | None = None
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic in (applied_topic, reference_topic)]
        for conn, _t, raw in reader.messages(connections=conns):
            if conn.topic == reference_topic:
                t_ref = wire.read_trajectory_point(raw)[0]
                if first_reference is None or t_ref < first_reference:
                    first_reference = t_ref
                continue
            t, _names, _position, _velocity, effort = wire.read_joint_state(raw)
            note_applied(applied, effect, t, effort, period_ns)
    if first_reference is None:
        return {}
    return {
        (stamp - first_reference) // period_ns: (at - stamp) / 1e9
        for stamp, at in effect.items()
        if stamp >= first_reference
    }


def max_funnel_ratio(
    scenario: Scenario,
    superseded: Callable[[int], bool],
    latency: float,
    estimator_sees_all: bool = False,
    kick: tuple[int, float] | None = None,
    latencies: dict[int, float] | None = None,
) -> float:
    """Max |ε1|/ρ of the proposed controller when ``superseded(k)`` samples are skipped.

    With ``estimator_sees_all`` the estimator takes one step on every sample (a superseded
    one's sensors too, as if the actuator had published them) while the planner and the
    controller still answer only the others. ``kick = (k, δ)`` adds ``δ`` [rad/s] to the
    plant's velocity just before sample ``k`` (no sample is skipped for it). ``latencies``:
    per-sample command latencies [s] instead of ``latency`` (see :func:`measured_latencies`).
    """
    parts = build_loop(scenario, 'proposed')
    plant, estimator, planner, ctrl = parts.plant, parts.estimator, parts.planner, parts.controller
    variant = VARIANTS['proposed']
    rho = parts.paper_rho
    dt = scenario.period
    path = CommandPath(LatencyParams(fixed=latency, dac_update='immediate'), dt)
    measured = {} if latencies is None else latencies
    u_applied = 0.0
    last: int | None = None  # the last sample the controller answered
    last_estimated: int | None = None
    worst = 0.0
    for k in range(scenario.samples):
        if kick is not None and k == kick[0]:
            x1, x2, x3 = plant.x
            plant.x = (x1, x2 + kick[1], x3)
        t = sample_time(k, scenario.period_ns)
        y = plant.measure()
        ref = parts.reference.at(t)
        plan = planner.step(ref.position, ref.velocity, dt)  # one period at a time, always
        xd, xd_dot, _ = variant.tracked(ref, plan)
        ratio = abs(y.theta - xd) / rho(t)
        if not math.isfinite(ratio):
            return math.inf
        worst = max(worst, ratio)
        skipped = last is not None and superseded(k)
        if skipped and not estimator_sees_all:
            u_applied = path.advance(plant, k)
            continue
        x3m = x3_from_pressures(y.p_a, y.p_b, parts.nominal)
        if last_estimated is None:
            est = estimator.reset(y.theta, x3m)
        else:
            est = estimator.step(y.theta, x3m, u_applied, (k - last_estimated) * dt)
        last_estimated = k
        if skipped:
            u_applied = path.advance(plant, k)
            continue
        h = dt if last is None else (k - last) * dt
        u = ctrl.step(
            t,
            xd,
            xd_dot,
            y.theta,
            est.x2_hat,
            variant.x3(x3m, est.x3_hat),
            est.d1_hat,
            est.d2_hat,
            h,
        )
        last = k
        path.submit(k, u, measured.get(k))
        u_applied = path.advance(plant, k)
    return worst


def replay(
    bag: Path,
    latency: float,
    prepare: Callable[[Scenario], Scenario],
    estimator_sees_all: bool,
) -> None:
    """Replay a real-time bag's superseded samples offline (see ``--replay``)."""
    run = load_run(bag)
    T = run.scenario.period
    answered_k = np.rint(run.signals['t'] / T).astype(int)
    answered = np.zeros(run.scenario.samples, dtype=bool)
    answered[answered_k[answered_k < run.scenario.samples]] = True
    own = np.abs(run.signals['x1'] - run.signals['x1d']) / run.signals['rho_paper']
    outside = np.flatnonzero(own > 1.0)
    left = ''
    if outside.size:  # what happened after it left the funnel is not the gaps' doing
        exit_k = int(answered_k[outside[0]])
        answered[exit_k:] = True
        answered_k = answered_k[answered_k < exit_k]
        left = f', left the funnel at {exit_k * T:.3f} s (the gaps before it replayed)'
    gaps = np.diff(answered_k)
    scenario = prepare(replace(run.scenario, latency=None))
    ratio = max_funnel_ratio(
        scenario, lambda k: not answered[k], latency, estimator_sees_all=estimator_sees_all
    )
    measured = measured_latencies(bag_mcap_file(bag).parent, run.scenario.period_ns)
    with_measured = max_funnel_ratio(
        scenario,
        lambda k: not answered[k],
        latency,
        estimator_sees_all=estimator_sees_all,
        latencies=measured,
    )
    print(
        f'{bag.name}: {run.scenario.name}, {int((~answered).sum())} samples superseded, '
        f'longest gap {int(gaps.max()) if gaps.size else 0} periods, '
        f'{int((gaps >= 3).sum())} gaps of 3+ periods; the run: max |e1|/rho '
        f'{np.nanmax(own):.3g}{left}; replayed: {ratio:.3g}, with the measured latencies '
        f'({len(measured)} commands): {with_measured:.3g}'
    )


def _on_board(scenario: Scenario) -> Scenario:
    """``scenario`` with the sensors and valve range of the emulated board (board.yaml)."""
    cal = load_calibration()
    plant = replace(
        scenario.plant,
        encoder_resolution=abs(cal.encoder.resolution),
        valve_limit=min(-cal.valve.volt_min, cal.valve.volt_max),
    )
    return replace(scenario, plant=plant)


def _with_margin(scenario: Scenario, lambda_margin: float | None) -> Scenario:
    if lambda_margin is None:
        return scenario
    return replace(scenario, controller={**scenario.controller, 'lambda_margin': lambda_margin})


def _cluster(k0: int, gaps: int, periods: int) -> set[int]:
    """The superseded samples of ``gaps`` gaps of ``periods`` periods from sample ``k0``."""
    out: set[int] = set()
    for g in range(gaps):
        start = k0 + g * periods
        out.update(range(start + 1, start + periods))
    return out


def _print_over_starts(what: str, ratios: list[float]) -> None:
    """One line: the worst and median max |ε1|/ρ over the starts, and how many left."""
    out = np.array(ratios)
    print(
        f'  {what}: worst {out.max():8.3g}, median {float(np.median(out)):.3f}, '
        f'outside the funnel at {int((out > 1).sum())} of {out.size} starts'
    )


def _floats(text: str) -> list[float]:
    return [float(v) for v in text.split(',') if v]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--case', action='append', help='case1, case2 (default both)')
    parser.add_argument('--stalls', default='2,4,6,8,12,16', help='stall lengths [periods]')
    parser.add_argument(
        '--clusters', default='3x4', help='clusters, MxN: M gaps of N periods (comma-separated)'
    )
    parser.add_argument('--every', type=float, default=0.05, help='grid of stall starts [s]')
    parser.add_argument(
        '--kicks', default='0.5,1,1.5', help='velocity kicks [rad/s] (comma-separated)'
    )
    parser.add_argument('--missing', default='0.01,0.02,0.05,0.1', help='probabilities')
    parser.add_argument('--seeds', type=int, default=3, help='seeds per probability')
    parser.add_argument('--latency', type=float, default=7.0e-4, help='command latency [s]')
    parser.add_argument('--duration', type=float, default=3.0, help='shortened run [s]')
    parser.add_argument('--full', action='store_true', help="the scenarios' own length")
    parser.add_argument(
        '--board',
        action='store_true',
        help="the emulated board's encoder quantum and its ±10 V valve (ehs_plant board.yaml)",
    )
    parser.add_argument('--lambda-margin', type=float, help="the controller's lambda_margin")
    parser.add_argument(
        '--estimator-sees-all',
        action='store_true',
        help="the estimator steps on the superseded samples' sensors too",
    )
    parser.add_argument(
        '--replay',
        nargs='+',
        type=Path,
        metavar='BAG',
        help="replay these real-time bags' superseded samples instead (see above)",
    )
    args = parser.parse_args(argv)
    sees_all = args.estimator_sees_all

    def prepare(scenario: Scenario) -> Scenario:
        scenario = _with_margin(scenario, args.lambda_margin)
        return _on_board(scenario) if args.board else scenario

    print(
        f'lambda_margin {"as configured" if args.lambda_margin is None else args.lambda_margin}, '
        f'estimator on {"every sample" if sees_all else "the answered samples"}, '
        f'{"the emulated board" if args.board else "ideal"} sensors and valve'
    )
    if args.replay:
        for bag in args.replay:
            replay(bag, args.latency, prepare, sees_all)
        return 0

    def ratio_of(scenario: Scenario, superseded: Callable[[int], bool]) -> float:
        return max_funnel_ratio(scenario, superseded, args.latency, sees_all)

    with tempfile.TemporaryDirectory() as tmp:
        for case in args.case or ['case1', 'case2']:
            if args.full:
                scenario = load_scenario(case)
            else:
                scenario = load_scenario(write_shortened(case, args.duration, Path(tmp)))
            scenario = prepare(scenario)
            T = scenario.period
            base = ratio_of(scenario, lambda _k: False)
            print(
                f'{scenario.name}: {scenario.duration:g} s, latency {args.latency * 1e3:g} ms, '
                f'no loss: max |e1|/rho {base:.3f}'
            )
            starts = np.arange(args.every, scenario.duration - 0.05, args.every)
            for n in (int(v) for v in _floats(args.stalls)):
                ratios = []
                for start in starts:
                    k0 = round(start / T)
                    ratio = ratio_of(scenario, lambda k, k0=k0, n=n: k0 <= k < k0 + n - 1)
                    ratios.append((ratio, float(start)))
                worst, at = max(ratios)
                median = float(np.median([r for r, _ in ratios]))
                print(
                    f'  one stall of {n:2d} periods: worst {worst:8.3g} (starting at {at:.2f} s),'
                    f' median {median:.3f} over {len(ratios)} starts'
                )
            for spec in (c for c in args.clusters.split(',') if c):
                m, n = (int(v) for v in spec.split('x'))
                found = []
                for start in starts:
                    lost = _cluster(round(start / T), m, n)
                    found.append(ratio_of(scenario, lambda k, lost=lost: k in lost))
                _print_over_starts(f'{m} gaps of {n} periods', found)
            for delta in _floats(args.kicks):
                kicked = [
                    max_funnel_ratio(
                        scenario, lambda _k: False, args.latency, sees_all, (round(s / T), delta)
                    )
                    for s in starts
                ]
                _print_over_starts(f'a velocity kick of {delta:g} rad/s', kicked)
            for p in _floats(args.missing):
                per_seed = []
                for seed in range(args.seeds):
                    lost_p = np.random.default_rng(seed).random(scenario.samples) < p
                    per_seed.append(ratio_of(scenario, lambda k, lost_p=lost_p: bool(lost_p[k])))
                shown = ', '.join(f'{r:.3g}' for r in per_seed)
                print(f'  {p:5.1%} of the samples missing: {shown} (seeds 0-{args.seeds - 1})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
