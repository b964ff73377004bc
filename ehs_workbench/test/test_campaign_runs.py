# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""``ehs_campaign`` end to end, as real processes: a local pool, a real Dask cluster on
127.0.0.1 (a scheduler and two workers started here, one of them killed mid-campaign), and a
campaign killed with SIGKILL then resumed. The same 24 runs (8 draws x 3 controllers of a
1 s case 2) must give the same rows every way (but wall time and worker).
"""

from __future__ import annotations

import fcntl
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml

from ehs_workbench.campaign.cli import main
from ehs_workbench.campaign.store import PARTS_DIR, read_meta, read_rows

DRAWS = 4
CONTROLLERS = ('proposed', 'deso_bc', 'seso_bc')
RUNS = DRAWS * len(CONTROLLERS)
#: Columns that depend on where and when a run ran, not on what it computed.
_PLACE = {'wall_s', 'worker'}

CAMPAIGN = {
    'campaign': {
        'name': 'small',
        'scenario': 'case2_short.yaml',
        'controllers': list(CONTROLLERS),
        'sampling': {'method': 'lhs', 'samples': DRAWS, 'seed': 11},
        'factors': {
            'J': {'dist': 'uniform', 'percent': 20},
            'beta_e': {'dist': 'uniform', 'percent': 20},
            'pressure_noise_std': {'dist': 'uniform', 'low': 0.0, 'high': 2.0e4},
        },
    }
}


def _cli(*args: str) -> list[str]:
    return [sys.executable, '-m', 'ehs_workbench.campaign.cli', *args]


def _start(cmd: list[str], log: Path) -> subprocess.Popen:
    with open(log, 'w') as out:
        return subprocess.Popen(
            cmd,
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )


def _wait_parts(out: Path, count: int, proc: subprocess.Popen, timeout: float = 120.0) -> int:
    """Wait until ``count`` runs are on disk (or the process ended); returns how many."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        parts = len(list((out / PARTS_DIR).glob('*.parquet'))) if (out / PARTS_DIR).is_dir() else 0
        if parts >= count or proc.poll() is not None:
            return parts
        time.sleep(0.02)
    raise AssertionError(f'no {count} runs in {out} within {timeout} s')


def _run_until(
    campaign_file: Path, out: Path, count: int, *args: str
) -> tuple[subprocess.Popen, int, list[str]]:
    """Start ``ehs_campaign run`` into ``out`` (log: ``out``.log); once ``count`` runs are on
    disk, return the process, its runs on disk and its command."""
    cmd = _cli('run', str(campaign_file), '--out', str(out), *args)
    proc = _start(cmd, out.with_suffix('.log'))
    try:
        return proc, _wait_parts(out, count, proc), cmd
    except BaseException:
        os.killpg(proc.pid, signal.SIGKILL)
        raise


def _content(out: Path) -> list[dict]:
    rows = read_rows(out).to_pylist()
    return [{k: v for k, v in r.items() if k not in _PLACE} for r in rows]


@pytest.fixture(scope='module')
def campaign_file(tmp_path_factory: pytest.TempPathFactory, short_case2) -> Path:
    folder = tmp_path_factory.mktemp('campaign')
    short_case2(folder, 1.0, (0.5, 1.0))
    path = folder / 'small.yaml'
    path.write_text(yaml.safe_dump(CAMPAIGN))
    return path


