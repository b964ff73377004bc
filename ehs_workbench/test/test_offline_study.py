# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The offline study (case 1 and case 2 × the three controllers) against the paper's results.

``ehs_offline`` runs once per module, in-process through :func:`ehs_workbench.offline.main` with
``--json``; every test reads that document (or the run records behind it).

What carries over from the paper (section 4, Tables 2 and 3), each checked on its own:

- **ordering**: the paper states that the proposed controller beats both baselines in every
  index (Me, μ, σ) in both cases; that SESO-BC is the worst it says in words for case 1 (the
  zooms of Fig. 5), and both tables show DESO-BC below SESO-BC in all six figures. So
  Proposed < DESO-BC < SESO-BC per metric and case: ours hold all 18 comparisons
  (docs/results.md);
- **ratios between controllers** (DESO-BC/Proposed, SESO-BC/Proposed, SESO-BC/DESO-BC, per
  metric and case) against the same ratio of the paper's tables: all three controllers run on
  one plant, so these carry over where the absolute level does not. Ours are 0.75-1.41× the
  paper's, except the two case-2 Me ratios to the proposed controller, 0.44× and 0.51×: its
  maximum is inflated by the tanh planner's chatter on the sine (docs/results.md; with
  ``law: sat`` they are of the paper's order). Tolerance: a factor 1.6 (the measured extremes
  with 13 % to spare), 2.5 for those two;
