# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The paper's metrics (eqs 61-63) and the extra figures of docs/spec.md §5 on small arrays."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ehs_workbench.metrics import METRIC_KEYS, overshoot, tracking_metrics, window_mask


def metrics(x1, x1d, r=None, u=None, rho=None, windows=(), t=None):
    x1 = np.asarray(x1, dtype=float)
    n = x1.size
    return tracking_metrics(
        np.arange(n, dtype=float) if t is None else np.asarray(t, dtype=float),
        x1,
        np.asarray(x1d, dtype=float),
        np.asarray(x1d if r is None else r, dtype=float),
        np.zeros(n) if u is None else np.asarray(u, dtype=float),
        np.ones(n) if rho is None else np.asarray(rho, dtype=float),
        windows,
    )


def test_window_mask_is_the_union_of_half_open_windows():
    t = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0])
    mask = window_mask(t, [(0.5, 1.0), (2.0, 3.0)])
    assert mask.tolist() == [False, True, False, False, True, True, False]
    # Overlapping windows count each sample once.
    assert window_mask(t, [(0.0, 1.5), (1.0, 2.5)]).tolist() == [True] * 5 + [False] * 2


def test_no_window_means_the_whole_run():
    assert window_mask(np.array([0.0, 1.0, 2.0]), []).all()


def test_window_bounds_survive_the_rounding_of_k_times_t():
    t = np.arange(10) * 0.1  # 0.30000000000000004, 0.7000000000000001, ...
    mask = window_mask(t, [(0.3, 0.7)])
    assert np.flatnonzero(mask).tolist() == [3, 4, 5, 6]


def test_me_mu_sigma_of_the_absolute_error_with_one_over_n():
    # ε1 = [−1, 2, −3, 4]: |ε1| = [1, 2, 3, 4].
    m = metrics(x1=[0.0, 2.0, 0.0, 4.0], x1d=[1.0, 0.0, 3.0, 0.0])
    assert m['Me'] == 4.0  # eq 61
    assert m['mu'] == 2.5  # eq 62
    # eq 63 with 1/N: sqrt(((1.5² + 0.5²)·2)/4) = sqrt(1.25); 1/(N−1) would give sqrt(5/3).
    assert m['sigma'] == pytest.approx(math.sqrt(1.25), rel=1e-15)
    assert m['sigma'] != pytest.approx(math.sqrt(5.0 / 3.0), rel=1e-3)


def test_metrics_use_only_the_window_samples():
    t = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    x1 = [9.0, 1.0, 0.0, 9.0, 0.0, 9.0]
    x1d = [0.0, 0.0, 2.0, 0.0, 3.0, 0.0]
    # Windows [1, 3) ∪ [4, 5): samples 1, 2, 4 with |ε1| = [1, 2, 3].
    m = metrics(x1, x1d, t=t, windows=[(1.0, 3.0), (4.0, 5.0)])
    assert m['Me'] == 3.0
    assert m['mu'] == 2.0
    assert m['sigma'] == pytest.approx(math.sqrt(2.0 / 3.0), rel=1e-15)


def test_raw_reference_variants_use_x1_minus_r():
    # Tracked: ε1 = x1 − x1d = [0.1, −0.1, 0.1]; raw: x1 − r = [1, −2, 0].
    m = metrics(x1=[1.0, 0.0, 2.0], x1d=[0.9, 0.1, 1.9], r=[0.0, 2.0, 2.0])
    assert m['Me'] == pytest.approx(0.1, rel=1e-12)
    assert m['Me_raw'] == 2.0
    assert m['mu_raw'] == 1.0
    assert m['sigma_raw'] == pytest.approx(math.sqrt(2.0 / 3.0), rel=1e-15)


