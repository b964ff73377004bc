# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Campaign runs on an existing Dask distributed cluster (``--scheduler tcp://HOST:8786``).

Before submitting, the workers must run what this machine runs: Dask's own check
(``Client.get_versions(check=True)``: Python, dask, distributed, msgpack, cloudpickle, …)
and ours (:func:`package_fingerprint` on every worker: numpy, scipy and each ehs_ppc package's
version with a digest of its installed files, so an edited but not re-installed package is
caught too). Any difference refuses the campaign with the list of differences.

Each run is one task keyed ``ehs-run-<campaign hash>-<draw>-<controller>``. The scheduler
re-runs the tasks of a worker that is lost (up to its ``allowed-failures``); a task that
exhausts them (``KilledWorker``) is recorded as ``lost``. A run that raises is recorded by
the run itself (:func:`~ehs_workbench.campaign.execute.run_task` never raises).
"""

from __future__ import annotations

import hashlib
import importlib
import platform
from collections.abc import Callable, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

from ehs_runtime.errors import EhsError
from ehs_runtime.version import EHS_PACKAGES
from ehs_workbench.campaign.execute import Row, RunTask, batches, lost_row, run_tasks

__all__ = ['ClusterError', 'check_cluster', 'package_fingerprint', 'run_dask']

_EHS_PACKAGES = EHS_PACKAGES
_LIBRARIES = ('numpy', 'scipy', 'PyYAML')


class ClusterError(EhsError):
    """The cluster cannot run this campaign (unreachable, no workers, other versions)."""


def _digest(package: str) -> str:
    module = importlib.import_module(package)
    if module.__file__ is None:
        raise ClusterError(f'{package} is not installed from files: cannot digest it')
    root = Path(module.__file__).parent
    h = hashlib.sha256()
    files = sorted(p for p in root.rglob('*') if p.suffix in ('.py', '.yaml'))
    try:
        from ehs_runtime.config import config_dir

        files += sorted(config_dir(package).rglob('*.yaml'))
    except EhsError:
        pass
    for path in files:
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:12]


def package_fingerprint() -> dict[str, str]:
    """Python, the numeric libraries and every ehs_ppc package (version + file digest)."""
    out = {'python': platform.python_version()}
    for name in _LIBRARIES:
        out[name] = metadata.version(name)
    for name in _EHS_PACKAGES:
        out[name] = f'{metadata.version(name)}+{_digest(name)}'
    return out


def check_cluster(client: Any, timeout: float = 30.0) -> int:
    """Wait for a worker, compare every worker with this process; returns the worker count.

    ``client`` is a ``distributed.Client``.
    """
    try:
        client.wait_for_workers(1, timeout=timeout)
    except TimeoutError as exc:
        raise ClusterError(f'no Dask worker joined within {timeout:.0f} s') from exc
    try:
        client.get_versions(check=True)
    except ValueError as exc:
        raise ClusterError(f'the Dask workers run other versions: {exc}') from exc
    here = package_fingerprint()
    problems = []
    for worker, theirs in client.run(package_fingerprint).items():
        for name, mine in here.items():
            if theirs.get(name) != mine:
                problems.append(f'{worker}: {name} {theirs.get(name)} (here {mine})')
    if problems:
        raise ClusterError(
            'the Dask workers do not run the same packages as this machine '
            '(install the same versions there):\n  ' + '\n  '.join(problems)
        )
    return len(client.scheduler_info()['workers'])


def run_dask(
    tasks: Sequence[RunTask],
    address: str,
    on_rows: Callable[[list[Row]], None],
    on_start: Callable[[int], None] | None = None,
    engine: str = 'batch',
) -> None:
    """Run ``tasks`` on the cluster at ``address`` in batches (:func:`batches`, four per
    worker), calling ``on_rows`` with each batch's rows as it finishes. A batch whose worker
    was lost on every try runs again run by run; a single run lost so is recorded ``lost``."""
    from distributed import Client, as_completed
    from distributed.scheduler import KilledWorker

    try:
        client = Client(address, timeout='20s')
    except OSError as exc:
        raise ClusterError(f'cannot reach the Dask scheduler at {address}: {exc}') from exc
    with client:
        workers = check_cluster(client)
        if on_start is not None:
            on_start(workers)
        by_key: dict[str, list[RunTask]] = {}
        futures = []
        for batch in batches(tasks, workers, engine):
            futures.append(_submit(client, batch, engine, by_key))
        pending = as_completed(futures)
        try:
            for future in pending:
                batch = by_key.pop(future.key)
                try:
                    on_rows(future.result())
                except KilledWorker as exc:
                    if len(batch) > 1:  # its runs again, one by one: only the culprit is lost
                        for task in batch:
                            futures.append(_submit(client, [task], engine, by_key))
                            pending.add(futures[-1])
                    else:
                        on_rows([lost_row(batch[0], f'worker lost on every try: {exc}')])
                future.release()
        finally:
            client.cancel([f for f in futures if not f.done()])


def _submit(client: Any, batch: list[RunTask], engine: str, by_key: dict[str, Any]) -> Any:
    """Submit one batch under a key of its own (its first run, its size, the engine)."""
    key = f'{batch[0].dask_key}-{len(batch)}-{engine}'
    by_key[key] = batch
    return client.submit(run_tasks, batch, engine, key=key, pure=False)