- **funnel**: the proposed controller stays inside ρ(t) in both cases; the baselines, which
  have no funnel, leave it at the case-1 step (the paper: they "violate the output tracking
  error constraint"; ours by a factor of about 200);
- **control effort** at the case-1 step: the baselines, without the planner, "must produce much
  higher control efforts" (Fig. 7): asserted as at least 100× the proposed controller's peak
  (ours: kilovolts against 6 V).

Not asserted, because they do not carry over (docs/results.md): the absolute level, 0.12-0.31×
the paper's for all three controllers alike (only recorded below, as 0.1-0.4×, so that a
change of level is noticed and documented); the baselines leaving the funnel in case 2 (the
paper's Fig. 12; ours stay inside, at 0.19 and 0.54 of ρ); the proposed controller's smallest
overshoot at the step (ours: DESO-BC 0.50 mrad below its 0.91 mrad, of which the tanh planner
itself makes 0.66 mrad).

No timing assertions here.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from ehs_controller.variants import PAPER_TABLES, VARIANTS
from ehs_workbench import offline
from ehs_workbench.metrics import METRIC_KEYS

CASES = ('case1', 'case2')
CONTROLLERS = ('proposed', 'deso_bc', 'seso_bc')
PAPER_KEYS = {'Me': 'me', 'mu': 'mu', 'sigma': 'sigma'}
COUNTER_KEYS = ('funnel_violations', 'plant_sqrt_clamps', 'valve_saturations', 'samples')


@pytest.fixture(scope='module')
def study(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """``ehs_offline --scenario all --controller all --json …`` run in-process, once.

    Returns the JSON document, the printed tables and the run records (captured from
    :func:`ehs_workbench.offline.run_study`, which ``main`` calls).
    """
    out = tmp_path_factory.mktemp('study') / 'offline.json'
    captured: dict = {}
    real_run_study = offline.run_study

    def spy(*args, **kwargs):
        records, doc = real_run_study(*args, **kwargs)
        captured['records'] = records
        return records, doc

    text = io.StringIO()
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(text):
        mp.setattr(offline, 'run_study', spy)
        rc = offline.main(
            ['--scenario', 'all', '--controller', 'all', '--json', str(out), '--quiet']
        )
    assert rc == 0
    return {
        'doc': json.loads(out.read_text(encoding='utf-8')),
        'text': text.getvalue(),
        'records': captured['records'],
    }


def test_json_has_the_offline_study_schema(study):
    doc = study['doc']
    assert list(doc) == [*CASES, 'meta']
    for case in CASES:
        assert list(doc[case]) == list(CONTROLLERS)
        for controller in CONTROLLERS:
            result = doc[case][controller]
            for key in (*METRIC_KEYS, *COUNTER_KEYS, 'wall_s'):
                assert key in result, (case, controller, key)
            for key in METRIC_KEYS:
                assert isinstance(result[key], float), (case, controller, key)
                assert math.isfinite(result[key]), (case, controller, key)
            assert result['samples'] == 10000
    meta = doc['meta']
    assert meta['source'] == 'offline'
    assert set(meta['scenarios']) == set(CASES)
    assert meta['units']['Me'] == 'rad'
    for key in ('created', 'git', 'python'):
        assert isinstance(meta[key], str), key
        assert meta[key], key


def test_printed_tables_show_ours_beside_the_paper(study):
    text = study['text']
    for case in CASES:
        assert f'== {case}: tracking error in 1e-4 rad (ours | paper | ours/paper) ==' in text
    for label in ('Proposed', 'DESO-BC', 'SESO-BC', 'ratios to Proposed'):
        assert label in text


@pytest.mark.parametrize('case', CASES)
@pytest.mark.parametrize('metric', ['Me', 'mu', 'sigma'])
def test_proposed_beats_deso_bc_beats_seso_bc(study, case, metric):
    runs = study['doc'][case]
    proposed, deso, seso = (runs[c][metric] for c in CONTROLLERS)
    assert proposed < deso < seso, (case, metric, proposed, deso, seso)


@pytest.mark.parametrize('case', CASES)
def test_proposed_error_stays_inside_funnel(study, case):
    result = study['doc'][case]['proposed']
    assert result['funnel_max_ratio'] < 1.0
    assert result['funnel_violations'] == 0


@pytest.mark.parametrize('baseline', ['deso_bc', 'seso_bc'])
def test_baselines_leave_the_papers_funnel_at_the_step(study, baseline):
    assert study['doc']['case1'][baseline]['funnel_max_ratio'] > 1.0


@pytest.mark.parametrize('baseline', ['deso_bc', 'seso_bc'])
def test_baselines_ask_much_more_effort_at_the_step(study, baseline):
    runs = study['doc']['case1']
    assert runs[baseline]['peak_u'] >= 100.0 * runs['proposed']['peak_u'], (
        runs[baseline]['peak_u'],
        runs['proposed']['peak_u'],
    )


#: How far our ratio between two controllers may be from the paper's (a factor either way).
RATIO_TOLERANCE = 1.6
#: Wider, for (case, metric, denominator): the proposed controller's case-2 maximum, inflated by
#: the tanh planner's chatter (module docstring).
RATIO_TOLERANCE_WIDER = {('case2', 'Me', 'proposed'): 2.5}
PAIRS = (('deso_bc', 'proposed'), ('seso_bc', 'proposed'), ('seso_bc', 'deso_bc'))


@pytest.mark.parametrize('case', CASES)
@pytest.mark.parametrize(('worse', 'better'), PAIRS)
def test_ratios_between_controllers_are_the_papers(study, case, worse, better):
    runs = study['doc'][case]
    paper = PAPER_TABLES[case]
    off = []
    for metric, field in PAPER_KEYS.items():
        ours = runs[worse][metric] / runs[better][metric]
        theirs = getattr(paper[worse], field) / getattr(paper[better], field)
        tolerance = RATIO_TOLERANCE_WIDER.get((case, metric, better), RATIO_TOLERANCE)
        if not 1.0 / tolerance <= ours / theirs <= tolerance:
            off.append(f'{metric}: ours {ours:.3f}, paper {theirs:.3f} (factor {tolerance})')
    assert not off, f'{case} {worse}/{better}: ' + '; '.join(off)


@pytest.mark.parametrize('case', CASES)
@pytest.mark.parametrize('controller', CONTROLLERS)
def test_level_below_the_papers_is_the_documented_one(study, case, controller):
    """A record, not the paper's claim: 0.12-0.31× Tables 2 and 3 (docs/results.md)."""
    ours = study['doc'][case][controller]
    paper = PAPER_TABLES[case][controller]
    for metric, field in PAPER_KEYS.items():
        ratio = ours[metric] / getattr(paper, field)
        assert 0.1 <= ratio <= 0.4, (case, controller, metric, ratio)


@pytest.mark.parametrize('case', CASES)
@pytest.mark.parametrize('controller', CONTROLLERS)
def test_every_command_is_finite(study, case, controller):
    record = study['records'][case][controller]
    assert np.isfinite(record.signals['u']).all()
    assert np.isfinite(record.signals['u_applied']).all()
    assert np.isfinite(record.signals['x1']).all()
    assert math.isfinite(study['doc'][case][controller]['peak_u'])


def test_json_equals_the_run_records(study):
    for case in CASES:
        for controller in CONTROLLERS:
            assert study['doc'][case][controller] == pytest.approx(
                study['records'][case][controller].result()
            )


SETPOINTS_YAML = """\
scenario:
  name: my_setpoints
  description: a user's sequence of setpoints
  duration: 2.0
  reference:
    type: sequence
    setpoints: [[0.2, 0.1], [1.0, -0.05]]
  planner: {bounds: capability}
  metrics:
    windows: [[0.7, 1.0], [1.5, 2.0]]
"""


def test_user_scenario_yaml_runs_and_is_keyed_by_its_name(tmp_path: Path):
    path = tmp_path / 'setpoints.yaml'
    path.write_text(SETPOINTS_YAML, encoding='utf-8')
    out = tmp_path / 'out.json'
    argv = ['--scenario', str(path), '--controller', 'proposed', '--json', str(out), '--quiet']
    assert offline.main(argv) == 0
    doc = json.loads(out.read_text(encoding='utf-8'))
    assert list(doc) == ['my_setpoints', 'meta']
    result = doc['my_setpoints']['proposed']
    assert result['samples'] == 2000
    assert doc['meta']['scenarios'] == {'my_setpoints': str(path)}
    for key in METRIC_KEYS:
        assert math.isfinite(result[key]), key
    assert result['funnel_max_ratio'] < 1.0
    assert result['Me_raw'] < 1e-3  # settled on each setpoint inside the windows


BAD_SCENARIOS = {
    'unknown_key': (
        'scenario:\n  name: bad\n  reference: {type: constant, value: 0.0}\n  gain: 3.0\n',
        'unknown scenario key(s): gain',
    ),
    'negative_duration': (
        'scenario:\n  name: bad\n  duration: -1.0\n  reference: {type: constant, value: 0.0}\n',
        'duration must be a positive number',
    ),
    'missing_reference': (
        'scenario:\n  name: bad\n  duration: 1.0\n',
        'needs a reference',
    ),
    'unknown_reference_type': (
        'scenario:\n  name: bad\n  duration: 0.01\n  reference: {type: ramp, slope: 1.0}\n',
        'reference type must be one of',
    ),
    'not_a_scenario': ('planner: {law: sat}\n', 'top-level key must be `scenario:`'),
}


@pytest.mark.parametrize('kind', sorted(BAD_SCENARIOS))
def test_bad_scenario_file_exits_2_with_a_clear_message(tmp_path: Path, capsys, kind):
    text, message = BAD_SCENARIOS[kind]
    path = tmp_path / f'{kind}.yaml'
    path.write_text(text, encoding='utf-8')
    assert offline.main(['--scenario', str(path), '--controller', 'proposed', '--quiet']) == 2
    err = capsys.readouterr().err
    assert err.startswith('ehs_offline: error: ')
    assert message in err
    assert 'Traceback' not in err


def test_missing_scenario_file_exits_2(tmp_path: Path, capsys):
    missing = tmp_path / 'nowhere.yaml'
    assert offline.main(['--scenario', str(missing), '--quiet']) == 2
    assert f'scenario file {missing} not found' in capsys.readouterr().err


def test_unknown_controller_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        offline.main(['--scenario', 'case1', '--controller', 'pid', '--quiet'])
    assert exc.value.code == 2
    assert "unknown controller 'pid'" in capsys.readouterr().err


def test_every_variant_is_in_the_study():
    assert tuple(VARIANTS) == CONTROLLERS


def test_a_scenarios_valve_null_offset_reaches_the_offline_plant_and_the_plant_node():
    """``true_model.valve_null_offset``: the offline loop's plant and the lockstep plant
    node's ``true_valve_null_offset`` both get it; the model fields go to the model."""
    from dataclasses import replace

    from ehs_workbench.node_params import node_parameters
    from ehs_workbench.scenario import load_scenario
    from ehs_workbench.setup_loop import build_loop

    scenario = replace(load_scenario('case2'), true_model={'J': 0.3, 'valve_null_offset': 0.15})
    parts = build_loop(scenario, 'proposed')
    assert parts.plant.valve.null_offset == 0.15
    assert parts.plant.params.J == 0.3
    plant = node_parameters(scenario, 'proposed')['plant']
    assert plant['true_valve_null_offset'] == 0.15
    assert plant['true_J'] == 0.3