@pytest.fixture(scope='module')
def local_out(campaign_file: Path) -> Path:
    out = campaign_file.parent / 'local'
    done = subprocess.run(
        _cli('run', str(campaign_file), '--out', str(out), '--workers', '2'),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    return out


def test_local_campaign_records_every_paired_run(local_out: Path) -> None:
    meta = read_meta(local_out)
    rows = read_rows(local_out).to_pylist()
    assert [(r['draw'], r['controller']) for r in rows] == [
        (d, c) for d in range(DRAWS) for c in CONTROLLERS
    ]
    assert {r['campaign'] for r in rows} == {meta['hash']}
    assert not list((local_out / PARTS_DIR).glob('*.parquet'))  # merged into runs.parquet
    for r in rows:
        drawn = meta['draws'][r['draw']]
        assert (r['J'], r['beta_e']) == (drawn['J'], drawn['beta_e'])  # the same plant
        assert 0.16 <= r['J'] <= 0.24
        assert 5.6e8 <= r['beta_e'] <= 8.4e8
        assert r['sim_s'] == pytest.approx(1.0)
        assert r['samples'] == 1000
        assert r['outcome'] == 'ok'
        assert r['mu'] > 0.0
    # Two workers really ran: rows come from two processes.
    assert len({r['worker'] for r in rows}) == 2


def test_same_out_without_resume_is_refused(
    campaign_file: Path, local_out: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(['run', str(campaign_file), '--out', str(local_out)]) == 2
    assert 'add --resume' in capsys.readouterr().err


def test_a_folder_in_use_is_refused(
    campaign_file: Path, local_out: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with open(local_out / '.lock', 'w') as held:  # what a running campaign holds
        fcntl.flock(held, fcntl.LOCK_EX)
        assert main(['run', str(campaign_file), '--out', str(local_out), '--resume']) == 2
    assert 'in use by another ehs_campaign run' in capsys.readouterr().err


def test_resume_after_the_campaign_is_killed(
    campaign_file: Path, local_out: Path, tmp_path: Path
) -> None:
    out = tmp_path / 'killed'
    proc, parts, cmd = _run_until(campaign_file, out, 4, '--workers', '1')
    os.killpg(proc.pid, signal.SIGKILL)  # the campaign, its forkserver and its worker
    proc.wait(10)
    assert 4 <= parts < RUNS, out.with_suffix('.log').read_text()
    before = {(r['draw'], r['controller']): r['wall_s'] for r in read_rows(out).to_pylist()}
    assert len(before) >= 4
    done = subprocess.run([*cmd, '--resume'], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f'{len(before)} already done' in done.stderr
    after = read_rows(out).to_pylist()
    assert len(after) == RUNS
    # The runs recorded before the kill were kept, not run again.
    kept = {(r['draw'], r['controller']): r['wall_s'] for r in after}
    assert all(kept[k] == wall for k, wall in before.items())
    assert _content(out) == _content(local_out)


def test_a_killed_local_worker_costs_only_its_runs(
    campaign_file: Path, local_out: Path, tmp_path: Path
) -> None:
    out = tmp_path / 'worker_killed'
    proc, parts, _cmd = _run_until(campaign_file, out, 1, '--workers', '2')
    try:
        first = read_rows(out).to_pylist()[0]
        victim = int(first['worker'].rsplit(':', 1)[1])  # a pool worker of the campaign
        os.kill(victim, signal.SIGKILL)
        assert parts < RUNS
        assert proc.wait(300) == 0, out.with_suffix('.log').read_text()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    rows = read_rows(out).to_pylist()
    assert all(r['outcome'] == 'ok' for r in rows)
    # The broken pool was replaced: runs were left at the kill (parts < RUNS), and other
    # workers than the victim ran them (how many of the fresh workers got a run depends on
    # the machine's load: one may do them all)
    assert len({r['worker'] for r in rows}) >= 2
    assert len(rows) == RUNS
    assert _content(out) == _content(local_out)


@pytest.fixture
def dask_cluster(tmp_path: Path) -> Iterator[tuple[str, list[subprocess.Popen]]]:
    """A Dask scheduler and two single-threaded workers (no nanny) on 127.0.0.1."""
    file = tmp_path / 'scheduler.json'

    def dask(what: str, log_name: str, *args: str) -> subprocess.Popen:
        module = f'distributed.cli.dask_{what}'
        with open(tmp_path / f'{log_name}.log', 'w') as log:
            return subprocess.Popen(
                [sys.executable, '-m', module, '--host', '127.0.0.1', '--no-dashboard', *args],
                stdout=subprocess.DEVNULL,
                stderr=log,
            )

    procs = [dask('scheduler', 'scheduler', '--port', '0', '--scheduler-file', str(file))]
    deadline = time.monotonic() + 60
    while not file.is_file() and time.monotonic() < deadline:
        time.sleep(0.1)
    for i in range(2):
        procs.append(
            dask(
                'worker',
                f'worker{i}',
                '--scheduler-file',
                str(file),
                '--nthreads',
                '1',
                '--no-nanny',
            )
        )
    from distributed import Client

    with Client(scheduler_file=str(file), timeout='60s') as client:
        client.wait_for_workers(2, timeout=90)
        address = client.scheduler.address
    try:
        yield address, procs[1:]
    finally:
        for p in reversed(procs):  # nothing of theirs is worth keeping
            p.kill()
            p.wait(10)


def test_dask_cluster_with_a_killed_worker_gives_the_local_rows(
    campaign_file: Path, local_out: Path, dask_cluster, tmp_path: Path
) -> None:
    address, workers = dask_cluster
    assert address.startswith('tcp://127.0.0.1:')
    out = tmp_path / 'dask'
    proc, parts, _cmd = _run_until(campaign_file, out, 1, '--scheduler', address)
    try:
        workers[0].kill()  # SIGKILL mid-campaign: its runs in flight are lost and retried
        workers[0].wait(10)
        assert parts < RUNS
        assert proc.wait(300) == 0, out.with_suffix('.log').read_text()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    log = out.with_suffix('.log').read_text()
    assert '2 Dask workers' in log
    rows = read_rows(out).to_pylist()
    assert len(rows) == RUNS
    assert all(r['outcome'] == 'ok' for r in rows)
    killed = sum(r['worker'].endswith(f':{workers[0].pid}') for r in rows)
    assert killed <= parts + 2  # its later runs went to the survivor
    assert _content(out) == _content(local_out)


def test_the_batch_and_the_scalar_engine_write_the_same_rows(
    campaign_file: Path, tmp_path: Path
) -> None:
    """Without pressure noise every draw runs in the batch engine's kernel, and its rows are
    the scalar engine's: the same outcome and counters, every float within 1e-9 relative
    (the kernel's vmath.tanh parts from libm's by a few ulp; test_batch_engine.py); ``--json``
    says which engine ran how much."""
    pytest.importorskip('numba')
    spec = yaml.safe_load(yaml.safe_dump(CAMPAIGN))
    del spec['campaign']['factors']['pressure_noise_std']
    spec['campaign']['factors']['kt'] = {'dist': 'uniform', 'percent': 20}
    path = campaign_file.parent / 'noiseless.yaml'
    path.write_text(yaml.safe_dump(spec))
    content, summaries = {}, {}
    for engine in ('scalar', 'batch'):
        out, summary = tmp_path / engine, tmp_path / f'{engine}.json'
        args = ['run', str(path), '--out', str(out), '--workers', '1', '--no-progress']
        assert main([*args, '--engine', engine, '--json', str(summary)]) == 0
        content[engine] = _content(out)
        summaries[engine] = json.loads(summary.read_text())
    assert len(content['batch']) == RUNS
    assert all(r['outcome'] == 'ok' for r in content['batch'])
    for batch, scalar in zip(content['batch'], content['scalar'], strict=True):
        for key, value in scalar.items():
            if isinstance(value, float) and key not in ('wall_s',):
                assert batch[key] == pytest.approx(value, rel=1e-9, abs=0.0, nan_ok=True), key
            else:
                assert batch[key] == value, key
    for engine, doc in summaries.items():
        assert doc['engine'] == engine
        assert doc['runs'] == RUNS
        assert doc['simulated_s'] == pytest.approx(RUNS * 1.0)
        assert doc['wall_s'] > 0.0
    assert summaries['batch']['scalar_runs'] == 0
    assert summaries['scalar']['scalar_runs'] == RUNS
