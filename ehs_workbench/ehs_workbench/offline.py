# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Single-process closed loop: plant + estimator + planner + controller at T, no ROS.

The loop runs the very cores the nodes run, in the order of the node graph's lockstep
sequence (docs/interfaces.md), so its trajectory is the reference the node graph is
compared with sample by sample.

Console script ``ehs_offline``::

    ehs_offline --scenario all --controller all --json results/offline.json
    ehs_offline --scenario case2 --model rig_model.yaml --overrides tuned/gains.yaml

A run that diverges (:func:`ehs_workbench.metrics.run_outcome`) is reported as such: its rows
say ``diverged at t = … s`` instead of metrics, its JSON result has ``outcome: diverged`` and
``diverged_at`` (its metrics null), and the command exits :data:`EXIT_DIVERGED` (6).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ehs_controller.variants import VARIANTS
from ehs_runtime.errors import EhsError
from ehs_runtime.model import x3_from_pressures
from ehs_runtime.timebase import sample_time
from ehs_runtime.version import add_no_progress_argument, add_version_argument, pipe_safe
from ehs_workbench.latency import CommandPath
from ehs_workbench.metrics import (
    RunOutcome,
    is_diverged,
    run_outcome,
    tracking_metrics,
    with_outcome,
)
from ehs_workbench.report import diverged_text, format_study, study_meta
from ehs_workbench.scenario import (
    BUILTIN_SCENARIOS,
    Scenario,
    add_model_argument,
    add_overrides_argument,
    load_scenario,
    scenarios_dir,
    shipped_scenarios,
    with_model,
    with_overrides,
)
from ehs_workbench.setup_loop import LoopParts, build_loop

__all__ = [
    'EXIT_DIVERGED',
    'EXIT_HELP',
    'RUN_FIELDS',
    'RunRecord',
    'diverged_runs',
    'expand_choices',
    'main',
    'run_offline',
    'run_study',
]

#: Exit code of ``ehs_offline``, ``ehs_launch``, ``ehs_analyze`` and ``ehs_study`` when a run
#: diverged (its tables and JSON say when).
EXIT_DIVERGED = 6

#: The exit codes of ``ehs_offline`` (its ``--help`` epilog).
EXIT_HELP = (
    'exit status: 0 every run completed; 2 bad input (a scenario file, an option); '
    f'{EXIT_DIVERGED} a run diverged (a state or the command non-finite, or |x1 - x1d| beyond '
    '0.5 rad more than the reference travel and the initial error explain): its rows say '
    '"diverged at t = ... s" and its JSON result has outcome: diverged and diverged_at '
    '(docs/reliability.md)'
)

#: The per-sample signals a run records, all at t_k (u and u_applied: from t_k on).
RUN_FIELDS = (
    't',
    'x1',
    'x2',
    'x3',
    'd1',
    'd2',
    'r',
    'r_dot',
    'x1d',
    'x1d_dot',
    'x1d_ddot',
    'x3_meas',
    'x2_hat',
    'd1_hat',
    'x3_hat',
    'd2_hat',
    'u',
    'u_applied',
    'rho_paper',
)


@dataclass
class RunRecord:
    """One run: per-sample arrays (see :data:`RUN_FIELDS`), metrics and counters.

    ``controller_diagnostics`` is the controller's final
    :class:`~ehs_controller.controller.ControllerDiagnostics` (funnel restarts, output clamps,
    …); it is not part of :meth:`result`. ``outcome``: the run's
    :func:`~ehs_workbench.metrics.run_outcome` (``ok``, ``left_funnel`` or ``diverged``).
    """

    scenario: str
    controller: str
    signals: dict[str, np.ndarray]
    metrics: dict[str, float]
    counters: dict[str, int]
    wall_s: float
    controller_diagnostics: Any = None
    outcome: RunOutcome | None = None

    def result(self) -> dict[str, Any]:
        """The JSON form of this run (the offline study's schema): metrics, counters,
        ``wall_s``, ``outcome`` and ``diverged_at`` (a diverged run's metrics are None)."""
        result = {**self.metrics, **self.counters, 'wall_s': self.wall_s}
        return result if self.outcome is None else with_outcome(result, self.outcome)


