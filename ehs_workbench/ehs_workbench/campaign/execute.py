# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""One campaign run and its outcome; the runs on a local process pool or a Dask cluster.

Outcome of a run (column ``outcome``; ``failed`` is every outcome but ``ok``):

- ``raised``: building or running the loop raised (the message is in ``error``);
- ``diverged``: a state (x1, x2, x3) or the command (u, u_applied) became non-finite, or
  ``max |ε1| = max |x1 − x1d|`` over the whole run exceeded the campaign's
  ``divergence_bound`` [rad]; ``diverged_at`` [s] is the first sample that did (None for
  every other outcome);
- ``left_funnel``: the proposed controller counted funnel violations (samples whose λ = ε1/ρ
  left the saturation interval). The baselines have no funnel to keep: for them the count is
  only recorded;
- ``lost``: the run killed its worker process every time it was tried (3 tries);
- ``ok``: none of the above.

The first that applies wins, in that order. ``diverged``, ``left_funnel`` and ``ok`` are
:func:`ehs_workbench.metrics.run_outcome`, the rule of every single run too (``ehs_offline``,
``ehs_launch``, ``ehs_analyze``), with the campaign's bound. A campaign records the outcome
and exits 0 (a diverged run is a result, not an error). A run is a pure function of its
task: the same task gives the same row (but ``wall_s`` and ``worker``) on any worker.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import socket
import time
from collections import Counter, deque
from collections.abc import Callable, Iterable, Sequence
from collections.abc import Set as AbstractSet
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any

from ehs_workbench.campaign.sampling import Draw, apply_draw, noise_seed
from ehs_workbench.campaign.spec import Campaign
from ehs_workbench.metrics import METRIC_KEYS, run_outcome
from ehs_workbench.offline import run_offline
from ehs_workbench.scenario import Scenario

__all__ = [
    'COUNTER_KEYS',
    'DIAGNOSTIC_KEYS',
    'MAX_ATTEMPTS',
    'OUTCOMES',
    'RunTask',
    'lost_row',
    'make_tasks',
    'run_local',
    'run_task',
]

OUTCOMES = ('ok', 'left_funnel', 'diverged', 'raised', 'lost')
#: The run's counters (RunRecord.counters).
COUNTER_KEYS = ('funnel_violations', 'plant_sqrt_clamps', 'valve_saturations', 'samples')
#: The controller's counters (ControllerDiagnostics).
DIAGNOSTIC_KEYS = ('funnel_restarts', 'nonfinite_outputs', 'invalid_inputs', 'output_clamps')
#: Tries of a run whose worker process dies under it.
MAX_ATTEMPTS = 3


Row = dict[str, Any]


@dataclass(frozen=True)
class RunTask:
    """Everything one run needs (picklable: it travels to the workers)."""

    campaign_hash: str
    draw: int
    controller: str
    oat_factor: str
    values: tuple[tuple[str, float], ...]
    scenario: Scenario
    noise_seed: int
    divergence_bound: float

    @property
    def key(self) -> tuple[str, int, str]:
        return (self.campaign_hash, self.draw, self.controller)

    @property
    def dask_key(self) -> str:
        return f'ehs-run-{self.campaign_hash}-{self.draw}-{self.controller}'


def make_tasks(
    campaign: Campaign,
    draws: Iterable[Draw],
    done: AbstractSet[tuple[str, int, str]] = frozenset(),
) -> list[RunTask]:
    """Every (draw, controller) run not in ``done``, draw by draw."""
    h = campaign.hash
    out = []
    for d in draws:
        for c in campaign.controllers:
            if (h, d.index, c) in done:
                continue
            out.append(
                RunTask(
                    h,
                    d.index,
                    c,
                    d.oat_factor,
                    tuple(d.values.items()),
                    campaign.scenario,
                    noise_seed(campaign.seed, d.index),
                    campaign.divergence_bound,
                )
            )
    return out


def _worker_name() -> str:
    return f'{socket.gethostname()}:{os.getpid()}'


def _base_row(task: RunTask) -> Row:
    row: Row = {
        'campaign': task.campaign_hash,
        'draw': task.draw,
        'controller': task.controller,
        'oat_factor': task.oat_factor,
    }
    row.update(task.values)
    row.update({k: math.nan for k in METRIC_KEYS})
    row.update({k: None for k in COUNTER_KEYS + DIAGNOSTIC_KEYS})
    row.update(max_abs_eps1=math.nan, sim_s=math.nan, diverged_at=None, error='')
    return row


def run_task(task: RunTask) -> Row:
    """Run one (draw, controller) and classify it; exceptions become ``raised`` rows."""
    wall0 = time.perf_counter()
    row = _base_row(task)
    try:
        scenario = apply_draw(task.scenario, dict(task.values), task.noise_seed)
        record = run_offline(scenario, task.controller)
    except Exception as exc:  # noqa: BLE001 - a raising run is a result, not a crash
        row['outcome'] = 'raised'
        row['error'] = f'{type(exc).__name__}: {exc}'
    else:
        row.update(record.metrics)
        row.update(record.counters)
        diag = record.controller_diagnostics
        row.update({k: int(getattr(diag, k)) for k in DIAGNOSTIC_KEYS})
        outcome = run_outcome(
            record.signals,
            task.controller,
            record.counters['funnel_violations'],
            bound=task.divergence_bound,
        )
        row['max_abs_eps1'] = outcome.max_abs_eps1
        row['sim_s'] = scenario.samples * scenario.period
        row['outcome'] = outcome.outcome
        row['diverged_at'] = outcome.diverged_at
    row['failed'] = row['outcome'] != 'ok'
    row['wall_s'] = time.perf_counter() - wall0
    row['worker'] = _worker_name()
    return row


def lost_row(task: RunTask, why: str) -> Row:
    """The row of a run that could not be completed (its worker died every try)."""
    row = _base_row(task)
    row.update(outcome='lost', failed=True, error=why, wall_s=math.nan, worker='')
    return row


def run_local(tasks: Sequence[RunTask], workers: int, on_row: Callable[[Row], None]) -> None:
    """Run ``tasks`` on ``workers`` local processes, calling ``on_row`` as each finishes.

    At most ``workers`` runs are in flight, so a worker process that dies (the pool breaks)
    costs exactly the runs it was running: they are tried again on a fresh pool, up to
    :data:`MAX_ATTEMPTS` times, then recorded as ``lost``.
    """
    ctx = multiprocessing.get_context('forkserver')
    ctx.set_forkserver_preload([__name__])
    pending = deque(tasks)
    attempts: Counter[tuple[str, int, str]] = Counter()
    while pending:
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            inflight: dict[Future, RunTask] = {}
            broken = False
            try:
                while pending or inflight:
                    while pending and len(inflight) < workers and not broken:
                        task = pending.popleft()
                        inflight[pool.submit(run_task, task)] = task
                    if not inflight:
                        break
                    done, _ = wait(inflight, return_when=FIRST_COMPLETED)
                    for future in done:
                        task = inflight.pop(future)
                        try:
                            on_row(future.result())
                        except BrokenProcessPool:
                            broken = True
                            attempts[task.key] += 1
                            if attempts[task.key] >= MAX_ATTEMPTS:
                                on_row(lost_row(task, f'worker died {MAX_ATTEMPTS} times'))
                            else:
                                pending.appendleft(task)
            except BaseException:
                pool.shutdown(wait=False, cancel_futures=True)
                raise
