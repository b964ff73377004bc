# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The layering of docs/architecture.md, read from the sources with ``ast``.

Nothing here is a hand list of modules: the packages are the folders with a package.xml, a
node module is a module that defines a subclass of rclpy's ``Node``, a core is a module of an
algorithm package that is not a node module.
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from ehs_runtime.version import EHS_PACKAGES

REPO = Path(__file__).resolve().parents[1]

#: The layers, bottom up: a package imports only packages of lower layers (and itself).
LAYERS = (
    ('ehs_runtime',),
    ('ehs_observers', 'ehs_planner', 'ehs_controller', 'ehs_hardware'),
    ('ehs_plant',),
    ('ehs_workbench',),
    ('ehs_bringup',),
)
LAYER = {pkg: level for level, group in enumerate(LAYERS) for pkg in group}
#: The packages whose non-node modules are algorithm cores (ROS-free, no runtime).
ALGORITHM_PACKAGES = ('ehs_observers', 'ehs_planner', 'ehs_controller')
#: The ROS-free foundation of ehs_runtime, the only part of it a core may import.
FOUNDATION = ('model', 'params', 'config', 'timebase', 'errors')
#: The one module besides console-script entry points that imports node classes.
CONTAINER = 'ehs_bringup.container'


def _packages() -> list[str]:
    return sorted(path.parent.name for path in REPO.glob('*/package.xml'))


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in _packages():
        for path in (REPO / pkg / pkg).rglob('*.py'):
            parts = path.relative_to(REPO / pkg).with_suffix('').parts
            out['.'.join(parts[:-1] if parts[-1] == '__init__' else parts)] = path
    return out


MODULES = _modules()
TREES = {name: ast.parse(path.read_text(encoding='utf-8')) for name, path in MODULES.items()}


def _imports(module: str) -> set[str]:
    """Every module ``module`` imports (also inside functions), with ``from`` names expanded."""
    out: set[str] = set()
    for node in ast.walk(TREES[module]):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out.update(f'{node.module}.{alias.name}' for alias in node.names)
    return out


def _defines_a_node(tree: ast.Module) -> bool:
    for node in ast.walk(tree):
        if isinstance(node, ast.ClassDef):
            for base in node.bases:
                name = base.attr if isinstance(base, ast.Attribute) else getattr(base, 'id', '')
                if name == 'Node':
                    return True
    return False


NODE_MODULES = sorted(name for name, tree in TREES.items() if _defines_a_node(tree))
CORES = sorted(
    name
    for name in MODULES
    if name.split('.')[0] in ALGORITHM_PACKAGES and name not in NODE_MODULES
)


def test_the_packages_are_the_layers() -> None:
    assert _packages() == sorted(LAYER)
    assert list(EHS_PACKAGES) == sorted(LAYER, key=LAYER.__getitem__), (
        'EHS_PACKAGES must list the packages in dependency order'
    )


def test_the_globs_found_nodes_and_cores() -> None:
    """The detection itself: every package with an executable node has its node module."""
    for node in (
        'ehs_plant.plant_node',
        'ehs_observers.estimator_node',
        'ehs_planner.planner_node',
        'ehs_controller.controller_node',
        'ehs_hardware.valve_driver_node',
        'ehs_bringup.recorder_node',
        'ehs_bringup.live_view_node',
    ):
        assert node in NODE_MODULES
    assert 'ehs_controller.controller' in CORES
    assert 'ehs_observers.esmo' in CORES


@pytest.mark.parametrize('module', sorted(MODULES))
def test_no_import_goes_up_or_sideways(module: str) -> None:
    """A package imports only itself and lower layers: no cycle, no upward arrow."""
    own = module.split('.')[0]
    bad = sorted(
        name
        for name in _imports(module)
        if (pkg := name.split('.')[0]) in LAYER and pkg != own and LAYER[pkg] >= LAYER[own]
    )
    assert bad == [], f'{module} ({own}, layer {LAYER[own]}) imports {bad}'


@pytest.mark.parametrize('module', sorted(MODULES))
def test_only_the_container_imports_node_modules(module: str) -> None:
    if module == CONTAINER:
        return
    imported = {
        name.rsplit('.', 1)[0] if name not in MODULES else name for name in _imports(module)
    }
    bad = sorted((imported & set(NODE_MODULES)) - {module})
    assert bad == [], f'{module} imports node module(s) {bad}'


def _runtime_part(name: str) -> str | None:
    """``ehs_runtime.<module>`` that ``name`` (an import or a from-import's name) is of."""
    parts = name.split('.')
    if parts[0] != 'ehs_runtime' or len(parts) == 1:
        return None
    return parts[1]


@pytest.mark.parametrize('module', CORES)
def test_cores_import_neither_ros_nor_the_node_runtime(module: str) -> None:
    bad = sorted(
        name
        for name in _imports(module)
        if name.split('.')[0] in {'rclpy', 'std_msgs', 'sensor_msgs', 'trajectory_msgs'}
        or _runtime_part(name) not in (None, *FOUNDATION)
    )
    assert bad == [], f'{module} imports {bad}'


_LOADED = textwrap.dedent(
    """
    import importlib, json, sys
    importlib.import_module(sys.argv[1])
    print(json.dumps(sorted(sys.modules)))
    """
)


def _loaded_by(module: str) -> list[str]:
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(str(REPO / pkg) for pkg in EHS_PACKAGES)
    proc = subprocess.run(
        [sys.executable, '-c', _LOADED, module],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize('module', ['ehs_hardware.valve_driver_node', 'ehs_hardware'])
def test_a_rig_install_needs_no_simulated_plant(module: str) -> None:
    """Importing the valve driver loads no ehs_plant module (a rig installs ehs_hardware alone)."""
    loaded = _loaded_by(module)
    assert module in loaded
    assert [name for name in loaded if name.split('.')[0] == 'ehs_plant'] == []
