# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""What a run computes does not change under refactoring: every offline signal of case 1 and
case 2, for the three controllers, is bit-identical to the one recorded at 87c8bd8.

``data/golden_offline_signals.json`` holds, per run, the SHA-256 of each signal (float64,
little-endian, sample order) and the metrics; it was written by
``scripts/record_golden_signals.py`` before the architecture pass (issue 8). A change that
means to alter the numbers re-records it and says so in its commit.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from ehs_workbench.offline import RUN_FIELDS, run_offline
from ehs_workbench.scenario import load_scenario

GOLDEN = json.loads(
    (Path(__file__).parent / 'data' / 'golden_offline_signals.json').read_text(encoding='utf-8')
)


def _digest(values: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(values, dtype='<f8').tobytes()).hexdigest()


@pytest.mark.parametrize('run', sorted(GOLDEN))
def test_offline_signals_are_bit_identical_to_the_recorded_run(run: str) -> None:
    scenario_name, controller = run.split('/')
    record = run_offline(load_scenario(scenario_name), controller)
    expected = GOLDEN[run]
    changed = [name for name in RUN_FIELDS if _digest(record.signals[name]) != expected[name]]
    assert changed == [], f'{run}: signals differ from the recorded run: {changed}'
    assert record.metrics == pytest.approx(expected['_metrics'], rel=0, abs=0)
