# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""ehs_analyze on bags of offline runs: the offline metrics, the figures, ehs_study's runs.

An offline run (:func:`ehs_workbench.offline.run_offline`) is written as the bag the node
graph would record (:func:`ehs_workbench.bag.offline.write_offline_bag`: the messages each node
publishes, CDR-serialized, log time = stamp); the analyzer reading that bag must find the
offline run's signals and metrics. No ROS process is started.
"""

from __future__ import annotations

import json
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from matplotlib.image import imread

from ehs_bringup import study
from ehs_runtime.version import EHS_PACKAGES
from ehs_workbench import analyze as analyze_cli
from ehs_workbench.analyze import study_document
from ehs_workbench.bag.errors import BagFormatError
from ehs_workbench.bag.offline import write_offline_bag
from ehs_workbench.bag.reader import find_bags
from ehs_workbench.bag.run import load_run
from ehs_workbench.metrics import METRIC_KEYS
from ehs_workbench.offline import RUN_FIELDS, run_offline
from ehs_workbench.plots import FIGURES, FORMATS, plot_runs
from ehs_workbench.scenario import load_scenario, scenarios_dir

RUNS = (('case1', 'proposed'), ('case1', 'deso_bc'), ('case1', 'seso_bc'), ('case2', 'proposed'))
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope='module')
def offline_bags(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Full-length offline runs and their bags (module-wide: they take a few seconds)."""
    folder = tmp_path_factory.mktemp('bags')
    out = {}
    for name, controller in RUNS:
        scenario = load_scenario(name)
        record = run_offline(scenario, controller)
        bag = folder / f'{name}_{controller}_20260101-000000'
        write_offline_bag(record, scenario, bag)
        out[name, controller] = (record, bag)
    return out


@pytest.fixture(scope='module')
def runs(offline_bags) -> dict:
    return {key: load_run(bag) for key, (_record, bag) in offline_bags.items()}


def test_signals_read_from_the_bag_are_the_offline_arrays(offline_bags, runs):
    for (name, controller), (record, _bag) in offline_bags.items():
        run = runs[name, controller]
        assert run.scenario.name == name
        assert run.controller == controller
        assert run.samples_missing == 0
        for field in RUN_FIELDS:
            np.testing.assert_array_equal(run.signals[field], record.signals[field], field)


def test_analyzer_metrics_equal_the_offline_metrics(offline_bags, runs):
    doc = study_document(list(runs.values()))
    for (name, controller), (record, _bag) in offline_bags.items():
        ours = doc[name][controller]
        for key in METRIC_KEYS:
            assert ours[key] == pytest.approx(record.metrics[key], rel=1e-12, abs=1e-15), key
        for key, value in record.counters.items():
            assert ours[key] == value, key  # from the bag's /diagnostics
    assert list(doc['case1']) == ['proposed', 'deso_bc', 'seso_bc']


def test_cli_prints_the_paper_tables_and_writes_the_offline_schema(
    offline_bags, tmp_path: Path, capsys
):
    folder = next(iter(offline_bags.values()))[1].parent
    out = tmp_path / 'from_bags.json'
    assert analyze_cli.main([str(folder), '--json', str(out), '--quiet']) == 0
    text = capsys.readouterr().out
    assert '== case1: tracking error in 1e-4 rad (ours | paper | ours/paper) ==' in text
    assert '== case2' in text
    assert 'Proposed' in text
    assert 'SESO-BC' in text
    assert 'ratios to Proposed' in text
    doc = json.loads(out.read_text())
    offline_keys = set(
        run_offline(replace(load_scenario('case1'), duration=0.01), 'proposed').result()
    )
    for name, controller in RUNS:
        assert offline_keys <= set(doc[name][controller])
    assert doc['meta']['source'] == 'bags'
    assert doc['meta']['bags']['case1']['proposed'].endswith('case1_proposed_20260101-000000')


def test_figures_exist_and_are_not_blank(runs, tmp_path: Path):
    files = plot_runs(list(runs.values()), tmp_path / 'figures')
    expected = {
        f'{name}_{kind}.{fmt}'
        for name in ('case1', 'case2')
        for kind in FIGURES
        for fmt in FORMATS
    }
    assert {f.name for f in files} == expected
    for path in (f for f in files if f.suffix == '.png'):
        assert path.stat().st_size > 20_000, path
        image = imread(path)
        assert image.ndim == 3
        assert float(np.var(image[..., :3])) > 1e-3, f'{path.name} looks blank'
        # lines were drawn: a good share of pixels are neither white nor background
        not_white = np.mean(np.any(image[..., :3] < 0.9, axis=-1))
        assert not_white > 0.01, path.name


