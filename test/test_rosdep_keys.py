# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Every rosdep key of every package.xml resolves: ``rosdep install --from-paths .`` finds it.

A key resolves when it is one of the workspace's own packages, a key of rosdistro (the
committed snapshot rosdep/rosdistro_keys_jazzy.txt: rosdistro's rosdep/base.yaml and
rosdep/python.yaml keys and jazzy/distribution.yaml's released packages, its source commit and
date in its first line), or a key of the project's own rosdep source rosdep/ehs_ppc.yaml (which
the README registers). The project's keys must install from PyPI what requirements.txt pins,
and must not shadow one of rosdistro's.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

from ehs_runtime.version import EHS_PACKAGES

REPO = Path(__file__).resolve().parents[1]
SNAPSHOT = REPO / 'rosdep' / 'rosdistro_keys_jazzy.txt'
PROJECT = REPO / 'rosdep' / 'ehs_ppc.yaml'
DEPEND_TAGS = (
    'depend', 'exec_depend', 'build_depend', 'build_export_depend', 'test_depend',
    'buildtool_depend', 'doc_depend',
)  # fmt: skip


def _rosdistro_keys() -> set[str]:
    lines = SNAPSHOT.read_text().splitlines()
    assert lines[0].startswith('# rosdep keys:'), lines[0]
    assert 'commit' in lines[0], lines[0]
    return {line.strip() for line in lines[1:] if line.strip()}


def _project() -> dict[str, dict]:
    data = yaml.safe_load(PROJECT.read_text())
    assert isinstance(data, dict)
    return data


def _keys(package: str) -> set[str]:
    root = ET.parse(REPO / package / 'package.xml').getroot()
    return {e.text.strip() for e in root if e.tag in DEPEND_TAGS and e.text}


def _pinned() -> set[str]:
    """The distribution names requirements.txt installs (extras and versions dropped)."""
    names = set()
    for line in (REPO / 'requirements.txt').read_text().splitlines():
        line = line.split('#')[0].strip()
        if line:
            names.add(re.split(r'[\[<>=!~ ]', line, maxsplit=1)[0].lower())
    return names


def test_the_snapshot_is_rosdistros() -> None:
    keys = _rosdistro_keys()
    assert len(keys) > 4000
    for known in ('rclpy', 'sensor_msgs', 'python3-numpy', 'python3-yaml', 'python3-scipy'):
        assert known in keys


@pytest.mark.parametrize('package', EHS_PACKAGES)
def test_every_key_resolves(package: str) -> None:
    resolvable = _rosdistro_keys() | set(_project()) | set(EHS_PACKAGES)
    unresolved = sorted(_keys(package) - resolvable)
    assert unresolved == [], (
        f'{package}/package.xml: keys rosdep cannot resolve: {unresolved}; use a rosdistro key '
        'or add a pip entry to rosdep/ehs_ppc.yaml'
    )


def test_the_projects_keys_install_pinned_pypi_packages() -> None:
    rosdistro, pinned = _rosdistro_keys(), _pinned()
    used = set().union(*(_keys(p) for p in EHS_PACKAGES))
    for key, rules in _project().items():
        assert key not in rosdistro, f'{key} shadows rosdistro'
        assert key.endswith('-pip'), f'{key}: a pip key is named *-pip, as rosdistro does'
        assert key in used, f'{key} is not used by any package.xml'
        assert set(rules) == {'debian', 'ubuntu'}, key
        for os_name, rule in rules.items():
            packages = rule['pip']['packages']
            assert packages, (key, os_name)
            for name in packages:
                base = re.split(r'[\[<>=!~ ]', name, maxsplit=1)[0].lower()
                assert base in pinned, f'{key}: {name} is not pinned in requirements.txt'
