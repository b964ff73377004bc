# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The optimised step is bit-identical to a line-by-line transcription of docs/spec.md §3."""

from __future__ import annotations

import math
import random

import pytest

from ehs_planner.planner import PlannerParams, TrajectoryPlanner


def _spec_step(p, q, r, r_dot, T, v_plus, v_minus, a_plus, a_minus, law, C):
    """docs/spec.md §3 steps 1-7, transcribed without rearrangement."""
    y = p - r  # 1.
    y_dot = q - r_dot
    w = y / T + y_dot / 2
    b = a_plus if w > 0 else abs(a_minus)  # 2.
    z = w / (T * b)
    c_plus = max(0.0, (v_plus - r_dot) / (T * abs(a_minus)))  # 3.
    c_minus = max(0.0, (r_dot - v_minus) / (T * a_plus))

    def Z(c):  # noqa: N802 - the symbol of docs/spec.md §3
        n = math.ceil(c)
        return n * (c - (n - 1) / 2)

    gamma = min(max(z, -Z(c_plus)), +Z(c_minus))
    m = math.floor((1 + math.sqrt(1 + 8 * abs(gamma))) / 2)  # 4.
    sgn = (gamma > 0) - (gamma < 0)
    nu = -gamma / m - ((m - 1) / 2) * sgn
    v_c = T * b * nu
    delta = y_dot - v_c  # 5.
    A = abs(a_minus) if delta >= 0 else a_plus
    sigma = delta / (T * A)
    if law == 'sat':  # 6.
        u = -A * min(max(sigma, -1.0), 1.0)
    else:
        u = -A * math.tanh(C * sigma)
    out = (p, q, u)  # 7.
    return out, p + T * q + T**2 * u / 2, q + T * u


@pytest.mark.parametrize('law', ['sat', 'tanh'])
@pytest.mark.parametrize(
    'bounds',
    [(30.0, -30.0, 40.0, -40.0), (12.0, -7.0, 60.0, -25.0)],
    ids=['paper', 'asymmetric'],
)
def test_step_is_bit_identical_to_the_literal_spec_algorithm(law, bounds):
    v_plus, v_minus, _a_plus, _a_minus = bounds
    rng = random.Random(31)
    T = 1.0e-3
    limits = dict(zip(('v_max', 'v_min', 'a_max', 'a_min'), bounds, strict=True))
    planner = TrajectoryPlanner(PlannerParams(**limits, law=law, clamp_reference_velocity=False))
    p = q = 0.0
    r = 0.0
    for k in range(20000):
        if k % 500 == 0:
            r = rng.uniform(-5.0, 5.0)  # a new step every 0.5 s ...
        r_dot = rng.choice([0.0, rng.uniform(1.5 * v_minus, 1.5 * v_plus)])  # ... with any ṙ
        expected, p, q = _spec_step(p, q, r, r_dot, T, *bounds, law, 1.0e5)
        assert planner.step(r, r_dot, T) == expected
        assert planner.state == (p, q)