def run_offline(scenario: Scenario, controller: str, parts: LoopParts | None = None) -> RunRecord:
    """Run ``scenario`` with ``controller`` ('proposed', 'deso_bc', 'seso_bc').

    ``parts``: cores already built by :func:`~ehs_workbench.setup_loop.build_loop` (e.g.
    wrapped for timing by ``bench/bench_offline.py``); default: built here. A plant whose
    state became non-finite (the estimator refuses it) ends the run at that sample: the rows
    from it on are NaN but their time, and the record's outcome is ``diverged``.
    """
    if parts is None:
        parts = build_loop(scenario, controller)
    plant, estimator, planner = parts.plant, parts.estimator, parts.planner
    ctrl, reference = parts.controller, parts.reference
    nominal = parts.nominal
    variant = VARIANTS[controller]
    tracked, x3_of = variant.tracked, variant.x3
    rho_paper = parts.paper_rho
    period = scenario.period_ns
    dt = scenario.period
    n = scenario.samples
    rows = np.empty((n, len(RUN_FIELDS)))
    u_applied = 0.0
    # Real-time conditions (scenario key latency:); None keeps the loop exactly as it was.
    path = None if scenario.latency is None else CommandPath(scenario.latency, dt)
    wall0 = time.perf_counter()
    try:
        for k in range(n):
            t = sample_time(k, period)
            y = plant.measure()
            x3m = x3_from_pressures(y.p_a, y.p_b, nominal)
            if k == 0:
                est = estimator.reset(y.theta, x3m)
            else:
                est = estimator.step(y.theta, x3m, u_applied, dt)
            ref = reference.at(t)
            plan = planner.step(ref.position, ref.velocity, dt)
            xd, xd_dot, xd_ddot = tracked(ref, plan)
            x3_used = x3_of(x3m, est.x3_hat)
            u = ctrl.step(t, xd, xd_dot, y.theta, est.x2_hat, x3_used, est.d1_hat, est.d2_hat, dt)
            truth = plant.truth()
            if path is None:
                u_applied = plant.step(u, dt)
            else:
                path.submit(k, u)
                u_applied = path.advance(plant, k)
            rows[k] = (
                t,
                y.theta,
                truth.x2,
                truth.x3,
                truth.d1,
                truth.d2,
                ref.position,
                ref.velocity,
                xd,
                xd_dot,
                xd_ddot,
                x3m,
                est.x2_hat,
                est.d1_hat,
                est.x3_hat,
                est.d2_hat,
                u,
                u_applied,
                rho_paper(t),
            )
    except ValueError:  # a core refused a non-finite input
        if not _blank_diverged(plant, rows, k, period):
            raise
    wall = time.perf_counter() - wall0
    return _record(scenario, controller, parts, rows, wall)


def _blank_diverged(plant: Any, rows: np.ndarray, k: int, period_ns: int) -> bool:
    """When the plant's state is non-finite (it diverged before sample ``k``): ``rows`` from
    ``k`` on become NaN but their time, and True; else False (the error is a real one)."""
    y, truth = plant.measure(), plant.truth()
    if all(math.isfinite(v) for v in (y.theta, y.p_a, y.p_b, truth.x2, truth.x3)):
        return False
    rows[k:] = np.nan
    rows[k:, 0] = [sample_time(j, period_ns) for j in range(k, len(rows))]
    return True


def _record(
    scenario: Scenario, controller: str, parts: LoopParts, rows: np.ndarray, wall: float
) -> RunRecord:
    """The :class:`RunRecord` of a finished run: its rows (one per sample, in the order of
    :data:`RUN_FIELDS`) as signals, the metrics on them and the cores' counters."""
    ctrl, plant = parts.controller, parts.plant
    signals = {name: rows[:, i].copy() for i, name in enumerate(RUN_FIELDS)}
    metrics = tracking_metrics(
        signals['t'],
        signals['x1'],
        signals['x1d'],
        signals['r'],
        signals['u'],
        signals['rho_paper'],
        scenario.windows,
    )
    counters = {
        'funnel_violations': int(getattr(ctrl, 'funnel_violations', 0)),
        'plant_sqrt_clamps': int(plant.clamp_count),
        'valve_saturations': int(plant.saturation_count),
        'samples': scenario.samples,
    }
    outcome = run_outcome(signals, controller, counters['funnel_violations'])
    return RunRecord(
        scenario.name, controller, signals, metrics, counters, wall, ctrl.diagnostics(), outcome
    )


