# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""What every console script of ehs_workbench and ehs_bringup says about itself: ``--version``,
``ehs_offline --list``; what ``ehs_launch`` and ``ehs_study`` make of their options before any
node starts (``--overrides``)."""

from __future__ import annotations

import re
import sys
from importlib.metadata import distribution, entry_points
from pathlib import Path

import pytest

from ehs_workbench import offline
from ehs_workbench.scenario import load_scenario, scenarios_dir

#: Console scripts that are ROS nodes (their --version is the nodes' own).
NODES = {'recorder_node', 'live_view_node'}


#: The packages whose console scripts are commands of their own (not only nodes).
PACKAGES = ('ehs_workbench', 'ehs_bringup')


def _commands(package: str) -> dict[str, object]:
    scripts = entry_points(group='console_scripts')
    return {ep.name: ep for ep in scripts if ep.dist and ep.dist.name == package}


def _documented(package: str) -> set[str]:
    """The executables of ``package`` in the README's package table."""
    readme = (Path(__file__).resolve().parents[2] / 'README.md').read_text(encoding='utf-8')
    row = next(line for line in readme.splitlines() if line.startswith(f'| `{package}` |'))
    return set(re.findall(r'`([a-z_]+)`', row.split('|')[3]))


COMMANDS = sorted((pkg, name) for pkg in PACKAGES for name in _documented(pkg) - NODES)


@pytest.mark.parametrize('package', PACKAGES)
def test_the_installed_commands_are_the_documented_ones(package: str):
    assert set(_commands(package)) == _documented(package)
    assert ('ehs_workbench', 'ehs_offline') in COMMANDS  # the table was found


@pytest.mark.parametrize(('package', 'name'), COMMANDS)
def test_every_command_prints_the_installed_version(package: str, name: str, capsys):
    main = _commands(package)[name].load()
    try:
        code = main(['--version'])
    except SystemExit as stop:  # argparse's version action
        code = stop.code
    assert code in (0, None)
    assert capsys.readouterr().out.strip() == f'{name} {distribution(package).version}'


def test_list_names_every_shipped_scenario_file(capsys):
    files = sorted(p.stem for p in scenarios_dir().glob('*.yaml'))
    assert {'case1', 'case2'} <= set(files)
    assert offline.main(['--list']) == 0
    out = capsys.readouterr().out
    for name in files:
        line = next(row for row in out.splitlines() if row.split()[:1] == [name])
        assert load_scenario(name).description in line


def test_an_unknown_scenario_is_an_error_that_names_the_shipped_ones(capsys):
    assert offline.main(['--scenario', 'no_such_case', '--quiet']) == 2
    err = capsys.readouterr().err
    assert "unknown scenario 'no_such_case'" in err
    for path in scenarios_dir().glob('*.yaml'):
        assert path.stem in err


@pytest.mark.parametrize(
    ('argv', 'message'),
    [
        (['--hardware', 'udp://10.0.0.2:50700'], '--hardware and --emulate need --realtime'),
        (['--realtime', '--hardware', 'udp://10.0.0.2:50700'], '--hardware needs --valve-limit'),
        (['--realtime', '--emulate', '--valve-limit', 'inf'], '--valve-limit must be finite'),
        (['--realtime', '--emulate', '--valve-limit', '-1'], '--valve-limit must be finite'),
        (['--realtime', '--rt-priority', '100'], '--rt-priority must be 0 or in [1, 99]'),
        (['--realtime', '--emulator-record', 'b.npz'], '--emulator-record needs --emulate'),
    ],
)
def test_launcher_refuses_unsafe_board_options_before_starting_anything(
    argv: list[str], message: str, capsys
):
    from ehs_bringup import launcher

    with pytest.raises(SystemExit) as stop:
        launcher.main(argv)
    assert stop.value.code == 2
    assert message in capsys.readouterr().err


def test_launcher_refuses_a_malformed_board_address(capsys):
    from ehs_bringup import launcher

    argv = ['--realtime', '--hardware', 'tcp://rig:1', '--valve-limit', '2']
    assert launcher.main(argv) == 2
    err = capsys.readouterr().err
    assert "parameter 'board' must be 'udp://HOST:PORT'" in err


