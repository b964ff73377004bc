# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""``ehs_tune``: the tuning file, the search box, the score, and small tunings end to end.

Independent expectations: the paper's gains diverge at T = 2 ms on case 2 (the proposed
controller's command grows without bound: docs/tuning.md), so the starting gains hold on no
draw there; with a longer command filter (Tf of 2 to 4 ms) the paper's other gains hold on the
nominal plant (docs/tuning.md §3), so a search over such filters must end with gains that hold;
a box's corners map to its bounds.
"""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import pytest
import yaml

pytest.importorskip('numba')

from ehs_runtime.errors import ParameterError
from ehs_workbench.tune.cli import main
from ehs_workbench.tune.evaluate import INFEASIBLE, score
from ehs_workbench.tune.spec import Parameter, load_tune, overrides

SCENARIO = {
    'scenario': {
        'name': 'case2_2ms_short',
        'duration': 2.5,
        'period': 2.0e-3,
        'reference': {'type': 'sine', 'amplitude': math.pi / 4, 'frequency': math.pi / 2},
        'disturbance': {
            'enabled': True,
            'd1_amplitude': 500.0,
            'd1_frequency': math.pi / 2,
            'd2_amplitude': 5.0e5,
            'd2_frequency': math.pi / 2,
        },
        'metrics': {'windows': [[1.0, 2.5]]},
    }
}


def _tune_doc(**changes: object) -> dict:
    doc: dict = {
        'name': 'small',
        'scenario': 'short.yaml',
        'controller': 'proposed',
        'draws': {
            'sampling': {'method': 'lhs', 'samples': 3, 'seed': 5},
            'factors': {'J': {'dist': 'uniform', 'percent': 10}},
        },
        'held_out': {'samples': 6, 'seed': 6},
        'constraints': {'peak_u': 10.0},
        'optimiser': {'method': 'de', 'budget': 12, 'seed': 3},
        'parameters': {
            'controller.Tf': {'low': 1.5e-3, 'high': 4.0e-3, 'scale': 'log'},
            'observers.omega1': {'low': 300.0, 'high': 600.0},
        },
    }
    doc.update(changes)
    if doc['scenario'] == 'cap':
        doc['scenario'] = 'cap.yaml'
    return {'tune': doc}


def _sobol() -> dict:
    return {
        'sampling': {'method': 'sobol', 'samples': 4, 'seed': 5},
        'factors': {'J': {'dist': 'uniform', 'percent': 10}},
    }


def _write(folder: Path, doc: dict) -> Path:
    (folder / 'short.yaml').write_text(yaml.safe_dump(SCENARIO))
    capability = yaml.safe_load(yaml.safe_dump(SCENARIO))
    capability['scenario']['planner'] = {'bounds': 'capability'}
    (folder / 'cap.yaml').write_text(yaml.safe_dump(capability))
    path = folder / 'small.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


def test_the_shipped_tunings_load() -> None:
    spec = load_tune('retune_2ms')
    assert spec.scenario.period == 2.0e-3
    assert spec.start()['controller.k1'] == 350.0  # the paper's gain (controller.yaml)
    assert spec.held_out.samples >= 1000
    assert spec.peak_u == 10.0


def test_the_search_box() -> None:
    p = Parameter('controller', 'k1', 10.0, 1000.0, True, False, 350.0)
    assert p.value(0.0) == pytest.approx(10.0, rel=1e-15)
    assert p.value(1.0) == pytest.approx(1000.0, rel=1e-15)
    assert p.value(0.5) == pytest.approx(100.0, rel=1e-12)  # the geometric middle
    assert p.unit(p.value(0.3)) == pytest.approx(0.3, abs=1e-12)
    n = Parameter('observers', 'substeps', 1.0, 9.0, False, True, 5.0)
    assert n.value(0.5) == 5.0
    assert overrides((n,), {'observers.substeps': 7.0}) == {'observers': {'substeps': 7}}
    a = Parameter('planner', 'a_limit', 5.0, 80.0, False, False, 40.0)
    assert overrides((a,), {'planner.a_limit': 30.0}) == {
        'planner': {'a_max': 30.0, 'a_min': -30.0}
    }


def test_the_score_puts_every_feasible_candidate_first() -> None:
    assert score(1e-4, 8, 8) == pytest.approx(math.log(1e-4))
    assert score(1e3, 8, 8) < INFEASIBLE
    assert INFEASIBLE < score(1e-6, 7, 8) < score(1e-6, 6, 8)


@pytest.mark.parametrize(
    ('changes', 'words'),
    [
        ({'parameters': {'controller.rho0': {'low': 0.1, 'high': 1.0}}}, 'cannot be searched'),
        ({'parameters': {'controller.k1': {'low': 10.0, 'high': 5.0}}}, 'low < high'),
        ({'parameters': {}}, 'nothing to search'),
        ({'controller': 'pid'}, 'unknown controller'),
        ({'optimiser': {'method': 'anneal'}}, 'optimiser.method'),
        ({'held_out': {'samples': 4, 'seed': 5}}, 'must differ'),
        ({'objective': {'metric': 'rms'}}, 'objective.metric'),
        ({'colour': 'blue'}, 'unknown key'),
        ({'controller': ['proposed']}, 'unknown controller'),
        ({'draws': {**_sobol(), 'sampling': {'method': 'sobol', 'samples': 3}}}, 'power-of-two'),
        ({'held_out': {'samples': 30, 'seed': 6}, 'draws': _sobol()}, 'power-of-two'),
        (
            {'draws': {**_tune_doc()['tune']['draws'], 'outcome': {'divergence_bound': 0.0}}},
            'divergence_bound',
        ),
        (
            {'parameters': {'planner.a_limit': {'low': 5.0, 'high': 80.0}}, 'scenario': 'cap'},
            'the cores refuse',
        ),
    ],
)
def test_a_bad_tuning_file_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], changes: dict, words: str
) -> None:
    path = _write(tmp_path, _tune_doc(**changes))
    with pytest.raises(ParameterError, match=words):
        load_tune(path)
    assert main([str(path), '--out', str(tmp_path / 'out'), '--no-progress']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith('ehs_tune: error:')
    assert words in err[0]


def test_a_budget_below_the_first_generations_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path, _tune_doc())
    for method in ('de', 'cma'):
        if method == 'cma' and importlib.util.find_spec('cma') is None:
            continue
        out = tmp_path / method
        argv = [str(path), '--out', str(out), '--budget', '3', '--optimiser', method]
        assert main([*argv, '--workers', '1', '--no-progress']) == 2
        assert 'too small' in capsys.readouterr().err


def _report(folder: Path) -> dict:
    return json.loads((folder / 'report.json').read_text())


@pytest.mark.parametrize('method', ['de', 'cma'])
def test_a_small_tuning_finds_gains_that_hold_where_the_papers_diverge(
    tmp_path: Path, method: str
) -> None:
    if method == 'cma':
        pytest.importorskip('cma')
    path = _write(tmp_path, _tune_doc())
    out = tmp_path / method
    argv = [str(path), '--out', str(out), '--workers', '1', '--no-progress']
    assert main([*argv, '--optimiser', method]) == 0
    doc = _report(out)
    held = doc['held_out']
    assert held['start']['held'] == 0  # the paper's Tf = 1 ms diverges at T = 2 ms
    assert held['start']['outcomes'] == {'diverged': 6}
    assert held['tuned']['held'] == 6
    assert held['tuned']['peak_u_max'] <= 10.0
    assert 1.5e-3 <= doc['tuned']['controller.Tf'] <= 4.0e-3
    journal = (out / 'evaluations.jsonl').read_text().splitlines()
    assert 6 <= len(journal) <= 12  # within the budget (whole generations)
    gains = yaml.safe_load((out / 'gains.yaml').read_text())
    assert gains['scenario']['controller']['Tf'] == doc['tuned']['controller.Tf']
    params = yaml.safe_load((out / 'params.yaml').read_text())
    assert (
        params['/ehs/estimator']['ros__parameters']['omega1'] == doc['tuned']['observers.omega1']
    )
    assert (out / 'figures' / 'progress.png').is_file()


def test_the_same_seed_gives_the_same_search_and_resume_runs_nothing_again(
    tmp_path: Path,
) -> None:
    path = _write(tmp_path, _tune_doc())
    argv = [str(path), '--workers', '1', '--no-progress']
    assert main([*argv, '--out', str(tmp_path / 'a')]) == 0
    assert main([*argv, '--out', str(tmp_path / 'b')]) == 0
    a = (tmp_path / 'a' / 'evaluations.jsonl').read_text()
    assert a == (tmp_path / 'b' / 'evaluations.jsonl').read_text()
    # a finished tuning resumed: every candidate comes from the journal, the same gains
    assert main([*argv, '--out', str(tmp_path / 'a'), '--resume']) == 0
    assert (tmp_path / 'a' / 'evaluations.jsonl').read_text() == a
    assert _report(tmp_path / 'a')['tuned'] == _report(tmp_path / 'b')['tuned']
    # a used folder without --resume, and --resume of another tuning, are refused
    assert main([*argv, '--out', str(tmp_path / 'a')]) == 2
    assert main([*argv, '--out', str(tmp_path / 'a'), '--resume', '--seed', '9']) == 2


def test_a_tuning_on_a_dask_cluster_gives_the_local_search(tmp_path: Path) -> None:
    """--scheduler: the candidates run on the cluster's workers; the journal (every candidate
    and its score) is the local one's, the search being a pure function of its seed."""
    distributed = pytest.importorskip('distributed')
    path = _write(tmp_path, _tune_doc())
    argv = [str(path), '--no-progress']
    assert main([*argv, '--out', str(tmp_path / 'local'), '--workers', '1']) == 0
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        out = tmp_path / 'dask'
        assert main([*argv, '--out', str(out), '--scheduler', cluster.scheduler_address]) == 0
    local = (tmp_path / 'local' / 'evaluations.jsonl').read_text()
    assert (out / 'evaluations.jsonl').read_text() == local
