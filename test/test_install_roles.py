# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""A rig installs no heavy library, and the rig's processes run without them.

pip extras carry the libraries of the other roles (campaigns, identification, tuning, plots,
the live view): each package's ``install_requires`` (read from its setup.py) names none of
them but names every sibling package and light library it imports. Independent check that
the rig needs none of them: the driver and loop node modules are imported, and a whole
lockstep run of the node graph with its recorder is made, in processes where importing any of
them fails (a ``sitecustomize`` that blocks them).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest
from ros_harness import REPO_ROOT, RosEnv
from test_package_deps import _imports

from ehs_runtime.version import EHS_PACKAGES

#: Import name -> distribution, for the libraries only other roles need.
HEAVY = {
    'matplotlib': 'matplotlib',
    'scipy': 'scipy',
    'pyarrow': 'pyarrow',
    'tqdm': 'tqdm',
    'dask': 'dask[distributed]',
    'distributed': 'dask[distributed]',
    'numba': 'numba',
    'cma': 'cma',
    'foxglove': 'foxglove-sdk',
}
#: Import name -> distribution, for the light ones a rig installs.
LIGHT = {'numpy': 'numpy', 'yaml': 'PyYAML', 'mcap': 'mcap', 'rosbags': 'rosbags'}
#: What a rig runs: the driver, the loop nodes and the launcher with its recorder.
RIG_MODULES = (
    'ehs_hardware.valve_driver_node',
    'ehs_observers.estimator_node',
    'ehs_planner.planner_node',
    'ehs_controller.controller_node',
    'ehs_plant.plant_node',
    'ehs_bringup.launcher',
    'ehs_bringup.recorder_node',
    'ehs_bringup.container',
)
BLOCKER = f"""
import importlib.abc, sys
class _Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split('.')[0] in {set(HEAVY)!r}:
            raise ModuleNotFoundError(f'No module named {{name!r}} (not on a rig)')
        return None
sys.meta_path.insert(0, _Block())
"""


def _setup_args(package: str) -> dict[str, object]:
    tree = ast.parse((REPO_ROOT / package / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', None) == 'setup':
            return {
                k.arg: ast.literal_eval(k.value)
                for k in node.keywords
                if k.arg in ('install_requires', 'extras_require')
            }
    raise AssertionError(f'{package}/setup.py: no setup() call')


@pytest.mark.parametrize('package', EHS_PACKAGES)
def test_install_requires_is_a_rigs_and_extras_carry_the_rest(package: str) -> None:
    args = _setup_args(package)
    requires = set(args['install_requires'])  # type: ignore[arg-type]
    extras: dict[str, list[str]] = args.get('extras_require', {})  # type: ignore[assignment]
    own = {dist for group in extras.values() for dist in group}
    offered = set(own)
    if package == 'ehs_bringup':
        offered |= set(_setup_args('ehs_workbench')['extras_require']['all'])  # type: ignore[index]
    assert not requires & set(HEAVY.values()), f'{package}: heavy in install_requires'
    for name, where in _imports(package).items():
        if name in EHS_PACKAGES and name != package:
            assert name in requires, f'{package}: imports {name} ({where}), not required'
        elif name in LIGHT:
            assert LIGHT[name] in requires, f'{package}: imports {name} ({where}), not required'
        elif name in HEAVY:
            assert HEAVY[name] in offered, f'{package}: imports {name} ({where}), in no extra'
    if 'all' in extras:  # everything the package offers
        assert own <= set(extras['all']) | {'ehs_workbench[plots]'}, package


def test_the_rig_runs_without_the_heavy_libraries(ros_env: RosEnv, tmp_path: Path) -> None:
    site = tmp_path / 'site'
    site.mkdir()
    (site / 'sitecustomize.py').write_text(BLOCKER)
    env = dict(ros_env.env, PYTHONPATH=f'{site}:{ros_env.env["PYTHONPATH"]}')
    probe = 'import importlib, sys\nfor m in sys.argv[1:]: importlib.import_module(m)\n'
    blocked = subprocess.run(
        [sys.executable, '-c', 'import matplotlib'], env=env, capture_output=True, text=True
    )
    assert 'not on a rig' in blocked.stderr  # the blocker is in force in the children
    imported = subprocess.run(
        [sys.executable, '-c', probe, *RIG_MODULES], env=env, capture_output=True, text=True
    )
    assert imported.returncode == 0, imported.stderr[-2000:]
    bags = tmp_path / 'bags'
    run = subprocess.run(
        [sys.executable, '-m', 'ehs_bringup.launcher', '--scenario', 'case2', '--duration',
         '0.5', '--bag-dir', str(bags), '--bag-name', 'rig'],
        env=env, capture_output=True, text=True, timeout=240,
    )  # fmt: skip
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    assert 'not on a rig' not in run.stdout + run.stderr
    assert (bags / 'rig' / 'metadata.yaml').is_file()
    assert 'closed' in run.stdout + run.stderr  # the recorder closed its bag
