# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""``--overrides FILE``: a scenario fragment of gains (what ehs_tune writes as gains.yaml)
merged over the scenario, on ``ehs_offline`` and ``ehs_campaign run``.

The independent expectation of an override is the same value written into the scenario file
itself: both must give the same run, bit for bit, and a run other than without it. A bad file
is one line on stderr and exit 2, the same line a scenario file with that section gives.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
import yaml

from ehs_controller.params import load_controller_params
from ehs_runtime.config import load_model, load_yaml
from ehs_runtime.errors import ConfigError, ParameterError
from ehs_workbench import offline
from ehs_workbench.campaign import cli as campaign_cli
from ehs_workbench.campaign.spec import load_campaign
from ehs_workbench.campaign.store import read_rows
from ehs_workbench.node_params import node_parameters
from ehs_workbench.scenario import (
    OVERRIDE_SECTIONS,
    Scenario,
    load_overrides,
    with_model,
    with_overrides,
)

DURATION = 1.0
WINDOW = (0.2, 1.0)
#: Half the proposed controller's installed k1 (controller.yaml).
HALF_K1 = load_controller_params('proposed').k1 / 2.0
#: Columns of a campaign row that depend on where, when or under which hash it ran.
_PLACE = {'campaign', 'wall_s', 'worker'}

ShortCase2 = Callable[[Path, float, tuple[float, float]], Path]


def _write(path: Path, doc: Any) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(doc), encoding='utf-8')
    return path


def _gains(folder: Path, **sections: dict[str, Any]) -> Path:
    """``folder/gains.yaml`` holding ``scenario: {section: {...}}``."""
    return _write(folder / 'gains.yaml', {'scenario': sections})


def _written_in(scenario_file: Path, folder: Path, **sections: dict[str, Any]) -> Path:
    """A copy of ``scenario_file`` in ``folder`` (same file name, same scenario name) with
    ``sections`` written into its own sections key by key."""
    doc = load_yaml(scenario_file)
    for key, values in sections.items():
        doc['scenario'][key] = {**(doc['scenario'].get(key) or {}), **values}
    return _write(folder / scenario_file.name, doc)


def _offline(tmp: Path, scenario: Path, *extra: str) -> dict[str, Any]:
    """``ehs_offline --scenario S --controller proposed --json`` (exit 0): the run's result
    without its wall time."""
    out = tmp / f'run{len(list(tmp.glob("run*.json")))}.json'
    argv = ['--scenario', str(scenario), '--controller', 'proposed', '--quiet', '--json', str(out)]
    assert offline.main([*argv, *extra]) == 0
    doc = json.loads(out.read_text(encoding='utf-8'))
    (result,) = (runs['proposed'] for name, runs in doc.items() if name != 'meta')
    del result['wall_s']
    return result


@pytest.fixture
def short(tmp_path: Path, short_case2: ShortCase2) -> Path:
    return short_case2(tmp_path, DURATION, WINDOW)


def test_a_halved_k1_changes_the_run_exactly_as_that_k1_in_the_scenario_file(
    tmp_path: Path, short: Path, capsys
):
    gains = _gains(tmp_path / 'tune', controller={'k1': HALF_K1})
    written = _written_in(short, tmp_path / 'written', controller={'k1': HALF_K1})
    base = _offline(tmp_path, short)
    overridden = _offline(tmp_path, short, '--overrides', str(gains))
    assert overridden == _offline(tmp_path, written)
    assert overridden['outcome'] == base['outcome'] == 'ok'
    for metric in ('Me', 'mu', 'sigma', 'peak_u'):
        assert overridden[metric] != base[metric], metric
    assert capsys.readouterr().err.count('\n') == 3  # the three "wrote" lines, no error


def test_model_and_overrides_both_apply(tmp_path: Path, short: Path):
    rig = _write(tmp_path / 'rig.yaml', {'model': {**load_model().as_dict(), 'J': 0.25}})
    gains = _gains(tmp_path / 'tune', controller={'k1': HALF_K1}, observers={'omega1': 300.0})
    written = _written_in(short, tmp_path / 'written', observers={'omega1': 300.0})
    text = written.read_text(encoding='utf-8')
    doc = yaml.safe_load(text)
    doc['scenario'].update(nominal_model=str(rig), controller={'k1': HALF_K1})
    _write(written, doc)
    both = _offline(tmp_path, short, '--model', str(rig), '--overrides', str(gains))
    assert both == _offline(tmp_path, written)
    assert both != _offline(tmp_path, short, '--model', str(rig))
    assert both != _offline(tmp_path, short, '--overrides', str(gains))


def _scenario(**sections: dict[str, Any]) -> Scenario:
    return Scenario.from_mapping(
        {'name': 'merge', 'duration': 0.5, 'reference': {'type': 'step', 'time': 0.1}, **sections}
    )


