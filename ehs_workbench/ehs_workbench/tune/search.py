# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The search: a derivative-free optimiser over the unit box, candidates run in parallel.

Two well-kept optimisers, both deterministic for a seed (so a search is reproducible and
``--resume`` replays it):

- ``de``: :func:`scipy.optimize.differential_evolution` (Latin-hypercube start with the
  scenario's own gains as one member, ``best1bin``, deferred updating so a generation's
  candidates run in parallel, no polishing: the objective is a quantile, not smooth);
- ``cma``: CMA-ES (the ``cma`` package, an optional dependency), started at the scenario's
  gains with σ0 = 0.25 of the box, box constraints handled by the package.

Neither goes beyond the budget: DE's generations are sized to fit it (a budget below two of
them is refused), CMA-ES stops before a generation that would not fit (a budget below one is
refused). Neither stops early on its own convergence test: the budget ends the search.

Every evaluated candidate goes to ``evaluations.jsonl`` in the output folder as it finishes
(the journal); a resumed search takes the journal's scores instead of running those
candidates again, so it ends exactly where the uninterrupted one would.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ehs_runtime.errors import ConfigError
from ehs_workbench.campaign.sampling import Draw
from ehs_workbench.tune.evaluate import Evaluation
from ehs_workbench.tune.spec import TuneSpec

__all__ = ['JOURNAL', 'Journal', 'Mapper', 'Search', 'search']

JOURNAL = 'evaluations.jsonl'
#: Runs ``evaluate(spec, values, draws, seed)`` for each argument tuple, in parallel.
Mapper = Callable[[Sequence[tuple[Any, ...]]], list[Evaluation]]


class Journal:
    """The evaluated candidates of a search, on disk line by line."""

    def __init__(self, folder: Path) -> None:
        self.path = folder / JOURNAL
        self.rows: list[dict[str, Any]] = []
        self._by_key: dict[tuple[float, ...], dict[str, Any]] = {}
        if self.path.is_file():
            lines = [x for x in self.path.read_text(encoding='utf-8').splitlines() if x.strip()]
            for n, line in enumerate(lines):
                try:
                    self._keep(json.loads(line))
                except json.JSONDecodeError:
                    if n < len(lines) - 1:
                        raise ConfigError(f'{self.path}: line {n + 1} is not JSON') from None
                    # the last line, cut by a kill: that candidate runs again

    def _keep(self, row: dict[str, Any]) -> None:
        self.rows.append(row)
        self._by_key[tuple(row['unit'])] = row

    def get(self, unit: Sequence[float]) -> dict[str, Any] | None:
        return self._by_key.get(tuple(float(u) for u in unit))

    def add(self, unit: Sequence[float], ev: Evaluation) -> dict[str, Any]:
        row = {
            'i': len(self.rows),
            'unit': [float(u) for u in unit],
            'values': ev.values,
            'score': ev.score,
            'objective': ev.objective if math.isfinite(ev.objective) else None,
            'held': ev.held,
            'draws': ev.draws,
        }
        with open(self.path, 'a', encoding='utf-8') as f:
            f.write(json.dumps(row) + '\n')
        self._keep(row)
        return row


class Search:
    """Scores batches of unit vectors: from the journal, else run on the mapper."""

    def __init__(
        self,
        spec: TuneSpec,
        draws: Sequence[Draw],
        journal: Journal,
        mapper: Mapper,
        on_row: Callable[[dict[str, Any]], None] = lambda row: None,
    ) -> None:
        self.spec, self.draws, self.journal = spec, list(draws), journal
        self.mapper, self.on_row = mapper, on_row
        self.evaluations = 0

    def values(self, unit: Sequence[float]) -> dict[str, float]:
        return {p.name: p.value(u) for p, u in zip(self.spec.parameters, unit, strict=True)}

    def __call__(self, units: Sequence[Sequence[float]]) -> list[float]:
        units = [[float(u) for u in x] for x in units]
        missing = [x for x in units if self.journal.get(x) is None]
        unique = list({tuple(x): x for x in missing}.values())
        seed = self.spec.draws.seed
        args = [(self.spec, self.values(x), self.draws, seed) for x in unique]
        for x, ev in zip(unique, self.mapper(args) if args else [], strict=True):
            self.on_row(self.journal.add(x, ev))
        scores = []
        for x in units:
            row = self.journal.get(x)
            assert row is not None
            scores.append(float(row['score']))
        self.evaluations += len(units)
        return scores


def _de(search: Search, start: np.ndarray, budget: int, seed: int) -> None:
    from scipy.optimize import differential_evolution

    dims = start.size
    multiplier = max(2, min(15, budget // (10 * dims)))
    population = max(5, multiplier * dims)  # scipy's population: at least 5
    if budget < 2 * population:
        raise ConfigError(
            f'a budget of {budget} is too small for de on {dims} parameters: its first two '
            f'generations take {2 * population} evaluations'
        )
    maxiter = budget // population - 1

    def workers(_fun: Any, xs: Any) -> list[float]:
        return search(list(xs))

    differential_evolution(
        lambda x: search([x])[0],
        bounds=[(0.0, 1.0)] * dims,
        popsize=multiplier,
        maxiter=maxiter,
        init='latinhypercube',
        x0=start,
        seed=seed,
        tol=0.0,
        atol=-1.0,  # never converged: the budget ends the search
        polish=False,
        updating='deferred',
        workers=workers,
    )


def _cma(search: Search, start: np.ndarray, budget: int, seed: int) -> None:
    try:
        import cma
    except ImportError:
        raise ConfigError(
            'the optimiser cma needs the cma package (pip install cma, or the extra '
            'ehs_workbench[cma]); --optimiser de needs nothing more'
        ) from None

    options = {
        'bounds': [0.0, 1.0],
        'seed': seed + 1,  # cma takes 0 for "random"
        'maxfevals': budget,
        'verbose': -9,
        'tolfun': 0.0,
        'tolx': 1e-6,
        'tolflatfitness': budget,  # a flat generation (all infeasible alike) is no reason to stop
    }
    es = cma.CMAEvolutionStrategy(list(start), 0.25, options)
    if budget < es.popsize:
        raise ConfigError(
            f'a budget of {budget} is too small for cma on {start.size} parameters: one '
            f'generation takes {es.popsize} evaluations'
        )
    while not es.stop() and search.evaluations + es.popsize <= budget:
        xs = es.ask()
        es.tell(xs, search([list(x) for x in xs]))


def search(spec: TuneSpec, searcher: Search, method: str | None = None) -> dict[str, Any]:
    """Run the optimiser to its budget; returns the journal's best row (lowest score; the
    first of equal ones)."""
    start = np.array([p.unit(p.start) for p in spec.parameters])
    method = method or spec.method
    if method == 'de':
        _de(searcher, start, spec.budget, spec.seed)
    elif method == 'cma':
        _cma(searcher, start, spec.budget, spec.seed)
    else:
        raise ValueError(f'unknown optimiser {method!r}')
    return min(searcher.journal.rows, key=lambda r: (r['score'], r['i']))
