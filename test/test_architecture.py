# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The import rules of docs/architecture.md, read from the sources with ``ast``."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from ehs_runtime.version import EHS_PACKAGES

REPO = Path(__file__).resolve().parents[1]
PACKAGES = EHS_PACKAGES
NODE_MODULES = {
    'ehs_plant.plant_node',
    'ehs_observers.estimator_node',
    'ehs_planner.planner_node',
    'ehs_controller.controller_node',
    'ehs_bringup.recorder_node',
}
#: The ROS-free cores (docs/architecture.md): never the runtime, never a node.
CORES = (
    'ehs_runtime.model',
    'ehs_plant.simulator',
    'ehs_runtime.params',
    'ehs_runtime.timebase',
    'ehs_observers.esmo',
    'ehs_observers.deso',
    'ehs_observers.leso',
    'ehs_observers.seso',
    'ehs_observers.mechanical_eso',
    'ehs_observers.estimators',
    'ehs_planner.planner',
    'ehs_planner.references',
    'ehs_planner.capability',
    'ehs_controller.controller',
    'ehs_controller.funnel',
    'ehs_controller.discretisation',
    'ehs_controller.variants',
)


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        root = REPO / pkg / pkg
        for path in root.rglob('*.py'):
            parts = path.relative_to(REPO / pkg).with_suffix('').parts
            name = '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)
            out[name] = path
    return out


MODULES = _modules()


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding='utf-8'))
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out.update(f'{node.module}.{alias.name}' for alias in node.names)
    return out


def test_the_module_table_found_the_packages() -> None:
    assert set(CORES) <= set(MODULES)
    assert NODE_MODULES <= set(MODULES)


@pytest.mark.parametrize('module', sorted(MODULES))
def test_only_the_container_imports_node_modules(module: str) -> None:
    if module == 'ehs_bringup.container':
        return
    imported = _imports(MODULES[module]) & NODE_MODULES
    assert imported - {module} == set(), f'{module} imports node module(s) {imported}'


@pytest.mark.parametrize('module', CORES)
def test_cores_import_neither_ros_nor_the_runtime(module: str) -> None:
    bad = {
        name
        for name in _imports(MODULES[module])
        if name.split('.')[0] in {'rclpy', 'std_msgs', 'sensor_msgs', 'trajectory_msgs'}
        or name.startswith('ehs_runtime')
        or name.startswith('ehs_bringup')
    }
    assert bad == set(), f'{module} imports {sorted(bad)}'
