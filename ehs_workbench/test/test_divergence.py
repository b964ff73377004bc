# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""A run that diverges says so everywhere: ``ehs_offline``, the figures, the campaigns.

The run is the issue's: the installed case 2 at T = 2 ms (``period: 2.0e-3``), where the
proposed controller with the paper's gains diverges (before the fix ``ehs_offline`` printed
its Me with about 300 digits and its peak |u| as 1.7e155 V, and exited 0). The baselines stay
on the sine. The expectations come from the scenario (its sine's travel is 2 x π/4 rad, the
run starts at rest on the reference) and from the run's own arrays, not from the reporting
code: the rule (:func:`ehs_workbench.metrics.run_outcome`) is checked sample by sample here.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml

from ehs_workbench import offline
from ehs_workbench.campaign.cli import main as campaign_main
from ehs_workbench.campaign.store import read_rows
from ehs_workbench.metrics import METRIC_KEYS, run_outcome
from ehs_workbench.plot_style import figure_style
from ehs_workbench.plots import draw
from ehs_workbench.report import format_study
from ehs_workbench.scenario import Scenario, load_scenario, scenarios_dir

CONTROLLERS = ('proposed', 'deso_bc', 'seso_bc')
#: What the figures' axes may reach [rad; V]: the runs' size before the divergence.
Y_LIMIT = {'tracking': 10.0, 'error': 10.0, 'input': 1e8}
#: The rule's bound for case 2: 0.5 rad beyond the sine's travel (2 x π/4), no initial error.
BOUND = 0.5 + 2.0 * math.pi / 4.0


def case2_at_2ms(folder: Path, duration: float | None = None) -> Path:
    """The installed case2.yaml with ``period: 2.0e-3`` (and ``duration``), in ``folder``."""
    text = (scenarios_dir() / 'case2.yaml').read_text(encoding='utf-8')
    assert 'period: 1.0e-3' in text
    text = text.replace('period: 1.0e-3', 'period: 2.0e-3')
    if duration is not None:
        assert 'duration: 10.0' in text
        text = text.replace('duration: 10.0', f'duration: {duration}')
    path = folder / 'case2_2ms.yaml'
    path.write_text(text, encoding='utf-8')
    return path


