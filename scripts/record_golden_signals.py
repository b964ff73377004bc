# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Record the SHA-256 of every offline signal of case 1 and case 2 x the three controllers.

    .venv/bin/python scripts/record_golden_signals.py   # writes DEFAULT_PATH

Run it only when a change is meant to alter what a run computes, and say so in the commit;
``ehs_workbench/test/test_golden_signals.py`` compares every run against the file.
"""

from __future__ import annotations

import hashlib
import json
import sys

import numpy as np

from ehs_controller.variants import VARIANTS
from ehs_workbench.offline import RUN_FIELDS, run_offline
from ehs_workbench.scenario import load_scenario

DEFAULT_PATH = 'ehs_workbench/test/data/golden_offline_signals.json'


def main(path: str) -> None:
    out: dict[str, dict[str, object]] = {}
    for scenario_name in ('case1', 'case2'):
        scenario = load_scenario(scenario_name)
        for controller in VARIANTS:
            record = run_offline(scenario, controller)
            digests: dict[str, object] = {
                name: hashlib.sha256(
                    np.ascontiguousarray(record.signals[name], dtype='<f8').tobytes()
                ).hexdigest()
                for name in RUN_FIELDS
            }
            digests['_metrics'] = {k: float(v) for k, v in record.metrics.items()}
            out[f'{scenario_name}/{controller}'] = digests
    with open(path, 'w', encoding='utf-8') as stream:
        json.dump(out, stream, indent=1, sort_keys=True)
        stream.write('\n')


if __name__ == '__main__':
    main(sys.argv[1] if len(sys.argv) > 1 else DEFAULT_PATH)
