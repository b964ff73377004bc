# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""One command-line convention for every console script (docs/reliability.md, *Exit codes*).

Every console script of every setup.py answers ``--help`` and ``--version``; its help ends
with its exit codes (``exit status: ...``); progress output is switched off with
``--no-progress`` (never ``--quiet``); no test-only option shows; a node's help lists its
parameters with units and ranges. A command whose output is cut short by a closed pipe
(``ehs_offline --list | head -1``) ends quietly, without a traceback.
"""

from __future__ import annotations

import ast
import subprocess
import sys

import pytest
from ros_harness import REPO_ROOT

from ehs_runtime.version import EHS_PACKAGES

#: Commands that print progress (and so take --no-progress).
PROGRESS = {'ehs_offline', 'ehs_analyze', 'ehs_identify', 'ehs_tune'}
#: Nodes: their --help is the parameter table of ehs_runtime.node_help.
NODES = {
    'estimator_node', 'planner_node', 'controller_node', 'valve_driver_node', 'plant_node',
    'recorder_node', 'live_view_node',
}  # fmt: skip


def _console_scripts() -> dict[str, str]:
    """{script: module} of every package's setup.py."""
    scripts = {}
    for package in EHS_PACKAGES:
        tree = ast.parse((REPO_ROOT / package / 'setup.py').read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.keyword) and node.arg == 'entry_points':
                for line in ast.literal_eval(node.value).get('console_scripts', []):
                    name, target = (part.strip() for part in line.split('='))
                    scripts[name] = target.split(':')[0]
    return scripts


SCRIPTS = _console_scripts()


def _help(module: str, *args: str) -> str:
    done = subprocess.run(
        [sys.executable, '-m', module, *args, '--help'], capture_output=True, text=True,
        timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def test_every_package_has_its_scripts() -> None:
    assert {'ehs_offline', 'ehs_launch', 'ehs_campaign', 'ehs_tune', 'valve_driver_node'} <= set(
        SCRIPTS
    )


@pytest.mark.parametrize('script', sorted(SCRIPTS))
def test_help_ends_with_the_exit_codes(script: str) -> None:
    text = _help(SCRIPTS[script])
    last = text.strip().split('\n\n')[-1]
    assert last.startswith('exit status:'), f'{script} --help ends with:\n{last}'
    assert '0 ' in last, last
    assert '--quiet' not in text, f'{script}: the convention is --no-progress'
    assert '--launcher' not in text, f'{script}: a test-only option shows'
    if script in PROGRESS:
        assert '--no-progress' in text, script
    if script in NODES:
        assert 'parameters (name  type  default  range  unit  access  description)' in text
        assert '--ros-args' in text


@pytest.mark.parametrize('subcommand', ['run', 'report'])
def test_campaign_subcommands_end_with_the_exit_codes(subcommand: str) -> None:
    text = _help('ehs_workbench.campaign.cli', subcommand)
    assert text.strip().split('\n\n')[-1].startswith('exit status:'), text[-500:]
    if subcommand == 'run':
        assert '--no-progress' in text


def test_ehs_launch_help_says_where_ros_arguments_go() -> None:
    assert '--ros-args' in _help('ehs_bringup.launcher')


def test_every_option_has_a_help_text() -> None:
    """argparse prints an option without help as its bare name: none may be bare."""
    for script, module in sorted(SCRIPTS.items()):
        if script in NODES:
            continue
        lines = _help(module).splitlines()
        for i, line in enumerate(lines):
            stripped = line.strip()
            if not stripped.startswith('-') or line.startswith('usage'):
                continue
            follows = lines[i + 1] if i + 1 < len(lines) else ''
            described = '  ' in stripped or follows.startswith(' ' * 20)
            assert described, f'{script}: option without help: {stripped}'


def test_a_closed_pipe_ends_the_output_quietly() -> None:
    proc = subprocess.Popen(
        [sys.executable, '-m', 'ehs_workbench.offline', '--list'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )  # fmt: skip
    assert proc.stdout is not None
    assert proc.stderr is not None
    proc.stdout.readline()
    proc.stdout.close()  # as `| head -1` does
    err = proc.stderr.read().decode()
    proc.wait(timeout=60)
    assert 'Traceback' not in err, err
    assert 'BrokenPipeError' not in err, err
