# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""One candidate's gains on every plant draw: the robust objective and the hard constraints.

A candidate is scored by :func:`score` (minimised by the optimiser):

- every draw holds (:mod:`ehs_workbench.tune.spec`): ``ln q`` with ``q`` the objective's
  quantile of the metric over the draws (``ln``: the optimiser sees relative changes, μ
  spans decades over a search box);
- else :data:`INFEASIBLE` plus, per failed draw, 1/2 (it ran to the end but left the funnel
  or the valve's range) up to 1 (it diverged at once) divided by the draws: any candidate that
  holds everywhere beats any that does not, fewer failures beat more, and of runs that
  diverge the later ones score better, so a search that starts where everything diverges
  (the paper's gains at 2 ms) still sees which way to go.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ehs_workbench.batch.engine import RunResult, run_runs
from ehs_workbench.campaign.sampling import Draw, apply_draw, noise_seed
from ehs_workbench.tune.spec import TuneSpec

__all__ = ['INFEASIBLE', 'Evaluation', 'evaluate', 'holds', 'score']

#: The score of a candidate that fails on some draw, before its failed fraction is added
#: (above ``ln`` of any metric in radians).
INFEASIBLE = 100.0


@dataclass(frozen=True)
class Evaluation:
    """A candidate on the draws: its score, its figures and each draw's result."""

    values: dict[str, float]
    score: float
    objective: float
    held: int
    draws: int
    results: tuple[RunResult, ...]

    @property
    def feasible(self) -> bool:
        return self.held == self.draws


def holds(result: RunResult, peak_u: float) -> bool:
    """Whether one run holds: outcome ``ok`` and peak |u| within ``peak_u``."""
    return result.outcome.outcome == 'ok' and result.metrics['peak_u'] <= peak_u


def score(objective: float, held: int, draws: int, failure: float | None = None) -> float:
    """The minimised score (see the module docstring); ``failure``: the failed draws' summed
    penalties in [1/2, 1] each (default: 1 each)."""
    if held < draws or not math.isfinite(objective) or objective <= 0.0:
        return INFEASIBLE + (draws - held if failure is None else failure) / draws
    return math.log(objective)


def _failure(result: RunResult, duration: float) -> float:
    """A failed run's penalty: 1/2 if it ran to the end, up to 1 if it diverged at once."""
    at = result.outcome.diverged_at
    if at is None or not duration > 0.0:
        return 0.5
    return 1.0 - 0.5 * min(1.0, max(0.0, at / duration))


def run_draws(
    spec: TuneSpec, values: Mapping[str, float], draws: Sequence[Draw], seed: int
) -> list[RunResult]:
    """The candidate's runs on ``draws`` (the batch engine, the scalar one where it must)."""
    scenario = spec.with_values(spec.scenario, values)
    scenarios = [apply_draw(scenario, d.values, noise_seed(seed, d.index)) for d in draws]
    bounds = [spec.draws.divergence_bound] * len(scenarios)
    return run_runs(scenarios, spec.controller, bounds)


def evaluate(
    spec: TuneSpec, values: Mapping[str, float], draws: Sequence[Draw], seed: int
) -> Evaluation:
    """Run the candidate ``values`` on ``draws`` and score it."""
    try:
        results = run_draws(spec, values, draws, seed)
    except (ValueError, ArithmeticError):  # the cores refuse the values, or a run overflows
        return Evaluation(dict(values), INFEASIBLE + 1.0, math.nan, 0, len(draws), ())
    ok = [holds(r, spec.peak_u) for r in results]
    held = sum(ok)
    metric = np.array([r.metrics[spec.metric] for r in results])
    objective = float(np.quantile(metric, spec.quantile)) if held == len(results) else math.nan
    duration = spec.scenario.duration
    failure = sum(_failure(r, duration) for r, good in zip(results, ok, strict=True) if not good)
    return Evaluation(
        dict(values), score(objective, held, len(results), failure), objective, held,
        len(results), tuple(results),
    )  # fmt: skip
