# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The modules of ehs_workbench import in layers, read from their import statements.

- **bag**: the rosbag2 MCAP format, the writer, the reader of per-topic series, the recovery
  and the errors; they import only each other and :mod:`ehs_workbench.provenance`, so the
  recorder and the recovery tool need no scenario, no closed loop and no report;
- **base**: modules that import nothing of ehs_workbench but each other (provenance, metrics,
  the latency model, command timing, the report's tables, the plot style);
- **loop**: the scenarios and the closed loop (scenario, setup_loop, offline, node_params), on
  base;
- **top**: what combines them (analyze, plots, bag.run, bag.offline, latency_study, batch,
  campaign, identify, tune).

Every import statement counts, the ones inside functions too. A new module must be given a
layer here.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / 'ehs_workbench'

BAG = {'bag', 'bag.errors', 'bag.format', 'bag.reader', 'bag.recover', 'bag.writer'}
BASE = {'latency', 'metrics', 'plot_style', 'provenance', 'report', 'timing'}
LOOP = {'node_params', 'offline', 'scenario', 'setup_loop'}
TOP_PREFIXES = ('batch', 'campaign', 'identify', 'tune')
TOP = {'', 'analyze', 'bag.offline', 'bag.run', 'latency_study', 'plots'}

#: What each layer may import (besides itself); top may import anything.
MAY_IMPORT = {'bag': BAG | {'provenance'}, 'base': BASE, 'loop': BASE | LOOP}


def _name(path: Path) -> str:
    parts = path.relative_to(PACKAGE).with_suffix('').parts
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


def _layer(module: str) -> str:
    for layer, members in (('bag', BAG), ('base', BASE), ('loop', LOOP), ('top', TOP)):
        if module in members:
            return layer
    if module.partition('.')[0] in TOP_PREFIXES:
        return 'top'
    raise AssertionError(f'ehs_workbench.{module} has no layer: give it one in {__file__}')


def _workbench_imports(path: Path) -> set[str]:
    """The ehs_workbench modules ``path`` imports (names relative to the package)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module, *(f'{node.module}.{a.name}' for a in node.names)]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        for name in names:
            if name == 'ehs_workbench' or name.startswith('ehs_workbench.'):
                module = name.removeprefix('ehs_workbench').lstrip('.')
                if (PACKAGE / module.replace('.', '/')).with_suffix('.py').is_file() or (
                    PACKAGE / module.replace('.', '/') / '__init__.py'
                ).is_file():
                    found.add(module)
    return found


MODULES = sorted(PACKAGE.rglob('*.py'))


def test_every_module_has_a_layer():
    for path in MODULES:
        _layer(_name(path))


@pytest.mark.parametrize('path', MODULES, ids=_name)
def test_module_imports_only_its_layer_and_below(path: Path):
    module = _name(path)
    layer = _layer(module)
    if layer == 'top':
        return
    allowed = MAY_IMPORT[layer]
    wrong = sorted(m for m in _workbench_imports(path) if m not in allowed and m != '')
    assert not wrong, f'ehs_workbench.{module} ({layer} layer) imports ' + ', '.join(
        f'ehs_workbench.{m} ({_layer(m)})' for m in wrong
    )


def test_the_check_sees_an_upward_import(tmp_path: Path):
    """The guard itself: an import of the loop layer, even inside a function, is found."""
    source = tmp_path / 'x.py'
    source.write_text(
        'from ehs_workbench.bag.format import typestore\n'
        'def f():\n'
        '    from ehs_workbench import scenario\n'
        '    import ehs_workbench.offline\n',
        encoding='utf-8',
    )
    assert _workbench_imports(source) == {'bag.format', 'scenario', 'offline', ''}