def test_missing_or_unfinished_bags_are_clear_errors(tmp_path: Path, capsys):
    with pytest.raises(BagFormatError, match='no such bag'):
        find_bags([tmp_path / 'nope'])
    (tmp_path / 'cut').mkdir()
    (tmp_path / 'cut' / 'cut_0.mcap').write_bytes(b'\x89MCAP0\r\n')
    with pytest.raises(BagFormatError, match='ehs_bag_recover'):
        load_run(tmp_path / 'cut')
    assert analyze_cli.main([str(tmp_path / 'cut')]) == 2
    assert 'ehs_bag_recover' in capsys.readouterr().err


def test_a_folder_with_an_unfinished_bag_analyses_the_others(offline_bags, tmp_path, capsys):
    import shutil

    _record, good = offline_bags['case2', 'proposed']
    shutil.copytree(good, tmp_path / good.name)
    (tmp_path / 'cut').mkdir()
    (tmp_path / 'cut' / 'cut_0.mcap').write_bytes(b'\x89MCAP0\r\n')
    assert analyze_cli.main([str(tmp_path), '--quiet']) == 1
    captured = capsys.readouterr()
    assert '== case2' in captured.out
    assert 'ehs_bag_recover' in captured.err


_FAKE_LAUNCHER = '''
# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Stand-in for ehs_launch: writes the offline run's bag; seso_bc fails."""
import argparse
import sys
from dataclasses import replace
from pathlib import Path

from ehs_workbench.bag.offline import write_offline_bag
from ehs_workbench.offline import run_offline
from ehs_workbench.scenario import load_scenario, scenarios_dir

p = argparse.ArgumentParser()
for flag in ('--scenario', '--controller', '--bag-dir', '--bag-name', '--duration'):
    p.add_argument(flag)
p.add_argument('--compose', action='store_true')
a = p.parse_args()
print('[ehs_launch] t =  0.500 / 1.000 s (1000 steps/s)', file=sys.stderr, flush=True)
if a.controller == 'seso_bc':
    print('[ehs_launch] node controller died with code 1: stopping the rest', flush=True)
    sys.exit(3)
scenario = replace(load_scenario(a.scenario), duration=float(a.duration))
bag = Path(a.bag_dir) / a.bag_name
record = run_offline(scenario, a.controller)
write_offline_bag(record, scenario, bag)
print('[ehs_launch] scenario complete', flush=True)
sys.exit(6 if record.outcome.diverged else 0)  # as ehs_launch: 6 for a diverged run
'''


def test_study_runs_every_case_reports_the_failed_one_and_analyses_the_rest(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
):
    (tmp_path / 'fake_launcher.py').write_text(textwrap.dedent(_FAKE_LAUNCHER).lstrip())
    paths = [str(tmp_path)] + [str(REPO / pkg) for pkg in EHS_PACKAGES]
    monkeypatch.setenv('PYTHONPATH', ':'.join([*paths, *sys.path]))
    code = study.main(
        [
            '--bag-dir',
            str(tmp_path / 'bags'),
            '--plots',
            str(tmp_path / 'figures'),
            '--json',
            str(tmp_path / 'study.json'),
            '--duration',
            '1.0',
            '--launcher',
            'fake_launcher',
        ]
    )
    captured = capsys.readouterr()
    assert code == 1, captured.err
    # Progress of each run is forwarded with its prefix; the failure is named at the end.
    assert '[study 1/6 case1/proposed] [ehs_launch] t =  0.500' in captured.err
    assert '[study 6/6 case2/seso_bc]' in captured.err
    assert 'run 3/6 FAILED (ehs_launch exited with code 3)' in captured.err
    assert '2 of 6 runs failed' in captured.err
    # The four good runs were analysed: tables, JSON, figures.
    assert '== case1' in captured.out
    assert '== case2' in captured.out
    doc = json.loads((tmp_path / 'study.json').read_text())
    assert set(doc['case1']) == {'proposed', 'deso_bc'}
    assert set(doc['case2']) == {'proposed', 'deso_bc'}
    assert doc['case1']['proposed']['samples'] == 1000
    assert doc['case1']['proposed']['samples_missing'] == 0
    failed = {(f['scenario'], f['controller']) for f in doc['meta']['failed_runs']}
    assert failed == {('case1', 'seso_bc'), ('case2', 'seso_bc')}
    for fmt in FORMATS:
        assert len(list((tmp_path / 'figures').glob(f'*.{fmt}'))) == 2 * len(FIGURES), fmt
    assert len(list((tmp_path / 'bags').iterdir())) == 4


#: Case 2 at T = 2 ms is cut to this [s]: the proposed controller diverges before it.
DIVERGING_DURATION = 1.0


def _case2_at_2ms(folder: Path) -> Path:
    """The installed case 2 at ``period: 2.0e-3`` (the proposed controller diverges)."""
    doc = yaml.safe_load((scenarios_dir() / 'case2.yaml').read_text(encoding='utf-8'))
    doc['scenario'].update(name='case2_2ms', period=2.0e-3, duration=DIVERGING_DURATION)
    doc['scenario']['metrics'] = {'windows': [[0.2, DIVERGING_DURATION]]}
    path = folder / 'case2_2ms.yaml'
    path.write_text(yaml.safe_dump(doc), encoding='utf-8')
    return path