@pytest.mark.parametrize(
    ('module', 'diverged'),
    [
        ('ehs_workbench.offline', '6 a run diverged'),
        ('ehs_workbench.analyze', '6 every bag read and a run diverged'),
        ('ehs_bringup.launcher', '6 the run diverged (a state'),
        ('ehs_bringup.study', '6 every run succeeded and a run diverged'),
        ('ehs_workbench.campaign.cli', '0 done (a run that diverged'),
    ],
)
def test_help_lists_the_exit_status_of_a_diverged_run(module: str, diverged: str, capsys):
    import importlib

    with pytest.raises(SystemExit) as stop:
        importlib.import_module(module).main(['--help'])
    assert stop.value.code == 0
    text = ' '.join(capsys.readouterr().out.split())
    assert 'exit status: 0 ' in text
    assert diverged in text
    if module == 'ehs_bringup.launcher':
        assert '130 / 143 stopped by SIGINT (Ctrl-C) / SIGTERM, also after the scenario' in text


#: An overrides file (--overrides): what ehs_tune writes as gains.yaml.
_GAINS = (
    'scenario:\n'
    '  controller: {k1: 175.0}\n'
    '  observers: {omega1: 300.0}\n'
    '  planner: {a_max: 30.0}\n'
)


@pytest.mark.parametrize('mode', [[], ['--realtime']], ids=['lockstep', 'realtime'])
def test_the_launch_plan_gives_the_nodes_the_overridden_gains(tmp_path: Path, mode: list[str]):
    from ehs_bringup.launch_plan import build_plan, parse_arguments

    gains = tmp_path / 'gains.yaml'
    gains.write_text(_GAINS)
    argv = ['--scenario', 'case2', '--no-record', *mode]
    plain = build_plan(*parse_arguments(argv, None)).node_params()
    params = build_plan(*parse_arguments([*argv, '--overrides', str(gains)], None)).node_params()
    assert plain['controller']['k1'] != 175.0
    expected = {node: dict(values) for node, values in plain.items()}
    expected['controller']['k1'] = 175.0
    expected['estimator']['omega1'] = 300.0
    expected['planner']['a_max'] = 30.0
    assert params == expected


def test_the_launcher_refuses_a_bad_gain_before_starting_anything(tmp_path: Path, capsys):
    from ehs_bringup import launcher

    gains = tmp_path / 'gains.yaml'
    gains.write_text('scenario:\n  controller: {k1: -175.0}\n')
    # (were the file not read, a short run without a bag would start: nothing in the work tree)
    argv = ['--scenario', 'case2', '--no-record', '--duration', '0.01', '--overrides', str(gains)]
    assert launcher.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith('ehs_launch: error: k1 must be'), err
    assert err.count('\n') == 1, err


def test_ehs_study_passes_the_overrides_to_the_launcher(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    from ehs_bringup import study

    (tmp_path / 'argv_launcher.py').write_text('import sys\nprint(sys.argv[1:])\n')
    monkeypatch.setenv('PYTHONPATH', ':'.join([str(tmp_path), *sys.path]))
    monkeypatch.chdir(tmp_path)
    (tmp_path / 'gains.yaml').write_text(_GAINS)
    outcome = study.run_one(
        'case2',
        'proposed',
        tmp_path / 'bags',
        label='t',
        launcher='argv_launcher',
        overrides='gains.yaml',
    )
    argv = outcome.tail[-1]
    assert f"'--overrides', '{tmp_path / 'gains.yaml'}'" in argv, argv


def test_ehs_study_refuses_a_bad_gain_before_any_run(tmp_path: Path, capsys):
    from ehs_bringup import study

    gains = tmp_path / 'gains.yaml'
    gains.write_text('scenario:\n  observers: {omega9: 1.0}\n')
    bags = tmp_path / 'bags'
    argv = ['--overrides', str(gains), '--bag-dir', str(bags), '--launcher', 'no_such_module']
    assert study.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith('ehs_study: error: unknown observer parameter(s): omega9'), err
    assert not bags.exists()