def test_the_merge_keeps_the_scenarios_other_keys(tmp_path: Path):
    own: dict[str, dict[str, Any]] = {
        'controller': {'k2': 200.0, 'Tf': 2.0e-3},
        'observers': {'omega1': 400.0, 'substeps': 4},
        'planner': {'law': 'sat', 'a_max': 35.0},
    }
    scenario = _scenario(**own)
    gains = _gains(tmp_path, controller={'k1': 175.0, 'k2': 100.0}, observers={'omega2': 300.0})
    fragment = load_overrides(gains)
    assert fragment == {'controller': {'k1': 175.0, 'k2': 100.0}, 'observers': {'omega2': 300.0}}
    merged = with_overrides(scenario, gains)
    assert merged.controller == {'k1': 175.0, 'k2': 100.0, 'Tf': 2.0e-3}
    assert merged.observers == {'omega1': 400.0, 'substeps': 4, 'omega2': 300.0}
    assert merged.planner == own['planner']
    assert (scenario.controller, scenario.observers) == (own['controller'], own['observers'])
    for name in ('name', 'duration', 'period', 'reference', 'plant', 'disturbance', 'windows'):
        assert getattr(merged, name) == getattr(scenario, name), name
    assert with_overrides(scenario, None) is scenario
    assert scenario.with_overrides({}) == scenario
    assert OVERRIDE_SECTIONS == ('controller', 'observers', 'planner')


@pytest.mark.parametrize('fragment', [{'plant': {}}, {'controller': [1.0]}])
def test_with_overrides_refuses_what_is_no_override(fragment: dict):
    with pytest.raises(ParameterError, match=next(iter(fragment))):
        _scenario().with_overrides(fragment)


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
def test_the_node_parameters_carry_the_override(tmp_path: Path, mode: str):
    scenario = _scenario(controller={'k2': 200.0}, planner={'a_max': 35.0})
    gains = _gains(
        tmp_path,
        controller={'k1': 175.0},
        observers={'omega1': 300.0},
        planner={'a_min': -30.0},
    )
    rig = _write(tmp_path / 'rig.yaml', {'model': {**load_model().as_dict(), 'J': 0.25}})
    before = node_parameters(scenario, 'proposed', mode)
    both = with_overrides(with_model(scenario, rig), gains)
    for merged in (with_overrides(scenario, gains), both):
        params = node_parameters(merged, 'proposed', mode)
        assert params['controller']['k1'] == 175.0 != before['controller']['k1']
        assert params['controller']['k2'] == 200.0
        assert params['controller']['k3'] == before['controller']['k3']
        assert params['estimator']['omega1'] == 300.0 != before['estimator']['omega1']
        assert params['estimator']['omega2'] == before['estimator']['omega2']
        assert params['planner']['a_min'] == -30.0 != before['planner']['a_min']
        assert params['planner']['a_max'] == 35.0
        assert params['plant'] == before['plant']
    model_file = node_parameters(both, 'proposed', mode)['controller']['model_file']
    assert load_model(model_file).J == 0.25
    assert with_model(with_overrides(scenario, gains), rig) == both


#: Bad overrides files: (file's YAML, what the one error line must say). ``None``: the same
#: section written into the scenario file gives the line (today's check, in the cores).
BAD: dict[str, tuple[dict[str, Any], list[str] | None]] = {
    'top_level': ({'gains': {'controller': {'k1': 1.0}}}, ['gains.yaml', 'gains', 'scenario:']),
    'with_scenario': ({'scenario': {}, 'campaign': {}}, ['gains.yaml', 'campaign']),
    'empty': ({}, ['gains.yaml', 'scenario:', 'nothing']),
    'plant_section': ({'scenario': {'plant': {'substeps': 5}}}, ['gains.yaml', 'plant']),
    'duration': ({'scenario': {'duration': 2.0}}, ['gains.yaml', 'duration']),
    'not_a_mapping': ({'scenario': {'controller': [180.0]}}, ['gains.yaml', 'controller']),
    'scenario_a_list': ({'scenario': ['controller']}, ['gains.yaml', 'scenario']),
    'unknown_key': ({'scenario': {'controller': {'kk1': 180.0}}}, None),
    'negative_gain': ({'scenario': {'controller': {'k1': -180.0}}}, None),
    'negative_omega': ({'scenario': {'observers': {'omega1': -300.0}}}, None),
    'unknown_planner_key': ({'scenario': {'planner': {'jerk': 1.0}}}, None),
}


def _error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.endswith('\n'), err
    assert err.count('\n') == 1, err
    assert err.startswith('ehs_offline: error: '), err
    return err.rstrip('\n')