def run_study(
    scenarios: Sequence[Scenario], controllers: Sequence[str], progress: bool = True
) -> tuple[dict[str, dict[str, RunRecord]], dict[str, Any]]:
    """Run every scenario × controller; returns the records and the JSON document."""
    records: dict[str, dict[str, RunRecord]] = {}
    doc: dict[str, Any] = {}
    for scenario in scenarios:
        records[scenario.name] = {}
        doc[scenario.name] = {}
        for controller in controllers:
            if progress:
                print(
                    f'[ehs_offline] {scenario.name} / {controller} …', file=sys.stderr, flush=True
                )
            record = run_offline(scenario, controller)
            records[scenario.name][controller] = record
            doc[scenario.name][controller] = record.result()
    doc['meta'] = study_meta(scenarios, source='offline')
    return records, doc


def diverged_runs(doc: dict[str, Any]) -> list[tuple[str, str, float | None]]:
    """(scenario, controller, diverged_at) of every diverged run of a study document."""
    return [
        (scenario, controller, result.get('diverged_at'))
        for scenario, runs in doc.items()
        if scenario != 'meta' and isinstance(runs, dict)
        for controller, result in runs.items()
        if isinstance(result, dict) and is_diverged(result)
    ]


def expand_choices(values: Sequence[str] | None, everything: Sequence[str]) -> list[str]:
    """The repeated ``--scenario`` / ``--controller`` values in order, ``all`` expanded and
    duplicates dropped (no value: ``all``)."""
    out: list[str] = []
    for value in values or ['all']:
        for item in everything if value == 'all' else [value]:
            if item not in out:
                out.append(item)
    return out


def _json_default(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    raise TypeError(f'not JSON serialisable: {value!r}')


def write_json(doc: dict[str, Any], path: str | Path) -> None:
    """Write a study document (non-finite numbers become null)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(doc, indent=2, sort_keys=False, default=_json_default)
    path.write_text(text + '\n', encoding='utf-8')


def _list_scenarios() -> int:
    """Print the shipped scenarios: name, duration and description, and where they are."""
    print(f'shipped scenarios (in {scenarios_dir()}; "all" = {", ".join(BUILTIN_SCENARIOS)}):')
    for name in shipped_scenarios():
        try:
            scenario = load_scenario(name)
        except EhsError as exc:
            print(f'  {name:<22} (invalid: {exc})')
            continue
        print(f'  {name:<22} {scenario.duration:5.1f} s  {scenario.description}')
    return 0


@pipe_safe
def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='ehs_offline',
        description='Run the closed loop (plant + estimator + planner + controller) in one '
        'process and print the paper metrics beside the paper tables.',
        epilog=EXIT_HELP,
    )
    add_version_argument(parser, 'ehs_workbench')
    parser.add_argument(
        '--scenario',
        action='append',
        help=f'a shipped scenario (see --list), a scenario YAML path, or all (= '
        f'{", ".join(BUILTIN_SCENARIOS)}; repeatable; default all)',
    )
    parser.add_argument('--list', action='store_true', help='list the shipped scenarios and exit')
    parser.add_argument(
        '--controller',
        action='append',
        help=f'{", ".join(VARIANTS)} or all (repeatable; default all)',
    )
    parser.add_argument('--json', metavar='PATH', help='write the results as JSON')
    add_model_argument(parser)
    add_overrides_argument(parser)
    add_no_progress_argument(parser)
    args = parser.parse_args(argv)
    if args.list:
        return _list_scenarios()
    try:
        names = expand_choices(args.scenario, BUILTIN_SCENARIOS)
        controllers = expand_choices(args.controller, tuple(VARIANTS))
        for c in controllers:
            if c not in VARIANTS:
                parser.error(f'unknown controller {c!r}: choose from {", ".join(VARIANTS)}, all')
        scenarios = [
            with_overrides(with_model(load_scenario(name), args.model), args.overrides)
            for name in names
        ]
        _records, doc = run_study(scenarios, controllers, progress=not args.no_progress)
    except EhsError as exc:
        print(f'ehs_offline: error: {exc}', file=sys.stderr)
        return 2
    print(format_study(doc))
    if args.json:
        write_json(doc, args.json)
        print(f'[ehs_offline] wrote {args.json}', file=sys.stderr)
    diverged = diverged_runs(doc)
    for scenario, controller, at in diverged:
        print(f'[ehs_offline] {scenario} / {controller} {diverged_text(at)}', file=sys.stderr)
    return EXIT_DIVERGED if diverged else 0


if __name__ == '__main__':
    sys.exit(main())