def test_a_bag_of_a_diverged_run_says_when_and_exits_6(tmp_path: Path, capsys):
    scenario = load_scenario(_case2_at_2ms(tmp_path))
    records = {}
    for controller in ('proposed', 'deso_bc'):
        records[controller] = run_offline(scenario, controller)
        bag = tmp_path / 'bags' / f'case2_2ms_{controller}_20260101-000000'
        write_offline_bag(records[controller], scenario, bag)
    at = records['proposed'].outcome.diverged_at  # the offline verdict on the same run
    assert at is not None
    assert 0.0 < at < DIVERGING_DURATION
    assert not records['deso_bc'].outcome.diverged
    out = tmp_path / 'from_bags.json'
    assert analyze_cli.main([str(tmp_path / 'bags'), '--json', str(out), '--quiet']) == 6
    captured = capsys.readouterr()
    rows = [line for line in captured.out.splitlines() if line.startswith('Proposed')]
    assert rows == [f'Proposed   diverged at t = {at:.3f} s'] * 2
    assert f'case2_2ms / proposed diverged at t = {at:.3f} s' in captured.err
    doc = json.loads(out.read_text())
    assert doc['case2_2ms']['proposed']['outcome'] == 'diverged'
    assert doc['case2_2ms']['proposed']['diverged_at'] == pytest.approx(at, abs=1e-9)
    assert doc['case2_2ms']['proposed']['Me'] is None
    assert doc['case2_2ms']['deso_bc']['outcome'] == 'ok'
    assert doc['case2_2ms']['deso_bc']['Me'] == pytest.approx(
        records['deso_bc'].metrics['Me'], rel=1e-12
    )


def test_study_reports_a_diverged_run_as_a_result_and_exits_6(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
):
    (tmp_path / 'fake_launcher.py').write_text(textwrap.dedent(_FAKE_LAUNCHER).lstrip())
    paths = [str(tmp_path)] + [str(REPO / pkg) for pkg in EHS_PACKAGES]
    monkeypatch.setenv('PYTHONPATH', ':'.join([*paths, *sys.path]))
    scenario = _case2_at_2ms(tmp_path)
    code = study.main(
        [
            *('--scenario', str(scenario), '--controller', 'proposed', '--controller', 'deso_bc'),
            *('--bag-dir', str(tmp_path / 'bags'), '--plots', str(tmp_path / 'figures')),
            *('--json', str(tmp_path / 'study.json'), '--duration', str(DIVERGING_DURATION)),
            *('--launcher', 'fake_launcher'),
        ]
    )
    captured = capsys.readouterr()
    assert code == 6, captured.err
    assert 'run 1/2 done (diverged)' in captured.err
    assert 'FAILED' not in captured.err
    doc = json.loads((tmp_path / 'study.json').read_text())
    assert doc['case2_2ms']['proposed']['outcome'] == 'diverged'
    assert doc['case2_2ms']['deso_bc']['outcome'] == 'ok'
    assert doc['meta']['failed_runs'] == []
    at = doc['case2_2ms']['proposed']['diverged_at']
    assert f'Proposed   diverged at t = {at:.3f} s' in captured.out


def test_a_bag_without_the_plants_duration_takes_the_run_length_from_custom_data(
    tmp_path: Path,
):
    """A real-time run on a board has no plant node to say how long it ran (a real-time plant
    runs until it is stopped: duration 0): ``ehs_launch --duration 0.3`` of the 10 s case 2
    is 300 samples by the recorder's ``duration`` entry, none missing, not 9700."""
    scenario = replace(load_scenario('case2'), duration=0.3)
    bag = tmp_path / 'case2_proposed_20260101-000000'
    write_offline_bag(run_offline(scenario, 'proposed'), scenario, bag)
    meta_path = bag / 'metadata.yaml'
    meta = yaml.safe_load(meta_path.read_text())
    custom = meta['rosbag2_bagfile_information']['custom_data']
    assert custom['duration'] == '0.3'  # an offline bag says it too
    assert '--duration 0.3' in custom['repeat']
    del custom['duration']
    assert '    duration: 0.3\n' in custom['params']
    custom['params'] = custom['params'].replace('    duration: 0.3\n', '    duration: 0.0\n')
    meta_path.write_text(yaml.safe_dump(meta))
    without = load_run(bag)
    assert without.scenario.duration == 10.0  # the scenario file's: nothing says otherwise
    assert without.samples_missing == 10_000 - 300
    custom['duration'] = '0.3'
    meta_path.write_text(yaml.safe_dump(meta))
    run = load_run(bag)
    assert run.scenario.duration == 0.3
    assert run.samples_missing == 0
    assert len(run.signals['t']) == 300
