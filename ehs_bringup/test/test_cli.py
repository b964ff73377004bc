# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""What every ehs_bringup command says about itself: ``--version``, ``ehs_offline --list``."""

from __future__ import annotations

from importlib.metadata import distribution, entry_points

import pytest

from ehs_bringup import offline
from ehs_bringup.scenario import load_scenario, scenarios_dir

#: Console scripts that are ROS nodes (their --version is the nodes' own).
NODES = {'recorder_node', 'live_view_node'}


def _commands() -> dict[str, object]:
    scripts = entry_points(group='console_scripts')
    return {ep.name: ep for ep in scripts if ep.dist and ep.dist.name == 'ehs_bringup'}


def test_the_installed_commands_are_the_documented_ones():
    assert set(_commands()) - NODES == {
        'ehs_offline',
        'ehs_launch',
        'ehs_study',
        'ehs_analyze',
        'ehs_bag_recover',
    }


@pytest.mark.parametrize(
    'name', ['ehs_offline', 'ehs_launch', 'ehs_study', 'ehs_analyze', 'ehs_bag_recover']
)
def test_every_command_prints_the_installed_version(name: str, capsys):
    main = _commands()[name].load()
    try:
        code = main(['--version'])
    except SystemExit as stop:  # argparse's version action
        code = stop.code
    assert code in (0, None)
    assert capsys.readouterr().out.strip() == f'{name} {distribution("ehs_bringup").version}'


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
