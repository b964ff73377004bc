# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Fixtures of the ehs_bringup tests.

- ``short_case2``: ``short_case2(folder, duration, window)`` writes ``case2_short.yaml``, the
  installed case 2 cut to ``duration`` seconds with one metrics window, and returns its path.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
import yaml

from ehs_runtime.config import config_dir, load_yaml


def _write_short_case2(folder: Path, duration: float, window: tuple[float, float]) -> Path:
    doc = load_yaml(config_dir('ehs_workbench') / 'scenarios' / 'case2.yaml')
    doc['scenario'].update(name='case2_short', duration=duration)
    doc['scenario']['metrics'] = {'windows': [list(window)]}
    path = folder / 'case2_short.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


@pytest.fixture(scope='session')
def short_case2() -> Callable[[Path, float, tuple[float, float]], Path]:
    return _write_short_case2