def test_funnel_ratio_is_the_max_over_the_whole_run_not_the_window():
    t = [0.0, 1.0, 2.0, 3.0]
    x1 = [0.5, 0.1, 0.0, 0.3]
    rho = [1.0, 0.5, 0.1, 0.2]
    # |ε1|/ρ = [0.5, 0.2, 0, 1.5]; the last sample is outside the window [0, 2).
    m = metrics(x1, np.zeros(4), t=t, rho=rho, windows=[(0.0, 2.0)])
    assert m['funnel_max_ratio'] == pytest.approx(1.5, rel=1e-15)
    assert m['Me'] == 0.5


def test_peak_command_is_the_largest_magnitude():
    m = metrics(x1=[0.0, 0.0, 0.0], x1d=[0.0, 0.0, 0.0], u=[3.0, -7.5, 5.0])
    assert m['peak_u'] == 7.5


def test_overshoot_of_a_positive_step():
    r = np.array([0.0, 0.0, 1.0, 1.0, 1.0, 1.0])
    x1 = np.array([0.0, 0.0, 0.5, 1.2, 1.1, 1.0])
    assert overshoot(np.arange(6.0), x1, r) == pytest.approx(0.2, rel=1e-12)


def test_overshoot_of_a_negative_step_counts_going_below():
    r = np.array([0.0, -1.0, -1.0, -1.0])
    x1 = np.array([0.0, -0.6, -1.3, -1.0])
    assert overshoot(np.arange(4.0), x1, r) == pytest.approx(0.3, rel=1e-12)


def test_no_overshoot_when_the_response_stays_below_the_target():
    r = np.array([0.0, 1.0, 1.0, 1.0])
    x1 = np.array([0.0, 0.3, 0.9, 0.99])
    assert overshoot(np.arange(4.0), x1, r) == 0.0


def test_overshoot_refers_to_the_last_jump_only():
    # Up to 1 (overshoot 0.5 there), then down to 0.5: only the last jump counts.
    r = np.array([0.0, 1.0, 1.0, 0.5, 0.5, 0.5])
    x1 = np.array([0.0, 0.8, 1.5, 1.0, 0.4, 0.5])
    assert overshoot(np.arange(6.0), x1, r) == pytest.approx(0.1, rel=1e-12)


def test_sampled_sine_has_no_jump_and_no_overshoot():
    # Case 2's reference changes by up to 1.2e-3 rad per sample, but smoothly.
    t = np.arange(10000) * 1e-3
    r = (math.pi / 4) * np.sin(math.pi / 2 * t)
    assert overshoot(t, r + 0.05, r) == 0.0


def test_a_sine_sampled_with_gaps_has_no_jump_and_no_overshoot():
    """A real-time record missing samples: across a 40-sample gap the sine moves 40 times
    its per-sample change, which is no jump (it read as one: 'overshoot 1.57 rad')."""
    t = np.arange(10000) * 1e-3
    keep = np.ones(t.size, dtype=bool)
    keep[3000:3040] = keep[8000:8040] = False  # the last one as the sine rises
    t = t[keep]
    r = (math.pi / 4) * np.sin(math.pi / 2 * t)
    assert overshoot(t, r + 0.05, r) == 0.0


def test_step_sampled_like_case1_is_a_jump():
    t = np.arange(10000) * 1e-3
    r = np.where(t >= 5.0, math.pi / 8, 0.0)
    x1 = np.where(t >= 5.2, math.pi / 8 + 1e-3, 0.0)
    assert overshoot(t, x1, r) == pytest.approx(1e-3, rel=1e-9)


def test_empty_window_gives_nan_not_an_error():
    m = metrics(x1=[1.0, 2.0], x1d=[0.0, 0.0], windows=[(5.0, 6.0)])
    for key in ('Me', 'mu', 'sigma', 'Me_raw', 'mu_raw', 'sigma_raw'):
        assert math.isnan(m[key]), key
    assert m['funnel_max_ratio'] == 2.0


def test_every_metric_key_is_reported():
    m = metrics(x1=[0.0, 1.0], x1d=[0.0, 0.0])
    assert tuple(m) == METRIC_KEYS