@pytest.mark.parametrize('case', sorted(BAD))
def test_a_bad_overrides_file_is_one_line_and_exit_2(
    tmp_path: Path, short: Path, case: str, capsys
):
    doc, words = BAD[case]
    gains = _write(tmp_path / 'gains.yaml', doc)
    argv = ['--scenario', str(short), '--controller', 'proposed', '--quiet']
    assert offline.main([*argv, '--overrides', str(gains)]) == 2
    line = _error_line(capsys)
    if words is None:  # the scenario file with the same section: today's line
        written = _written_in(short, tmp_path / 'written', **doc['scenario'])
        assert offline.main(['--scenario', str(written), *argv[2:]]) == 2
        assert line == _error_line(capsys)
    else:
        for word in words:
            assert word in line, (word, line)
        with pytest.raises(ConfigError):
            load_overrides(gains)


def test_a_missing_overrides_file_is_one_line_and_exit_2(tmp_path: Path, short: Path, capsys):
    missing = tmp_path / 'no_gains.yaml'
    assert offline.main(['--scenario', str(short), '--overrides', str(missing), '--quiet']) == 2
    assert 'no_gains.yaml' in _error_line(capsys)


def _campaign_file(folder: Path, scenario: Path) -> Path:
    doc = {
        'campaign': {
            'name': 'gains',
            'scenario': str(scenario),
            'controllers': ['proposed'],
            'sampling': {'method': 'lhs', 'samples': 1, 'seed': 5},
            'factors': {'J': {'dist': 'uniform', 'percent': 10}},
        }
    }
    return _write(folder / 'campaign.yaml', doc)


def test_the_campaign_hash_covers_the_overrides(tmp_path: Path, short: Path):
    campaign = load_campaign(_campaign_file(tmp_path, short))
    gains = _gains(tmp_path / 'tune', controller={'k1': HALF_K1})
    same = _gains(tmp_path / 'same', controller={})
    rig = _write(tmp_path / 'rig.yaml', {'model': {**load_model().as_dict(), 'J': 0.25}})

    def hash_of(scenario: Scenario) -> str:
        return replace(campaign, scenario=scenario).hash

    base = campaign.scenario
    hashes = {
        'base': campaign.hash,
        'overrides': hash_of(with_overrides(base, gains)),
        'model': hash_of(with_model(base, rig)),
        'both': hash_of(with_overrides(with_model(base, rig), gains)),
    }
    assert len(set(hashes.values())) == 4, hashes
    assert hash_of(with_overrides(base, same)) == campaign.hash  # nothing changed: same runs
    assert hash_of(with_overrides(base, gains)) == hashes['overrides']  # reproducible


def _campaign(*args: str) -> int:
    return campaign_cli.main(
        ['run', *args, '--workers', '1', '--engine', 'scalar', '--no-progress']
    )


def _rows(out: Path) -> list[dict[str, Any]]:
    rows = read_rows(out).to_pylist()
    return [{k: v for k, v in row.items() if k not in _PLACE} for row in rows]


def test_a_campaign_runs_the_overrides_and_resume_does_not_mix(
    tmp_path: Path, short: Path, capsys
):
    gains = _gains(tmp_path / 'tune', controller={'k1': HALF_K1})
    written = _written_in(short, tmp_path / 'written', controller={'k1': HALF_K1})
    plain = _campaign_file(tmp_path, short)
    assert _campaign(str(plain), '--out', str(tmp_path / 'base')) == 0
    assert _campaign(str(plain), '--out', str(tmp_path / 'ov'), '--overrides', str(gains)) == 0
    assert (
        _campaign(str(_campaign_file(written.parent, written)), '--out', str(tmp_path / 'w')) == 0
    )
    base, overridden = _rows(tmp_path / 'base'), _rows(tmp_path / 'ov')
    assert overridden == _rows(tmp_path / 'w')
    assert [r['outcome'] for r in overridden] == ['ok']
    assert overridden[0]['Me'] != base[0]['Me']
    capsys.readouterr()
    resumed = ['--out', str(tmp_path / 'base'), '--resume', '--overrides', str(gains)]
    assert _campaign(str(plain), *resumed) == 2
    err = capsys.readouterr().err
    assert 'ehs_campaign: error:' in err
    assert 'choose another --out' in err


@pytest.mark.parametrize('case', ['unknown_key', 'negative_gain', 'not_a_mapping'])
def test_a_bad_gain_stops_a_campaign_before_any_run(
    tmp_path: Path, short: Path, case: str, capsys
):
    gains = _write(tmp_path / 'gains.yaml', BAD[case][0])
    out = tmp_path / 'out'
    assert (
        _campaign(
            str(_campaign_file(tmp_path, short)), '--out', str(out), '--overrides', str(gains)
        )
        == 2
    )
    err = capsys.readouterr().err
    assert err.startswith('ehs_campaign: error: '), err
    assert err.count('\n') == 1, err
    assert not out.exists()
