# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The direct loop's timing histogram against numpy's percentiles of the same durations."""

from __future__ import annotations

import numpy as np
import pytest

from ehs_runtime.direct_loop import Histogram


@pytest.mark.parametrize('q', [0.0, 50.0, 90.0, 99.0, 100.0])
def test_histogram_percentiles_are_numpys_lower_percentiles_in_whole_microseconds(q: float):
    rng = np.random.default_rng(25)
    ns = rng.gamma(2.0, 150_000.0, size=5001).astype(np.int64)  # ~300 µs, a long tail
    h = Histogram()
    for value in ns:
        h.add(int(value))
    assert h.n == ns.size
    assert h.percentile(q) == np.percentile(ns // 1000, q, method='higher')
    assert h.max_us == ns.max() // 1000


def test_beyond_the_limit_counts_in_the_last_bin_and_the_maximum_is_kept():
    h = Histogram(limit_us=100)
    for us in (10, 20, 5000):
        h.add(us * 1000)
    assert h.percentile(100.0) == 100.0
    assert h.max_us == 5000
    assert h.summary('x') == {'x_p50_us': 20.0, 'x_p99_us': 100.0, 'x_max_us': 5000}


def test_an_empty_histogram_has_no_figures():
    assert Histogram().summary('x') == {'x_p50_us': None, 'x_p99_us': None, 'x_max_us': None}
