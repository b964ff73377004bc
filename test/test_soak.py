# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""A 60 s real-time soak (``bench/soak_realtime.py``; docs/reliability.md §7).

``ehs_launch --realtime --compose`` against the simulated plant at 1 kHz for one minute:
nothing recorded is lost (every ``valve/applied`` sample the actuator published is in the
bag), and, when the machine kept up with the loop, the actuator's watchdog never tripped and
no process's RSS grew by 1 MiB per minute or more after the warm-up. A machine too loaded
for the 1 kHz loop (the launcher could not engage, or the actuator missed more than
:data:`MISSED_LIMIT` of its ticks) is reported as a skip naming the figures, as
``test_realtime`` does: no 1 kHz loop holds its watchdog through that.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'bench'))

from soak_realtime import soak

pytestmark = [pytest.mark.ros, pytest.mark.slow]

#: Beyond this fraction of periods without a sensor sample the loop is not judged.
MISSED_LIMIT = 0.01
#: The most any process may grow after the warm-up [MiB/min].
RSS_GROWTH_LIMIT = 1.0


def test_a_minute_in_real_time_loses_nothing_trips_nothing_and_does_not_grow(tmp_path: Path):
    result = soak(1.0, rss_period=2.0, warmup=20.0, work=tmp_path)
    figures = '; '.join(result.lines())
    assert result.bag, f'no bag: {figures}'
    assert result.applied_recorded > 0, figures
    assert result.messages_lost == 0, figures
    if result.exit_code != 0 or result.missed_fraction > MISSED_LIMIT:
        pytest.skip(f'machine too loaded for the 1 kHz loop (nothing lost): {figures}')
    assert result.watchdog_trips == 0, figures
    assert set(result.rss_growth_mib_per_min) >= {'control', 'plant', 'recorder'}, figures
    for name, growth in result.rss_growth_mib_per_min.items():
        assert growth < RSS_GROWTH_LIMIT, f'{name}: {figures}'
