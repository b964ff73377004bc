# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Every module a package imports at run time is a dependency in its package.xml.

rosdep installs what package.xml names, so an import missing there works in this venv and
fails on a machine set up with ``rosdep install``. The imports are read with ``ast`` from
every module of each package (also imports inside functions); the standard library and the
package itself are left out; each other name maps to its rosdep key below (a ROS package's
key is its own name) and must be a ``<depend>`` or ``<exec_depend>``.
"""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from ehs_runtime.version import EHS_PACKAGES

REPO = Path(__file__).resolve().parents[1]
PACKAGES = EHS_PACKAGES

#: Import name -> rosdep key, for the Python libraries (``-pip`` keys install from PyPI: the
#: project's in rosdep/ehs_ppc.yaml, test_rosdep_keys.py checks that every key resolves).
PYTHON_KEYS = {
    'numpy': 'python3-numpy',
    'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib',
    'cycler': 'python3-cycler',
    'mcap': 'python3-mcap-pip',
    'rosbags': 'python3-rosbags-pip',
    'scipy': 'python3-scipy',
    'pyarrow': 'python3-pyarrow-pip',
    'tqdm': 'python3-tqdm',
    'dask': 'python3-distributed-pip',  # dask[distributed]
    'distributed': 'python3-distributed-pip',
    'numba': 'python3-numba',
    'foxglove': 'python3-foxglove-sdk-pip',
    'cma': 'python3-cma-pip',
}
#: ROS packages imported by name (their rosdep key is the package name).
ROS_PACKAGES = {
    'rclpy',
    'rcl_interfaces',
    'ament_index_python',
    'builtin_interfaces',
    'std_msgs',
    'std_srvs',
    'sensor_msgs',
    'trajectory_msgs',
    'rosgraph_msgs',
    'diagnostic_msgs',
    'domain_coordinator',
    *PACKAGES,
}


def _imports(package: str) -> dict[str, str]:
    """{top-level import name: first file importing it} of the package's modules."""
    found: dict[str, str] = {}
    for path in sorted((REPO / package / package).rglob('*.py')):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                found.setdefault(name.split('.')[0], str(path.relative_to(REPO)))
    return found


def _declared(package: str) -> set[str]:
    root = ET.parse(REPO / package / 'package.xml').getroot()
    return {e.text.strip() for e in root if e.tag in ('depend', 'exec_depend') and e.text}


@pytest.mark.parametrize('package', PACKAGES)
def test_every_run_time_import_is_a_package_xml_dependency(package: str) -> None:
    declared = _declared(package)
    missing = []
    for name, where in sorted(_imports(package).items()):
        if name in sys.stdlib_module_names or name in ('__future__', package):
            continue
        if name not in PYTHON_KEYS and name not in ROS_PACKAGES:
            missing.append(f'{name} ({where}): no rosdep key known; add it to this test')
            continue
        key = PYTHON_KEYS.get(name, name)
        if key not in declared:
            missing.append(f'<exec_depend>{key}</exec_depend> for import {name} ({where})')
    assert missing == [], f'{package}/package.xml misses:\n' + '\n'.join(missing)
