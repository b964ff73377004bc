# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""ehs_workbench imports without ROS: every module, with rclpy and the message packages gone.

A child interpreter puts a finder first on ``sys.meta_path`` that refuses (ImportError) every
ROS 2 Python package: ``rclpy`` and ``rcl*``, ``rmw*``, ``rosidl*`` and the interface packages
(``*_msgs``, ``*_interfaces``). It then imports each module of ehs_workbench in turn and
reports, for every refused import, the ehs_workbench module being imported and the module (file
and line) whose import statement asked for it; a module that fails to import for another
reason is reported with its error. The test fails listing them all.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / 'ehs_workbench'

#: Run in the child: argv[1:] are the modules to import; prints a JSON report.
_CHILD = textwrap.dedent(
    """
    import importlib
    import importlib.abc
    import json
    import sys

    def blocked(name):
        top = name.partition('.')[0]
        return top.startswith(('rcl', 'rmw', 'rosidl')) or top.endswith(('_msgs', '_interfaces'))

    preloaded = sorted(m for m in sys.modules if blocked(m))
    report = {'preloaded': preloaded, 'refused': [], 'failed': []}
    current = [None]

    def importer():
        frame = sys._getframe(2)
        while frame is not None:
            where = frame.f_code.co_filename
            if not where.startswith('<'):  # not importlib's frozen frames, nor this script
                return f"{frame.f_globals.get('__name__')} ({where}:{frame.f_lineno})"
            frame = frame.f_back
        return '?'

    class RosBlocker(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if not blocked(name):
                return None
            report['refused'].append([current[0], name, importer()])
            raise ImportError(f'{name} refused: ehs_workbench must import without ROS', name=name)

    sys.meta_path.insert(0, RosBlocker())
    for module in sys.argv[1:]:
        current[0] = module
        try:
            importlib.import_module(module)
        except Exception as exc:  # noqa: BLE001 - reported, whatever it is
            report['failed'].append([module, f'{type(exc).__name__}: {exc}'])
    print(json.dumps(report))
    """
)


def _modules(package: Path) -> list[str]:
    """Every module of the package at ``package``, packages before their modules."""
    out = []
    for path in sorted(package.rglob('*.py')):
        parts = path.relative_to(package.parent).with_suffix('').parts
        out.append('.'.join(parts[:-1] if parts[-1] == '__init__' else parts))
    return sorted(out, key=lambda m: (m.count('.'), m))


def _import_without_ros(modules: list[str]) -> dict:
    env = {**os.environ, 'PYTHONPATH': os.pathsep.join(p for p in sys.path if p)}
    env['MPLBACKEND'] = 'Agg'
    done = subprocess.run(
        [sys.executable, '-c', _CHILD, *modules],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def _problems(report: dict) -> list[str]:
    lines = [f'already imported at start-up: {name}' for name in report['preloaded']]
    lines += [
        f'{module}: import of {name} by {importer}' for module, name, importer in report['refused']
    ]
    lines += [f'{module}: {error}' for module, error in report['failed']]
    return lines


def test_every_workbench_module_imports_without_rclpy_or_message_packages():
    modules = _modules(PACKAGE)
    assert 'ehs_workbench.bag.reader' in modules
    assert 'ehs_workbench.campaign.cli' in modules
    problems = _problems(_import_without_ros(modules))
    assert not problems, 'ehs_workbench pulled in ROS:\n' + '\n'.join(problems)


def test_the_check_names_the_module_that_pulls_in_rclpy():
    """The guard itself: a ROS runtime module is caught, with the import that asked."""
    report = _import_without_ros(['ehs_runtime.lifecycle'])
    refused = report['refused']
    assert refused, report
    module, name, importer = refused[0]
    assert module == 'ehs_runtime.lifecycle'
    assert name.partition('.')[0] == 'rclpy'
    assert importer.startswith('ehs_runtime.lifecycle (')
    assert 'lifecycle.py:' in importer
    assert [m for m, _error in report['failed']] == ['ehs_runtime.lifecycle']
