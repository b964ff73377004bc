# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""``ehs_analyze``: the paper's tables and figures from recorded bags (not the live graph).

::

    ehs_analyze bags/ --json results/from_bags.json --plots results/figures

Each bag is read with rosbags (:func:`ehs_workbench.bag.run.load_run`); its scenario and
controller come from the bag's own ``custom_data``. The metrics are
:func:`ehs_workbench.metrics.tracking_metrics` on the samples aligned by header stamp, exactly
as the launcher computes them live and the offline simulator computes them from its arrays,
so the same run gives the same numbers all three ways. The tables are
:func:`ehs_workbench.report.format_study` (ours, the paper's, the ratio); ``--json`` writes the
offline study's schema (``{scenario: {controller: result}, "meta": …}``); ``--plots`` draws
:mod:`ehs_workbench.plots`. Several bags of the same scenario are overlaid in its figures; when
one scenario and controller appear twice, the table and JSON keep the last one named.

Each run's outcome is :func:`ehs_workbench.metrics.run_outcome` on the bag's position,
tracked reference and command (the plant's truth may be missing from a bag: a rig has none,
so a missing sample is not taken for a non-finite one): a diverged run says
``diverged at t = … s`` in the table, ``outcome: diverged`` and ``diverged_at`` in the JSON,
and is marked in the figures.

Exit status: 0 every bag read; 1 some bags could not be read (the others are reported);
2 no bag could be read; 6 (``EXIT_DIVERGED``) every bag read and a run diverged.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ehs_controller.variants import VARIANTS
from ehs_runtime.errors import EhsError
from ehs_runtime.version import add_no_progress_argument, add_version_argument, pipe_safe
from ehs_workbench.bag.errors import BagError, BagFormatError
from ehs_workbench.bag.reader import find_bags
from ehs_workbench.bag.run import BagRun, load_run
from ehs_workbench.metrics import run_outcome, tracking_metrics, with_outcome
from ehs_workbench.report import diverged_text, format_study, study_meta

__all__ = ['analyze', 'main', 'run_result', 'study_document']


def _log(message: str) -> None:
    print(f'[ehs_analyze] {message}', file=sys.stderr, flush=True)


#: The signals of a bag that every analysed sample has (the outcome is judged on them).
OUTCOME_SIGNALS = ('t', 'x1', 'x1d', 'r', 'u')


def run_result(run: BagRun) -> dict[str, Any]:
    """The metrics of one run in the offline study's schema (plus ``samples_missing``), with
    its ``outcome`` and ``diverged_at`` (a diverged run's metrics are None)."""
    s = run.signals
    result: dict[str, Any] = tracking_metrics(
        s['t'], s['x1'], s['x1d'], s['r'], s['u'], s['rho_paper'], run.scenario.windows
    )
    result.update(run.counters)
    result['samples'] = len(s['t'])
    result['samples_missing'] = run.samples_missing
    wall = run.custom_data.get('recorder_wall_s')
    result['wall_s'] = float(wall) if wall else None
    signals = {k: s[k] for k in OUTCOME_SIGNALS}
    violations = int(run.counters.get('funnel_violations', 0) or 0)
    ratio = result.get('funnel_max_ratio')
    if ratio is not None and ratio > 1.0:
        # The record left ρ(t) where the controller did not see it (a real-time sample it
        # did not answer): the run left its funnel however the controller counted.
        violations = max(violations, 1)
    return with_outcome(result, run_outcome(signals, run.controller, violations))


def study_document(runs: Sequence[BagRun]) -> dict[str, Any]:
    """``{scenario: {controller: result}, 'meta': …}`` in the paper's controller order."""
    order = {name: i for i, name in enumerate(VARIANTS)}
    doc: dict[str, Any] = {}
    bags: dict[str, dict[str, str]] = {}
    scenarios: dict[str, Any] = {}
    for run in runs:
        name = run.scenario.name
        scenarios.setdefault(name, run.scenario)
        if run.controller in doc.get(name, {}):
            _log(f'{name} / {run.controller} appears twice: the table keeps {run.path}')
        doc.setdefault(name, {})[run.controller] = run_result(run)
        bags.setdefault(name, {})[run.controller] = str(run.path)
    for name in doc:
        doc[name] = dict(sorted(doc[name].items(), key=lambda kv: order.get(kv[0], 99)))
    doc['meta'] = study_meta(
        list(scenarios.values()),
        source='bags',
        bags=bags,
        git_of_runs=sorted({r.custom_data.get('git', 'unknown') for r in runs}),
    )
    return doc


def analyze(
    paths: Sequence[str | Path],
    progress: bool = False,
    errors: list[str] | None = None,
) -> tuple[list[BagRun], dict]:
    """Read the bags named by ``paths`` (bags or folders of bags); runs and study document.

    A bag that cannot be read raises :class:`~ehs_workbench.bag.errors.BagFormatError`, or,
    when an ``errors`` list is given, is reported there and skipped.
    """
    runs = []
    for bag in find_bags(paths):
        if progress:
            _log(f'reading {bag}')
        try:
            runs.append(load_run(bag))
        except BagFormatError as exc:
            if errors is None:
                raise
            errors.append(str(exc))
    return runs, study_document(runs)


@pipe_safe
def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='ehs_analyze',
        description='Read recorded bags and print the paper tables (Me, mu, sigma per '
        'controller beside the paper values and the ratio); optionally write the metrics '
        'as JSON and draw the paper figures (PDF, SVG and 300-dpi PNG).',
    )
    add_version_argument(parser, 'ehs_workbench')
    parser.epilog = (
        'exit status: 0 every bag read; 1 some bags could not be read (the others are '
        'reported); 2 no bag could be read; 6 every bag read and a run diverged (its rows say '
        '"diverged at t = ... s", its JSON result has outcome: diverged; docs/reliability.md)'
    )
    parser.add_argument('bags', nargs='+', metavar='BAG', help='bag folders, or folders of bags')
    parser.add_argument('--json', metavar='PATH', help='write the metrics (offline study schema)')
    parser.add_argument('--plots', metavar='DIR', help='draw the figures into this folder')
    add_no_progress_argument(parser)
    args = parser.parse_args(argv)
    errors: list[str] = []
    try:
        runs, doc = analyze(args.bags, progress=not args.no_progress, errors=errors)
    except (BagError, EhsError) as exc:
        errors.append(str(exc))
        runs, doc = [], {}
    for error in errors:
        print(f'ehs_analyze: error: {error}', file=sys.stderr)
    if not runs:
        return 2
    from ehs_workbench.offline import EXIT_DIVERGED, diverged_runs

    print(format_study(doc))
    if args.json:
        from ehs_workbench.offline import write_json

        write_json(doc, args.json)
        _log(f'wrote {args.json}')
    if args.plots:
        from ehs_workbench.plots import plot_runs

        files = plot_runs(runs, args.plots)
        _log(f'drew {len(files)} figure files (PDF, SVG, PNG) in {args.plots}')
    diverged = diverged_runs(doc)
    for scenario, controller, at in diverged:
        _log(f'{scenario} / {controller} {diverged_text(at)}')
    if errors:
        _log(f'{len(errors)} bag(s) skipped (see above)')
        return 1
    return EXIT_DIVERGED if diverged else 0


if __name__ == '__main__':
    sys.exit(main())