@pytest.fixture(scope='module')
def study(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """``ehs_offline --scenario case2_2ms.yaml --controller all --json …``, in-process."""
    folder = tmp_path_factory.mktemp('diverge')
    path = case2_at_2ms(folder)
    out = folder / 'offline.json'
    captured: dict = {}
    real_run_study = offline.run_study

    def spy(*args, **kwargs):
        records, doc = real_run_study(*args, **kwargs)
        captured['records'] = records
        return records, doc

    text, err = io.StringIO(), io.StringIO()
    with (
        pytest.MonkeyPatch.context() as mp,
        contextlib.redirect_stdout(text),
        contextlib.redirect_stderr(err),
    ):
        mp.setattr(offline, 'run_study', spy)
        rc = offline.main(['--scenario', str(path), '--controller', 'all', '--json', str(out)])
    return {
        'rc': rc,
        'doc': json.loads(out.read_text(encoding='utf-8')),
        'text': text.getvalue(),
        'err': err.getvalue(),
        'records': captured['records']['case2'],
        'path': path,
    }


def _first_beyond(signals: dict[str, np.ndarray]) -> int | None:
    """Index of the first sample with |x1 - x1d| > BOUND or a non-finite state/command."""
    with np.errstate(invalid='ignore', over='ignore'):
        bad = ~(np.abs(signals['x1'] - signals['x1d']) <= BOUND)
    for name in ('x2', 'x3', 'u', 'u_applied'):
        bad |= ~np.isfinite(signals[name])
    hits = np.flatnonzero(bad)
    return int(hits[0]) if hits.size else None


def test_the_proposed_controller_diverges_and_ehs_offline_exits_6(study):
    assert study['rc'] == offline.EXIT_DIVERGED == 6
    record = study['records']['proposed']
    # The run: the command really blew up (the raw figure is hundreds of decades).
    assert record.metrics['peak_u'] > 1e100
    k = _first_beyond(record.signals)
    assert k is not None
    assert k > 0
    result = study['doc']['case2']['proposed']
    assert result['outcome'] == 'diverged'
    assert result['diverged_at'] == pytest.approx(k * 2.0e-3, abs=1e-12)
    assert 0.0 < result['diverged_at'] < 10.0
    assert f'case2 / proposed diverged at t = {k * 2.0e-3:.3f} s' in study['err']


def test_the_baselines_do_not_diverge_and_keep_their_numbers(study):
    for controller in ('deso_bc', 'seso_bc'):
        record = study['records'][controller]
        assert _first_beyond(record.signals) is None, controller
        result = study['doc']['case2'][controller]
        assert result['outcome'] == 'ok'
        assert result['diverged_at'] is None
        for key in METRIC_KEYS:
            assert isinstance(result[key], float), (controller, key)
            assert result[key] == pytest.approx(record.metrics[key], rel=1e-12), key
        assert result['Me'] < 0.05  # [rad]: tracking the sine, not wandering off


def test_the_json_has_no_figures_of_the_diverged_run(study):
    result = study['doc']['case2']['proposed']
    for key in METRIC_KEYS:
        assert result[key] is None, key
    assert result['samples'] == 5000  # the counters stay
    assert result['funnel_violations'] > 0


def test_every_table_says_diverged_with_the_time_and_no_long_number(study):
    text = study['text']
    at = study['doc']['case2']['proposed']['diverged_at']
    rows = [line for line in text.splitlines() if line.startswith('Proposed')]
    assert rows == [f'Proposed   diverged at t = {at:.3f} s'] * 2, text
    assert not re.search(r'\d{18}', text), 'a number printed beyond what a float holds'
    assert 'e+' not in text  # the baselines' figures are of ordinary size
    for label, controller in (('DESO-BC', 'deso_bc'), ('SESO-BC', 'seso_bc')):
        row = next(line for line in text.splitlines() if line.startswith(label))
        me = study['doc']['case2'][controller]['Me'] / 1e-4
        assert f'{me:8.4f}' in row, row
    assert 'ratios to Proposed' not in text  # no ratio to a diverged run


def test_a_huge_figure_of_a_run_that_did_not_diverge_is_printed_with_an_exponent():
    result = {key: 1.0e-5 for key in METRIC_KEYS}
    result.update(peak_u=1.7e155, Me_raw=3.0e290, funnel_violations=0)
    text = format_study({'my_case': {'deso_bc': result}})
    assert '1.7e+155' in text
    assert '3e+294' in text  # 3e290 rad in units of 1e-4 rad
    assert not re.search(r'\d{18}', text)


@dataclass
class _Run:
    path: Path
    scenario: Scenario
    controller: str
    signals: dict[str, np.ndarray]


def test_the_figures_mark_the_divergence_and_do_not_draw_it(study):
    scenario = load_scenario(study['path'])
    runs = []
    for controller in CONTROLLERS:
        signals = dict(study['records'][controller].signals)
        signals['planned'] = signals['x1d'] if controller == 'proposed' else signals['r'] * np.nan
        runs.append(_Run(Path(f'case2_{controller}'), scenario, controller, signals))
    at = study['doc']['case2']['proposed']['diverged_at']
    proposed = study['records']['proposed'].signals
    before = proposed['t'] < at - 1e-9
    with figure_style():
        for kind in ('tracking', 'error', 'input'):
            fig = draw(kind, runs)
            marks = [ln for ax in fig.axes for ln in ax.lines if ln.get_gid() == 'diverged']
            assert len(marks) == len(fig.axes), kind
            assert all(float(ln.get_xdata()[0]) == at for ln in marks)
            legend = [t.get_text() for t in fig.legends[0].get_texts()]
            assert any(t.startswith('Proposed (diverged)') for t in legend), legend
            title = fig.legends[0].get_title().get_text()
            assert title.endswith(f'\nProposed diverged at t = {at:.3f} s'), title
            for ax in fig.axes:  # no axis reaches out to the diverged values
                assert max(abs(v) for v in ax.get_ylim()) < Y_LIMIT[kind], (kind, ax.get_ylim())
            if kind == 'input':
                (line,) = [ln for ln in fig.axes[0].lines if ln.get_label().startswith('Prop')]
                y = np.asarray(line.get_ydata(), dtype=float)
                assert not np.isfinite(y[~before]).any()
                np.testing.assert_array_equal(y[before], proposed['u'][before])


CAMPAIGN_SCENARIO_DURATION = 1.0  # [s]: the proposed controller diverges at 0.678 s


def test_a_campaign_records_the_divergence_and_exits_0(tmp_path: Path):
    case2_at_2ms(tmp_path, duration=CAMPAIGN_SCENARIO_DURATION)
    campaign = {
        'campaign': {
            'name': 'diverging',
            'scenario': 'case2_2ms.yaml',
            'controllers': list(CONTROLLERS),
            'sampling': {'method': 'lhs', 'samples': 2, 'seed': 5},
            'factors': {'J': {'dist': 'uniform', 'percent': 1}},
        }
    }
    path = tmp_path / 'campaign.yaml'
    path.write_text(yaml.safe_dump(campaign), encoding='utf-8')
    out = tmp_path / 'out'
    code = campaign_main(['run', str(path), '--out', str(out), '--workers', '1', '--no-progress'])
    assert code == 0
    rows = read_rows(out).to_pylist()
    assert len(rows) == 6
    for row in rows:
        expected = 'diverged' if row['controller'] == 'proposed' else 'ok'
        assert row['outcome'] == expected, row
        assert row['failed'] == (expected != 'ok')
        if expected == 'ok':
            assert row['diverged_at'] is None
    for row in (r for r in rows if r['controller'] == 'proposed'):
        assert row['max_abs_eps1'] > 0.5  # the campaign's own bound (0.5 rad)
        # J within 1 % of the nominal run's (0.678 s by the single run's rule): on the
        # 2 ms grid, past the start and not after the state overflows (0.83 s)
        assert 0.6 <= row['diverged_at'] <= 0.83
        assert row['diverged_at'] / 2e-3 == pytest.approx(round(row['diverged_at'] / 2e-3))


def test_the_rule_is_the_campaigns(study):
    """The campaign's bound gives the same verdicts on these runs, at an earlier time."""
    for controller in CONTROLLERS:
        record = study['records'][controller]
        own = run_outcome(record.signals, controller, record.counters['funnel_violations'])
        campaign = run_outcome(
            record.signals, controller, record.counters['funnel_violations'], bound=0.5
        )
        assert own.outcome == campaign.outcome
        if own.diverged:
            assert campaign.diverged_at <= own.diverged_at
        else:
            assert campaign.max_abs_eps1 <= 0.5


def test_a_run_whose_plant_state_becomes_nan_ends_there_and_is_diverged():
    """SESO-BC on ``setpoints_capability``: its plant state becomes NaN, which the estimator
    refuses (before the fix: a ``ValueError`` traceback out of ``ehs_offline``, exit 1)."""
    scenario = load_scenario('setpoints_capability')
    record = offline.run_offline(scenario, 'seso_bc')
    s = record.signals
    np.testing.assert_allclose(s['t'], np.arange(scenario.samples) * 1e-3, rtol=0, atol=1e-12)
    blank = np.flatnonzero(np.isnan(s['x1']))
    assert blank.size
    assert np.isnan(s['u'][blank[0] :]).all()  # from the refused sample on, nothing
    assert np.isfinite(s['x1'][: blank[0]]).all()
    assert record.outcome is not None
    assert record.outcome.diverged
    assert record.outcome.diverged_at is not None
    assert record.outcome.diverged_at <= s['t'][blank[0]]
    assert record.result()['outcome'] == 'diverged'


def test_a_record_whose_error_left_the_funnel_is_left_funnel_whatever_the_controller_counted(
    tmp_path: Path,
):
    """A real-time record where the controller did not see every sample: its diagnostics
    say 0 violations, the record says |ε1| > ρ (it was 'max |e|/ρ 3.26, 0 violations')."""
    from ehs_workbench.analyze import run_result
    from ehs_workbench.bag.run import BagRun

    scenario = load_scenario(case2_at_2ms(tmp_path, duration=1.0))
    t = np.arange(1000) * 1e-3
    rho = np.full(t.size, 1e-3)
    x1d = np.zeros(t.size)
    x1 = np.where((t > 0.5) & (t < 0.51), 2e-3, 0.0)  # |ε1|/ρ = 2 for 10 samples
    signals = {'t': t, 'x1': x1, 'x1d': x1d, 'r': x1d, 'u': np.zeros(t.size), 'rho_paper': rho}
    run = BagRun(tmp_path, scenario, 'proposed', signals, counters={'funnel_violations': 0})
    result = run_result(run)
    assert result['funnel_max_ratio'] == pytest.approx(2.0)
    assert result['outcome'] == 'left_funnel'
    held = {**signals, 'x1': x1 * 0.25}  # 0.5 of ρ: held
    assert run_result(BagRun(tmp_path, scenario, 'proposed', held))['outcome'] == 'ok'
    assert run_result(BagRun(tmp_path, scenario, 'deso_bc', signals))['outcome'] == 'ok'
