# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""A whole tuning: the folder, the parallel runs, the search, the held-out verification.

``DIR`` holds ``tune.json`` (what the search is: the tuning file's identity, so ``--resume``
refuses another one), the journal ``evaluations.jsonl`` (:mod:`ehs_workbench.tune.search`),
and at the end ``gains.yaml``, ``params.yaml``, ``report.json`` and ``figures/``
(:mod:`ehs_workbench.tune.outputs`).

The verification runs the starting gains (the scenario's own) and the tuned ones on the
held-out draws (other plants than the search saw, the same for both: paired).
"""

from __future__ import annotations

import hashlib
import json
import math
import multiprocessing
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ehs_runtime.errors import ConfigError, ParameterError
from ehs_workbench.batch.engine import RunResult
from ehs_workbench.campaign.sampling import Draw, draws
from ehs_workbench.tune.evaluate import Evaluation, evaluate
from ehs_workbench.tune.search import Journal, Mapper, Search, search
from ehs_workbench.tune.spec import TuneSpec

__all__ = ['STATE_FILE', 'Tuning', 'mapper', 'prepare_folder', 'tune', 'verify']

STATE_FILE = 'tune.json'


def _call(args: tuple[Any, ...]) -> Evaluation:
    return evaluate(*args)


def _identity(spec: TuneSpec) -> dict[str, Any]:
    """What decides the search: the tuning file, the scenario as it runs (the loop's model by
    value, not by its path), the optimiser's settings."""
    text = Path(spec.source).read_bytes() if spec.source else b''
    scenario = replace(spec.scenario, source='', nominal_model_file='')
    return {
        'name': spec.name,
        'file_sha256': hashlib.sha256(text).hexdigest(),
        'method': spec.method,
        'budget': spec.budget,
        'seed': spec.seed,
        'scenario': repr(scenario),
        'loop_model': spec.scenario.nominal().as_dict(),
    }


def prepare_folder(folder: Path, spec: TuneSpec, resume: bool) -> Journal:
    """A new output folder, or (``resume``) the one of the same tuning."""
    state = folder / STATE_FILE
    identity = _identity(spec)
    if resume:
        if not state.is_file():
            raise ConfigError(f'{folder} holds no tuning to resume (no {STATE_FILE})')
        if json.loads(state.read_text(encoding='utf-8')) != identity:
            raise ConfigError(f'{folder} holds another tuning (its {STATE_FILE} differs)')
        return Journal(folder)
    if folder.exists() and any(folder.iterdir()):
        raise ConfigError(f'{folder} is not empty: give another --out, or --resume')
    folder.mkdir(parents=True, exist_ok=True)
    state.write_text(json.dumps(identity, indent=2) + '\n', encoding='utf-8')
    return Journal(folder)


@contextmanager
def mapper(workers: int, scheduler: str | None = None) -> Iterator[Mapper]:
    """Candidates evaluated on ``workers`` local processes or on the Dask cluster."""
    if scheduler:
        from distributed import Client

        from ehs_workbench.campaign.cluster import ClusterError, check_cluster

        try:
            client = Client(scheduler, timeout='20s')
        except OSError as exc:
            raise ClusterError(f'cannot reach the Dask scheduler at {scheduler}: {exc}') from exc
        with client:
            check_cluster(client)
            yield lambda args: client.gather(client.map(_call, list(args), pure=False))
        return
    if workers == 1:
        yield lambda args: [_call(a) for a in args]
        return
    ctx = multiprocessing.get_context('forkserver')
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        yield lambda args: list(pool.map(_call, list(args)))


def verify(spec: TuneSpec, values: dict[str, float], run: Mapper, chunks: int) -> list[RunResult]:
    """``values`` on every held-out draw (split into ``chunks`` parallel pieces)."""
    held = draws(spec.held_out)
    size = max(1, math.ceil(len(held) / chunks))
    pieces = [held[i : i + size] for i in range(0, len(held), size)]
    seed = spec.held_out.seed
    out: list[RunResult] = []
    for ev in run([(spec, values, piece, seed) for piece in pieces]):
        if not ev.results:
            raise ParameterError(f'the cores refuse the values {values}')
        out.extend(ev.results)
    return out


@dataclass
class Tuning:
    """What a tuning found: the best journal row, and both gain sets on the held-out draws."""

    spec: TuneSpec
    best: dict[str, Any]
    start: dict[str, float]
    journal: list[dict[str, Any]]
    held_start: list[RunResult]
    held_tuned: list[RunResult]


def tune(
    spec: TuneSpec,
    folder: Path,
    workers: int,
    scheduler: str | None = None,
    resume: bool = False,
    on_row: Callable[[dict[str, Any]], None] = lambda row: None,
    on_phase: Callable[[str], None] = lambda text: None,
) -> Tuning:
    """Search, then verify on the held-out draws (see the module docstring)."""
    journal = prepare_folder(folder, spec, resume)
    tuning_draws: Sequence[Draw] = draws(spec.draws)
    with mapper(workers, scheduler) as run:
        searcher = Search(spec, tuning_draws, journal, run, on_row)
        best = search(spec, searcher)
        on_phase(f'verifying on {spec.held_out.samples} held-out draws')
        chunks = 4 * max(1, workers)
        held_start = verify(spec, spec.start(), run, chunks)
        held_tuned = verify(spec, dict(best['values']), run, chunks)
    return Tuning(spec, best, spec.start(), journal.rows, held_start, held_tuned)
