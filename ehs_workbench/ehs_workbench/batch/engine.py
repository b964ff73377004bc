# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Run many closed loops at once: the batch engine, with the scalar engine as its fallback.

:func:`run_runs` takes scenarios (one per run: a campaign's draws differ in the true plant,
the disturbances, the plant's settings, the gains, …) and one controller, and returns each
run's metrics, counters and outcome, the same figures :func:`ehs_workbench.offline.run_offline`
gives (``ehs_workbench/test/test_batch_engine.py`` holds the two engines together):

- ``engine='batch'``: every run is built by the scalar code
  (:func:`~ehs_workbench.setup_loop.build_loop`), its cores' parameters packed, and all runs
  stepped by the compiled kernel (:mod:`ehs_workbench.batch.kernel`); runs that share their
  reference, planner, nominal model, period and windows share one pass of the planner
  (:mod:`ehs_workbench.batch.inputs`). A run the kernel cannot reproduce (the latency model,
  pressure noise, spool dynamics; see the cores' modules) runs on the scalar engine, and its
  result says so (``engine``, ``why_scalar``).
- ``engine='scalar'``: :func:`~ehs_workbench.offline.run_offline`, one run after the other.

numba is the batch engine's only extra dependency; without it every run takes the scalar
engine (:func:`batch_available`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from ehs_workbench.metrics import METRIC_KEYS, RunOutcome, run_outcome
from ehs_workbench.offline import RunRecord, run_offline
from ehs_workbench.scenario import Scenario

__all__ = [
    'COUNTER_KEYS',
    'DIAGNOSTIC_KEYS',
    'ENGINES',
    'RunResult',
    'batch_available',
    'run_runs',
    'scalar_result',
]

ENGINES = ('batch', 'scalar')
#: The run's counters (RunRecord.counters).
COUNTER_KEYS = ('funnel_violations', 'plant_sqrt_clamps', 'valve_saturations', 'samples')
#: The controller's counters (ControllerDiagnostics).
DIAGNOSTIC_KEYS = ('funnel_restarts', 'nonfinite_outputs', 'invalid_inputs', 'output_clamps')


@dataclass(frozen=True)
class RunResult:
    """One run's figures, whichever engine ran it.

    ``metrics``: :data:`~ehs_workbench.metrics.METRIC_KEYS` (NaN for a diverged run: it has no
    tracking figures); ``counters``: :data:`COUNTER_KEYS`; ``diagnostics``:
    :data:`DIAGNOSTIC_KEYS`; ``outcome``: :func:`~ehs_workbench.metrics.run_outcome` with the
    run's bound; ``engine``: the one that ran it; ``why_scalar``: why a batch run fell back.
    """

    metrics: dict[str, float]
    counters: dict[str, int]
    diagnostics: dict[str, int]
    outcome: RunOutcome
    engine: str
    why_scalar: str = ''
    extra: dict[str, Any] = field(default_factory=dict)


def batch_available() -> bool:
    """Whether the compiled kernels can run here (numba importable)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def _metrics(values: dict[str, float], outcome: RunOutcome) -> dict[str, float]:
    if outcome.diverged:
        return {k: math.nan for k in METRIC_KEYS}
    return {k: float(values[k]) for k in METRIC_KEYS}


def scalar_result(
    record: RunRecord, controller: str, bound: float | None = None, why: str = ''
) -> RunResult:
    """The :class:`RunResult` of a scalar run (``bound``: the campaign's divergence bound;
    None: a single run's, :func:`~ehs_workbench.metrics.divergence_bound`)."""
    outcome = run_outcome(
        record.signals, controller, record.counters['funnel_violations'], bound=bound
    )
    diag = record.controller_diagnostics
    return RunResult(
        _metrics(record.metrics, outcome),
        {k: int(record.counters[k]) for k in COUNTER_KEYS},
        {k: int(getattr(diag, k)) for k in DIAGNOSTIC_KEYS},
        outcome,
        'scalar',
        why,
        {'g3_clamps': int(diag.g3_clamps), 'max_funnel_ratio': float(diag.max_funnel_ratio)},
    )


def run_runs(
    scenarios: Sequence[Scenario],
    controller: str,
    bounds: Sequence[float | None] | None = None,
    engine: str = 'batch',
) -> list[RunResult]:
    """Every scenario run with ``controller``, in order (``bounds``: each run's divergence
    bound, None for a single run's rule)."""
    if engine not in ENGINES:
        raise ValueError(f'engine must be one of {", ".join(ENGINES)}, got {engine!r}')
    run_bounds = list(bounds) if bounds is not None else [None] * len(scenarios)
    results: list[RunResult | None] = [None] * len(scenarios)
    why = '' if engine == 'scalar' else _unavailable()
    if engine == 'batch' and not why:
        from ehs_workbench.batch.pack import run_packed

        fallback = run_packed(scenarios, controller, run_bounds, results)
    else:
        fallback = {i: why for i in range(len(scenarios))}
    for i, reason in fallback.items():
        record = run_offline(scenarios[i], controller)
        results[i] = scalar_result(record, controller, run_bounds[i], reason)
    return [r for r in results if r is not None]


def _unavailable() -> str:
    return '' if batch_available() else 'numba is not installed'
