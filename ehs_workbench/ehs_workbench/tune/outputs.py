# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""What a tuning writes: the gains for the tools and the nodes, the report, the figures.

- ``gains.yaml``: a scenario fragment (``scenario:`` with ``controller:``, ``observers:``,
  ``planner:``), what ``ehs_offline --overrides`` and ``ehs_launch --overrides`` take;
- ``params.yaml``: the same values as a ROS 2 ``--params-file`` of the loop nodes (with the
  loop model's ``model_file`` when it is not model.yaml);
- ``report.json``: the search (optimiser, budget, evaluations, the best candidate) and the
  held-out verification, starting vs tuned gains on the same draws: hold rate with its 95 %
  Wilson interval, μ and Me (median, 95th percentile, maximum over the draws that hold),
  and the paired comparison of μ on the draws both hold;
- ``figures/``: the optimiser's progress, and μ and Me over the held-out draws for both.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ehs_workbench.batch.engine import RunResult
from ehs_workbench.campaign.report import wilson
from ehs_workbench.node_params import node_parameters, write_params_file
from ehs_workbench.offline import write_json
from ehs_workbench.plot_style import figure_style, new_figure, save_figure
from ehs_workbench.tune.evaluate import INFEASIBLE, holds
from ehs_workbench.tune.run import Tuning
from ehs_workbench.tune.spec import overrides

__all__ = ['held_summary', 'report', 'write_outputs']

#: The loop node of each override section.
_NODES = {'controller': 'controller', 'observers': 'estimator', 'planner': 'planner'}


def _stats(values: np.ndarray) -> dict[str, float | None]:
    if values.size == 0:
        return {'median': None, 'p95': None, 'max': None}
    return {
        'median': float(np.median(values)),
        'p95': float(np.quantile(values, 0.95)),
        'max': float(values.max()),
    }


def held_summary(results: Sequence[RunResult], peak_u: float) -> dict[str, Any]:
    """Hold rate (Wilson interval), outcomes and the metrics of the draws that hold."""
    ok = [holds(r, peak_u) for r in results]
    n, k = len(results), sum(ok)
    low, high = wilson(k, n)
    outcomes: dict[str, int] = {}
    for r in results:
        outcomes[r.outcome.outcome] = outcomes.get(r.outcome.outcome, 0) + 1
    kept = [r for r, good in zip(results, ok, strict=True) if good]
    return {
        'draws': n,
        'held': k,
        'hold_rate': k / n if n else math.nan,
        'hold_rate_ci95': [low, high],
        'outcomes': outcomes,
        'mu': _stats(np.array([r.metrics['mu'] for r in kept])),
        'Me': _stats(np.array([r.metrics['Me'] for r in kept])),
        'peak_u_max': max((r.metrics['peak_u'] for r in kept), default=None),
    }


def _paired(t: Tuning) -> dict[str, Any]:
    """μ tuned / μ start on the held-out draws both hold."""
    peak = t.spec.peak_u
    pairs = [
        (a.metrics['mu'], b.metrics['mu'])
        for a, b in zip(t.held_start, t.held_tuned, strict=True)
        if holds(a, peak) and holds(b, peak)
    ]
    if not pairs:
        return {'draws': 0}
    ratio = np.array([b / a for a, b in pairs])
    better = int(np.sum(ratio < 1.0))
    return {
        'draws': len(pairs),
        'mu_ratio_median': float(np.median(ratio)),
        'tuned_better': better,
        'tuned_better_ci95': list(wilson(better, len(pairs))),
    }


def report(t: Tuning, wall_s: float, engine_note: str = '') -> dict[str, Any]:
    """The report.json document."""
    spec = t.spec
    return {
        'tuning': spec.name,
        'description': spec.description,
        'scenario': spec.scenario.name,
        'period': spec.scenario.period,
        'controller': spec.controller,
        'objective': {'metric': spec.metric, 'quantile': spec.quantile},
        'constraints': {'peak_u': spec.peak_u, 'outcome': 'ok (no divergence, no funnel exit)'},
        'optimiser': {'method': spec.method, 'budget': spec.budget, 'seed': spec.seed},
        'search_draws': spec.draws.samples,
        'evaluations': len(t.journal),
        'feasible_evaluations': sum(r['score'] < INFEASIBLE for r in t.journal),
        'start': t.start,
        'tuned': t.best['values'],
        'tuned_objective': t.best['objective'],
        'held_out': {
            'draws': spec.held_out.samples,
            'seed': spec.held_out.seed,
            'start': held_summary(t.held_start, spec.peak_u),
            'tuned': held_summary(t.held_tuned, spec.peak_u),
            'paired_mu': _paired(t),
        },
        'wall_s': wall_s,
        'engine': engine_note,
    }


def write_gains(t: Tuning, path: Path) -> None:
    sections = overrides(t.spec.parameters, t.best['values'])
    header = (
        f'# ehs_tune {t.spec.name}: {t.spec.controller} on {t.spec.scenario.name} '
        f'(T = {t.spec.scenario.period:g} s)\n'
        f'# use: ehs_offline --scenario {t.spec.scenario.name} --overrides {path.name}\n'
    )
    body = yaml.safe_dump({'scenario': sections}, sort_keys=False)
    path.write_text(header + body, encoding='utf-8')


def write_params(t: Tuning, path: Path) -> None:
    """The tuned values for their nodes; with a loop model other than model.yaml, the
    estimator, planner and controller get its ``model_file`` too (the gains were tuned for
    it)."""
    sections = overrides(t.spec.parameters, t.best['values'])
    scenario = t.spec.with_values(t.spec.scenario, t.best['values'])
    nodes = node_parameters(scenario, t.spec.controller)
    params: dict[str, dict[str, Any]] = {
        _NODES[sec]: {key: nodes[_NODES[sec]][key] for key in values}
        for sec, values in sections.items()
    }
    if scenario.nominal_model_file or scenario.nominal_model:
        for node in ('estimator', 'planner', 'controller'):
            params.setdefault(node, {})['model_file'] = nodes[node]['model_file']
    write_params_file(params, path)


def _progress_figure(t: Tuning, folder: Path) -> list[Path]:
    scores = np.array([r['score'] for r in t.journal])
    feasible = scores < INFEASIBLE
    objective = np.where(feasible, np.exp(np.minimum(scores, INFEASIBLE)), np.nan)
    best = np.fmin.accumulate(objective)
    fig, (ax,) = new_figure(1, row_height_in=2.0, sharex=False)
    i = np.arange(1, scores.size + 1)
    ax.semilogy(i[feasible], objective[feasible], '.', ms=2, color='0.6', label='candidate')
    ax.semilogy(i, best, color='C0', label='best so far')
    ax.set_xlabel('evaluation')
    ax.set_ylabel(f'{t.spec.metric} q{t.spec.quantile:g} [rad]')
    ax.legend(loc='upper right')
    return save_figure(fig, folder / 'progress')


def _held_figure(t: Tuning, folder: Path) -> list[Path]:
    fig, axes = new_figure(2, row_height_in=1.8, sharex=False)
    for ax, metric in zip(axes, ('mu', 'Me'), strict=True):
        for name, results in (('start', t.held_start), ('tuned', t.held_tuned)):
            values = np.sort([r.metrics[metric] for r in results if holds(r, t.spec.peak_u)])
            if values.size:
                ecdf = np.arange(1, values.size + 1) / len(results)
                ax.step(values, ecdf, where='post', label=f'{name} gains')
        ax.set_xscale('log')
        ax.set_xlabel(f'{metric} [rad]')
        ax.set_ylabel('held-out draws')
        ax.legend(loc='lower right')
    return save_figure(fig, folder / 'held_out')


def write_outputs(t: Tuning, folder: Path, doc: dict[str, Any]) -> list[Path]:
    """gains.yaml, params.yaml, report.json and the figures in ``folder``."""
    write_gains(t, folder / 'gains.yaml')
    write_params(t, folder / 'params.yaml')
    write_json(doc, folder / 'report.json')
    with figure_style():
        files = _progress_figure(t, folder / 'figures')
        files += _held_figure(t, folder / 'figures')
    return [folder / 'gains.yaml', folder / 'params.yaml', folder / 'report.json', *files]
