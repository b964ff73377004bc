# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The results of a campaign in its ``--out`` folder: one Parquet row per (draw, controller).

::

    DIR/campaign.json         what was run: the campaign's identity and hash, the factors
                              (units, labels), every draw's values, the package versions
    DIR/parts/*.parquet       one file per finished run, written (atomically) as it finishes
    DIR/runs.parquet          every run, once the campaign is complete (parts merged)
    DIR/.lock                 held (flock) by the run writing into the folder

A row is keyed by (campaign hash, draw index, controller). ``--resume`` reads the rows
already there and runs only the missing keys; a folder holding another campaign (another
hash) is refused, and so is a non-empty folder of the same campaign without ``--resume``,
and a folder another run is writing into.
A run killed mid-way costs only the runs in flight: every finished run is on disk already.
"""

from __future__ import annotations

import fcntl
import json
import os
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from ehs_runtime.errors import EhsError
from ehs_workbench.campaign.execute import COUNTER_KEYS, DIAGNOSTIC_KEYS, Row
from ehs_workbench.campaign.sampling import Draw
from ehs_workbench.campaign.spec import Campaign
from ehs_workbench.metrics import METRIC_KEYS

__all__ = ['META_FILE', 'RUNS_FILE', 'ResultStore', 'StoreError', 'read_meta', 'read_rows']

META_FILE = 'campaign.json'
RUNS_FILE = 'runs.parquet'
PARTS_DIR = 'parts'
LOCK_FILE = '.lock'

Key = tuple[str, int, str]


class StoreError(EhsError):
    """The output folder cannot hold this campaign (another campaign, unreadable, …)."""


def row_schema(factor_names: Sequence[str]) -> pa.Schema:
    """The Parquet schema of a campaign's rows."""
    fields = [
        pa.field('campaign', pa.string()),
        pa.field('draw', pa.int64()),
        pa.field('controller', pa.string()),
        pa.field('oat_factor', pa.string()),
    ]
    fields += [pa.field(name, pa.float64()) for name in factor_names]
    fields += [pa.field(name, pa.float64()) for name in METRIC_KEYS]
    fields += [pa.field(name, pa.int64()) for name in COUNTER_KEYS + DIAGNOSTIC_KEYS]
    fields += [
        pa.field('max_abs_eps1', pa.float64()),
        pa.field('sim_s', pa.float64()),
        pa.field('outcome', pa.string()),
        pa.field('diverged_at', pa.float64()),
        pa.field('failed', pa.bool_()),
        pa.field('error', pa.string()),
        pa.field('wall_s', pa.float64()),
        pa.field('worker', pa.string()),
    ]
    return pa.schema(fields)


def _write_json(path: Path, doc: dict[str, Any]) -> None:
    tmp = path.with_suffix('.tmp')
    tmp.write_text(json.dumps(doc, indent=2, allow_nan=True) + '\n', encoding='utf-8')
    os.replace(tmp, path)


def read_meta(folder: str | Path) -> dict[str, Any]:
    """``campaign.json`` of a campaign folder."""
    path = Path(folder) / META_FILE
    try:
        return json.loads(path.read_text(encoding='utf-8'))
    except FileNotFoundError:
        raise StoreError(f'{folder} holds no campaign ({META_FILE} missing)') from None
    except (OSError, ValueError) as exc:
        raise StoreError(f'cannot read {path}: {exc}') from exc


def read_rows(folder: str | Path) -> pa.Table:
    """Every recorded run of a campaign folder, one row per key, sorted by (draw, controller).

    Parts written after the merged file win (a key run again by ``--resume``).
    """
    folder = Path(folder)
    meta = read_meta(folder)
    schema = row_schema(meta['factor_names'])
    files = [folder / RUNS_FILE] if (folder / RUNS_FILE).is_file() else []
    files += sorted((folder / PARTS_DIR).glob('*.parquet'))
    tables = []
    for path in files:
        try:
            tables.append(pq.read_table(path, schema=schema))
        except (OSError, pa.ArrowException) as exc:
            raise StoreError(f'cannot read {path}: {exc}') from exc
    if not tables:
        return schema.empty_table()
    table = pa.concat_tables(tables)
    keys = zip(table['draw'].to_pylist(), table['controller'].to_pylist(), strict=True)
    last: dict[tuple[int, str], int] = {}
    for i, key in enumerate(keys):
        last[key] = i
    order = {c: i for i, c in enumerate(meta['controllers'])}
    chosen = sorted(last.items(), key=lambda kv: (kv[0][0], order.get(kv[0][1], 99)))
    return table.take([i for _key, i in chosen])


class ResultStore:
    """Writes the rows of one campaign into its folder (see the module docstring)."""

    def __init__(self, folder: str | Path, campaign: Campaign, draws: Sequence[Draw]) -> None:
        self.folder = Path(folder)
        self.campaign = campaign
        self.draws = draws
        self.schema = row_schema(campaign.factor_names)
        self._parts = self.folder / PARTS_DIR
        self._lock_fd: int | None = None

    def open(self, resume: bool, versions: dict[str, str]) -> set[Key]:
        """Lock and prepare the folder; returns the keys already recorded (to skip)."""
        self._lock()
        try:
            return self._prepare(resume, versions)
        except BaseException:
            self.close()
            raise

    def _lock(self) -> None:
        """Hold ``DIR/.lock`` (flock) while this process runs: one campaign per folder.

        The kernel drops the lock when the process ends, however it ends, so a killed campaign
        never blocks its ``--resume``.
        """
        self.folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.folder / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 32).decode(errors='replace').strip() or '?'
            os.close(fd)
            raise StoreError(
                f'{self.folder} is in use by another ehs_campaign run (pid {holder}): let it '
                'finish or stop it first'
            ) from None
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        self._lock_fd = fd

    def close(self) -> None:
        """Release the folder's lock."""
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None

    def _prepare(self, resume: bool, versions: dict[str, str]) -> set[Key]:
        meta_path = self.folder / META_FILE
        h = self.campaign.hash
        if meta_path.is_file():
            meta = read_meta(self.folder)
            if meta.get('hash') != h:
                raise StoreError(
                    f'{self.folder} holds campaign {meta.get("name")!r} with hash '
                    f'{meta.get("hash")}, not this one ({h}): choose another --out'
                )
            done = {(h, d, c) for d, c in self._recorded()}
            if done and not resume:
                raise StoreError(
                    f'{self.folder} already holds {len(done)} runs of this campaign: '
                    'add --resume to continue it, or choose another --out'
                )
            return done
        if any(p.name != LOCK_FILE for p in self.folder.iterdir()):
            raise StoreError(f'{self.folder} is not empty and holds no campaign')
        _write_json(meta_path, self._meta(versions))
        return set()

    def _recorded(self) -> Iterable[tuple[int, str]]:
        table = read_rows(self.folder)
        return zip(table['draw'].to_pylist(), table['controller'].to_pylist(), strict=True)

    def _meta(self, versions: dict[str, str]) -> dict[str, Any]:
        c = self.campaign
        return {
            'name': c.name,
            'description': c.description,
            'hash': c.hash,
            'source': c.source,
            'created_utc': time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime()),
            'controllers': list(c.controllers),
            'method': c.method,
            'divergence_bound': c.divergence_bound,
            'scenario': c.scenario.name,
            'factor_names': list(c.factor_names),
            'factors': {
                f.name: {**f.as_dict(), 'unit': f.target.unit, 'label': f.target.label}
                for f in c.factors
            },
            'draws': [
                {'draw': d.index, 'oat_factor': d.oat_factor, **dict(d.values)} for d in self.draws
            ],
            'identity': c.identity(),
            'versions': versions,
        }

    def append(self, row: Row) -> None:
        """Write one finished run (see :meth:`append_rows`)."""
        self.append_rows([row])

    def append_rows(self, rows: Sequence[Row]) -> None:
        """Write finished runs as one part (atomically: a temporary file renamed into place)."""
        if not rows:
            return
        self._parts.mkdir(exist_ok=True)
        table = pa.Table.from_pylist(list(rows), schema=self.schema)
        first, last = rows[0], rows[-1]
        name = f'{first["draw"]:06d}-{first["controller"]}'
        if len(rows) > 1:
            name += f'-{last["draw"]:06d}-{last["controller"]}-{len(rows)}'
        tmp = self._parts / f'.{name}.tmp'
        pq.write_table(table, tmp)
        os.replace(tmp, self._parts / f'{name}.parquet')

    def compact(self) -> Path:
        """Merge every row into ``runs.parquet`` and remove the parts."""
        table = read_rows(self.folder)
        tmp = self.folder / f'.{RUNS_FILE}.tmp'
        pq.write_table(table, tmp)
        os.replace(tmp, self.folder / RUNS_FILE)
        for path in self._parts.glob('*.parquet'):
            path.unlink(missing_ok=True)
        return self.folder / RUNS_FILE
