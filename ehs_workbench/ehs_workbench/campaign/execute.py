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
and exits 0 (a diverged run is a result, not an error); a diverged run has no tracking
figures (its metrics are NaN). A run is a pure function of its task: the same task gives the
same row (but ``wall_s`` and ``worker``) on any worker and on either engine
(:mod:`ehs_workbench.batch.engine`: ``batch``, the default, runs many draws per call in a
compiled kernel; ``scalar`` runs :func:`~ehs_workbench.offline.run_offline` one by one).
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

from ehs_workbench.batch.engine import COUNTER_KEYS, DIAGNOSTIC_KEYS, RunResult, run_runs
from ehs_workbench.campaign.sampling import Draw, apply_draw, noise_seed
from ehs_workbench.campaign.spec import Campaign
from ehs_workbench.metrics import METRIC_KEYS
from ehs_workbench.scenario import Scenario

__all__ = [
    'COUNTER_KEYS',
    'DIAGNOSTIC_KEYS',
    'ENGINE_KEY',
    'MAX_ATTEMPTS',
    'MAX_BATCH',
    'OUTCOMES',
    'RunTask',
    'batches',
    'lost_row',
    'make_tasks',
    'run_local',
    'run_task',
    'run_tasks',
]

OUTCOMES = ('ok', 'left_funnel', 'diverged', 'raised', 'lost')
#: The key of a row (not stored: the rows of both engines are the same) naming the engine
#: that ran it (``batch``, or ``scalar`` for a run the batch engine hands on).
ENGINE_KEY = '_engine'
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


def _result_row(task: RunTask, result: RunResult, sim_s: float) -> Row:
    """A run's row from its :class:`~ehs_workbench.batch.engine.RunResult` (either engine)."""
    row = _base_row(task)
    row.update(result.metrics)
    row.update(result.counters)
    row.update(result.diagnostics)
    row['max_abs_eps1'] = result.outcome.max_abs_eps1
    row['sim_s'] = sim_s
    row['outcome'] = result.outcome.outcome
    row['diverged_at'] = result.outcome.diverged_at
    row[ENGINE_KEY] = result.engine
    return row


def _raised_row(task: RunTask, exc: BaseException) -> Row:
    row = _base_row(task)
    row['outcome'] = 'raised'
    row['error'] = f'{type(exc).__name__}: {exc}'
    return row


def _finish(row: Row, wall_s: float) -> Row:
    row['failed'] = row['outcome'] != 'ok'
    row['wall_s'] = wall_s
    row['worker'] = _worker_name()
    return row


def run_task(task: RunTask) -> Row:
    """Run one (draw, controller) on the scalar engine and classify it; exceptions become
    ``raised`` rows."""
    wall0 = time.perf_counter()
    try:
        scenario = apply_draw(task.scenario, dict(task.values), task.noise_seed)
        (result,) = run_runs([scenario], task.controller, [task.divergence_bound], 'scalar')
        row = _result_row(task, result, scenario.samples * scenario.period)
    except Exception as exc:  # noqa: BLE001 - a raising run is a result, not a crash
        row = _raised_row(task, exc)
    return _finish(row, time.perf_counter() - wall0)


def run_tasks(tasks: Sequence[RunTask], engine: str = 'batch') -> list[Row]:
    """Run a batch of runs (one controller or several) on ``engine``; the rows in order.

    Each row's ``wall_s`` is its share of its controller's batch. A batch that raises (a draw
    the cores refuse) is run again task by task on the scalar engine, so only the draw that
    raised has a ``raised`` row.
    """
    if engine == 'scalar':
        return [run_task(task) for task in tasks]
    rows: dict[int, Row] = {}
    by_controller: dict[str, list[int]] = {}
    for i, task in enumerate(tasks):
        by_controller.setdefault(task.controller, []).append(i)
    for controller, members in by_controller.items():
        wall0 = time.perf_counter()
        try:
            scenarios = [
                apply_draw(tasks[i].scenario, dict(tasks[i].values), tasks[i].noise_seed)
                for i in members
            ]
            bounds = [tasks[i].divergence_bound for i in members]
            results = run_runs(scenarios, controller, bounds, engine)
        except Exception:  # noqa: BLE001 - find the draw that raised, run by run
            rows.update({i: run_task(tasks[i]) for i in members})
            continue
        share = (time.perf_counter() - wall0) / len(members)
        for i, scenario, result in zip(members, scenarios, results, strict=True):
            row = _result_row(tasks[i], result, scenario.samples * scenario.period)
            rows[i] = _finish(row, share)
    return [rows[i] for i in range(len(tasks))]


def lost_row(task: RunTask, why: str) -> Row:
    """The row of a run that could not be completed (its worker died every try)."""
    row = _base_row(task)
    row.update(outcome='lost', failed=True, error=why, wall_s=math.nan, worker='')
    return row


#: Most runs in one batch of the batch engine (a batch's rows arrive together).
MAX_BATCH = 256


def batches(tasks: Sequence[RunTask], workers: int, engine: str) -> list[list[RunTask]]:
    """``tasks`` cut into batches: one run each on the scalar engine; on the batch engine
    about four per worker (so the work spreads and the progress bar moves), at most
    :data:`MAX_BATCH` runs, draw by draw as ``tasks`` come."""
    if engine == 'scalar' or not tasks:
        return [[t] for t in tasks]
    size = max(1, min(MAX_BATCH, math.ceil(len(tasks) / (4 * workers))))
    return [list(tasks[i : i + size]) for i in range(0, len(tasks), size)]


def run_local(
    tasks: Sequence[RunTask],
    workers: int,
    on_rows: Callable[[list[Row]], None],
    engine: str = 'batch',
) -> None:
    """Run ``tasks`` on ``workers`` local processes in :func:`batches`, calling ``on_rows``
    with each batch's rows as it finishes.

    At most ``workers`` batches are in flight, so a worker process that dies (the pool
    breaks) costs exactly the batches it was running: a batch of several runs is tried again
    run by run, a single run up to :data:`MAX_ATTEMPTS` times, then recorded as ``lost``.
    """
    ctx = multiprocessing.get_context('forkserver')
    ctx.set_forkserver_preload([__name__])
    pending = deque(batches(tasks, workers, engine))
    attempts: Counter[tuple[str, int, str]] = Counter()
    while pending:
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            inflight: dict[Future, list[RunTask]] = {}
            broken = False
            try:
                while pending or inflight:
                    while pending and len(inflight) < workers and not broken:
                        batch = pending.popleft()
                        inflight[pool.submit(run_tasks, batch, engine)] = batch
                    if not inflight:
                        break
                    done, _ = wait(inflight, return_when=FIRST_COMPLETED)
                    for future in done:
                        batch = inflight.pop(future)
                        try:
                            on_rows(future.result())
                        except BrokenProcessPool:
                            broken = True
                            _retry(batch, attempts, pending, on_rows)
            except BaseException:
                pool.shutdown(wait=False, cancel_futures=True)
                raise


def _retry(
    batch: list[RunTask],
    attempts: Counter[tuple[str, int, str]],
    pending: deque[list[RunTask]],
    on_rows: Callable[[list[Row]], None],
) -> None:
    """A batch whose worker died: its runs again one by one, or a single run's next try."""
    if len(batch) > 1:
        pending.extendleft([t] for t in reversed(batch))
        return
    (task,) = batch
    attempts[task.key] += 1
    if attempts[task.key] >= MAX_ATTEMPTS:
        on_rows([lost_row(task, f'worker died {MAX_ATTEMPTS} times')])
    else:
        pending.appendleft(batch)
