# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Bad files are one clear line and exit 2, never a traceback (docs/reliability.md §4).

- scenario files: empty, malformed, binary, a list, nested too deeply, huge, a folder, an
  unknown key, NaN/inf values (``ehs_offline`` in process: exit 2, one line on stderr naming
  the file and what is wrong);
- the parameter YAML files of the model, the observers, the planner and the controller:
  malformed, binary, an unknown key, NaN (a ``ConfigError`` / ``ParameterError`` naming it);
- ``ehs_analyze`` on an empty folder, a file, a bag cut in half (with and without its
  ``metadata.yaml``), an empty ``.mcap`` and a foreign rosbag2 bag: exit 2, the bag named,
  and ``ehs_bag_recover`` suggested where salvaging makes sense.
"""

from __future__ import annotations

import math
import shutil
from dataclasses import replace
from pathlib import Path

import pytest
import yaml

from ehs_controller.params import load_controller_params
from ehs_observers.params import load_observer_params
from ehs_planner.config import load_planner_params
from ehs_runtime.config import MAX_YAML_BYTES, load_model
from ehs_runtime.errors import EhsError
from ehs_workbench import analyze as analyze_cli
from ehs_workbench import offline as offline_cli
from ehs_workbench.bag.offline import write_offline_bag
from ehs_workbench.offline import run_offline
from ehs_workbench.scenario import load_scenario, scenario_path


def _case1(**changes: object) -> str:
    data = yaml.safe_load(scenario_path('case1').read_text())
    data['scenario'].update(changes)
    return yaml.safe_dump(data)


SCENARIOS = {
    'empty': (b'', 'the top-level key must be `scenario:`'),
    'malformed': (b'scenario: [1, 2\n', 'is not valid YAML'),
    'binary': (bytes(range(256)) * 8, 'is not UTF-8 text'),
    'list': (b'- 1\n- 2\n', 'must hold a mapping'),
    'deep': (b'scenario: ' + b'[' * 50_000 + b']' * 50_000 + b'\n', 'nested too deeply'),
    'huge': (b'# ' + b'x' * MAX_YAML_BYTES + b'\n', f'larger than {MAX_YAML_BYTES} bytes'),
    'unknown_key': (_case1(colour='red').encode(), 'unknown scenario key(s): colour'),
    'nan_duration': (_case1(duration=math.nan).encode(), 'duration must be'),
    'inf_duration': (_case1(duration=math.inf).encode(), 'duration must be'),
    'nan_period': (_case1(period=math.nan).encode(), 'period'),
}


@pytest.mark.parametrize('case', sorted(SCENARIOS))
def test_bad_scenario_file_is_one_clear_line_and_exit_2(tmp_path: Path, capsys, case: str):
    content, expected = SCENARIOS[case]
    path = tmp_path / f'{case}.yaml'
    path.write_bytes(content)
    assert offline_cli.main(['--scenario', str(path)]) == 2
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert str(path) in lines[0]
    assert expected in lines[0]


def test_a_folder_named_like_a_scenario_file_is_not_a_file(tmp_path: Path):
    (tmp_path / 'dir.yaml').mkdir()
    with pytest.raises(EhsError, match='is not a file'):
        load_scenario(tmp_path / 'dir.yaml')


LOADERS = {
    'model': (load_model, 'model', 'J'),
    'observers': (load_observer_params, 'observers', 'omega1'),
    'planner': (load_planner_params, 'planner', 'v_max'),
    'controller': (lambda p: load_controller_params('proposed', p), 'controller', 'k1'),
}


def _params_text(kind: str, key: str, value: object) -> str:
    if kind == 'controller':
        return yaml.safe_dump({'controller': {'common': {key: value}, 'proposed': {}}})
    if kind == 'model':  # every model parameter is required: the installed ones, one replaced
        return yaml.safe_dump({'model': {**load_model().as_dict(), key: value}})
    return yaml.safe_dump({kind: {key: value}})


@pytest.mark.parametrize('kind', sorted(LOADERS))
@pytest.mark.parametrize('fault', ['malformed', 'binary', 'unknown', 'nan', 'wrong_type'])
def test_bad_params_file_names_the_file_or_the_key(tmp_path: Path, kind: str, fault: str):
    load, _section, key = LOADERS[kind]
    path = tmp_path / f'{kind}.yaml'
    content = {
        'malformed': f'{kind}: {{{key}: [1\n',
        'binary': '',
        'unknown': _params_text(kind, 'no_such_key', 1.0),
        'nan': _params_text(kind, key, math.nan),
        'wrong_type': _params_text(kind, key, 'fast'),
    }[fault]
    if fault == 'binary':
        path.write_bytes(b'\xff\xfe\x00' * 100)
    else:
        path.write_text(content)
    with pytest.raises(EhsError) as caught:
        load(path)
    message = str(caught.value)
    assert '\n' not in message
    if fault in ('malformed', 'binary'):
        assert str(path) in message
    elif fault == 'unknown':
        assert 'no_such_key' in message
    else:
        assert message.startswith(f'{key} must be'), message


@pytest.fixture(scope='module')
def short_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    scenario = replace(load_scenario('case1'), duration=0.2)
    bag = tmp_path_factory.mktemp('bags') / 'case1_proposed_20260101-000000'
    write_offline_bag(run_offline(scenario, 'proposed'), scenario, bag)
    return bag


def _cut(bag: Path, where: Path, keep_metadata: bool) -> Path:
    shutil.copytree(bag, where)
    mcap = next(where.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    if not keep_metadata:
        (where / 'metadata.yaml').unlink()
    return where


def _foreign(where: Path) -> Path:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    string = store.types['std_msgs/msg/String']
    with Writer(where, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/chatter', string.__msgtype__, typestore=store)
        for i in range(3):
            raw = store.serialize_cdr(string(data='hello'), string.__msgtype__)
            writer.write(conn, i * 1000, raw)
    return where


def _bad_bag(kind: str, bag: Path, tmp: Path) -> Path:
    if kind == 'empty_folder':
        (tmp / 'empty').mkdir()
        return tmp / 'empty'
    if kind == 'a_file':
        (tmp / 'notes.txt').write_text('not a bag')
        return tmp / 'notes.txt'
    if kind == 'cut_with_metadata':
        return _cut(bag, tmp / 'cut', keep_metadata=True)
    if kind == 'cut_without_metadata':
        return _cut(bag, tmp / 'cut', keep_metadata=False)
    if kind == 'empty_mcap':
        shutil.copytree(bag, tmp / 'zero')
        next((tmp / 'zero').glob('*.mcap')).write_bytes(b'')
        return tmp / 'zero'
    return _foreign(tmp / 'foreign')


BAD_BAGS = {
    'empty_folder': 'no bag here',
    'a_file': 'a file, not a bag',
    'cut_with_metadata': 'ehs_bag_recover',
    'cut_without_metadata': 'ehs_bag_recover',
    'empty_mcap': 'cannot be read',
    'foreign': 'not a bag of an ehs_ppc run',
}


@pytest.mark.parametrize('kind', sorted(BAD_BAGS))
def test_analyze_refuses_a_bad_bag_with_one_line(short_bag: Path, tmp_path: Path, capsys, kind):
    path = _bad_bag(kind, short_bag, tmp_path)
    assert analyze_cli.main([str(path), '--quiet']) == 2
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f'ehs_analyze: error: {path}'), err
    assert BAD_BAGS[kind] in lines[0], err


def test_analyze_still_reads_the_good_bag(short_bag: Path, capsys):
    assert analyze_cli.main([str(short_bag), '--quiet']) == 0
    assert 'Proposed' in capsys.readouterr().out
