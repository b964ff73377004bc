# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Prescribed performance function and error transformation (eqs 34-41)."""

from __future__ import annotations

import dataclasses
import itertools
import math

import pytest

from ehs_controller.controller import BacksteppingController
from ehs_controller.funnel import (
    funnel_bounds,
    inverse_transform,
    performance,
    rho,
    rho_dot,
    saturate_lambda,
    transform,
    zeta,
)
from ehs_controller.params import load_controller_params
from ehs_runtime.config import load_model

# Eq 34 with the paper's values (section 4.2): ρ = (π/4 − 0.002)·e^(−10t) + 0.002.
PAPER = {'rho0': math.pi / 4.0, 'rho_inf': 0.002, 'phi': 10.0}
BOUNDS = [(1.0, 1.0), (0.5, 2.0), (3.0, 0.25)]


def _grid(v_lower: float, v_upper: float, n: int = 201) -> list[float]:
    """λ strictly inside (−v̲, v̄), reaching 1e-6 of the width from both bounds."""
    width = v_lower + v_upper
    inset = 1e-6 * width
    return [-v_lower + inset + (width - 2 * inset) * i / (n - 1) for i in range(n)]


def test_rho_starts_at_pi_over_4():
    assert rho(0.0, **PAPER) == pytest.approx(0.7853981633974483, rel=1e-15)  # π/4, the paper


def test_rho_tends_to_rho_inf():
    # (π/4)·e^(−50) ≈ 1.5e-22 is far below the rounding of 0.002
    assert rho(5.0, **PAPER) == pytest.approx(0.002, rel=1e-15)
    assert rho(1e3, **PAPER) == 0.002


def test_rho_is_strictly_decreasing_and_positive():
    values = [rho(0.01 * k, **PAPER) for k in range(300)]
    assert all(b < a for a, b in itertools.pairwise(values))
    assert min(values) > 0.002


@pytest.mark.parametrize('t', [0.0, 0.05, 0.1, 0.3, 1.0])
def test_rho_dot_matches_central_difference(t):
    h = 1e-6
    expected = (rho(t + h, **PAPER) - rho(t - h, **PAPER)) / (2 * h)
    assert rho_dot(t, **PAPER) == pytest.approx(expected, rel=1e-7)


def test_performance_returns_rho_and_rho_dot():
    for t in (0.0, 0.123, 2.0):
        r, rd = performance(t, **PAPER)
        assert r == pytest.approx(rho(t, **PAPER), rel=1e-15)
        assert rd == pytest.approx(rho_dot(t, **PAPER), rel=1e-15)


@pytest.mark.parametrize(('v_lower', 'v_upper'), BOUNDS)
def test_transform_and_inverse_round_trip_over_the_funnel(v_lower, v_upper):
    for lam in _grid(v_lower, v_upper):
        z1 = transform(lam, v_lower, v_upper)
        assert math.isfinite(z1)
        assert inverse_transform(z1, v_lower, v_upper) == pytest.approx(lam, abs=1e-12)


@pytest.mark.parametrize(('v_lower', 'v_upper'), BOUNDS)
def test_error_equals_rho_times_s_of_z1(v_lower, v_upper):
    """Eq 37: ε1 = ρ·S(z1), with S written literally as eq 38."""
    r = 0.3
    for lam in _grid(v_lower, v_upper, 41):
        eps1 = lam * r
        z1 = transform(eps1 / r, v_lower, v_upper)
        s = (v_upper * math.exp(z1) - v_lower * math.exp(-z1)) / (math.exp(z1) + math.exp(-z1))
        assert r * s == pytest.approx(eps1, abs=1e-12)


def test_transform_is_zero_at_funnel_centre_and_increasing():
    assert transform(0.0, 1.0, 1.0) == 0.0
    assert transform(0.75, 0.5, 2.0) == pytest.approx(0.0, abs=1e-15)  # centre (v̄ − v̲)/2
    values = [transform(lam, 0.5, 2.0) for lam in _grid(0.5, 2.0)]
    assert all(b > a for a, b in itertools.pairwise(values))


def test_inverse_transform_stays_inside_for_huge_z1():
    assert inverse_transform(1e6, 0.5, 2.0) == 2.0
    assert inverse_transform(-1e6, 0.5, 2.0) == -0.5


@pytest.mark.parametrize(('v_lower', 'v_upper'), BOUNDS)
@pytest.mark.parametrize('r', [0.785, 0.01, 0.002])
def test_zeta_equals_central_difference_of_z1_wrt_epsilon1(v_lower, v_upper, r):
    for lam in _grid(v_lower, v_upper, 21)[1:-1]:
        eps1 = lam * r
        h = 1e-7 * r
        dz = (
            transform((eps1 + h) / r, v_lower, v_upper)
            - transform((eps1 - h) / r, v_lower, v_upper)
        ) / (2 * h)
        assert zeta(lam, r, v_lower, v_upper) == pytest.approx(dz, rel=1e-6)


def test_funnel_bounds_are_inset_by_margin_of_width():
    low, high = funnel_bounds(0.5, 2.0, 1e-3)
    assert low == pytest.approx(-0.5 + 2.5e-3, rel=1e-15)
    assert high == pytest.approx(2.0 - 2.5e-3, rel=1e-15)


def test_saturate_lambda_keeps_lambda_just_inside_and_reports():
    low, high = funnel_bounds(1.0, 1.0, 1e-3)
    assert saturate_lambda(0.3, low, high) == (0.3, False)
    assert saturate_lambda(5.0, low, high) == (high, True)
    assert saturate_lambda(-5.0, low, high) == (low, True)
    lam, violated = saturate_lambda(math.nan, low, high)
    assert violated
    assert lam == 0.0
    for lam in (high, low):
        assert math.isfinite(transform(lam, 1.0, 1.0))
        assert math.isfinite(zeta(lam, 0.002, 1.0, 1.0))


def _funnel_trajectory(params, t0: float, period: float, n: int):
    """``(t, x1d, ẋ1d, x1)``: ``ε1 = 0.7·ρ(τ)·sin(6τ + …)`` of the paper's funnel, with pulses
    of ``1.2·ρ(τ)`` every 0.5 s (outside the funnel, alternately above and below)."""
    for k in range(n):
        tau = k * period
        t = t0 + tau
        x1d = 0.5 * math.sin(0.5 * math.pi * t)
        fill = 1.2 if k % 500 in range(300, 305) else 0.7
        e1 = fill * rho(tau, params.rho0, params.rho_inf, params.phi)
        yield (
            t,
            x1d,
            0.25 * math.pi * math.cos(0.5 * math.pi * t),
            x1d + e1 * math.sin(6.0 * tau + 0.3 * (k // 500)),
        )


@pytest.mark.parametrize(('ppc', 'policy'), [(True, 'fixed'), (False, 'fixed'), (True, 'restart')])
def test_controller_inline_funnel_equals_these_functions_bit_for_bit(ppc, policy):
    """``BacksteppingController.step`` writes eqs 34, 39 and 41 inline (for speed): at every
    sample of a trajectory that leaves the funnel on both sides, its ρ, ρ', λ, z1 and ζ equal
    those of :func:`performance`, :func:`saturate_lambda`, :func:`transform` and :func:`zeta`
    exactly (``==``, not approx)."""
    params = dataclasses.replace(load_controller_params('proposed'), ppc=ppc, funnel_policy=policy)
    ctrl = BacksteppingController(load_model(), params)
    vl, vu = params.v_lower, params.v_upper
    low, high = funnel_bounds(vl, vu, params.lambda_margin)
    t0 = 3.0  # ρ runs from the first sample's time, not from t = 0
    origin, rho_start = t0, params.rho0
    saturated: list[float] = []
    restarts = 0
    for k, (t, x1d, x1d_dot, x1) in enumerate(_funnel_trajectory(params, t0, 1e-3, 3000)):
        if k == 1500:
            ctrl.request_funnel_restart()
        ctrl.step(t, x1d, x1d_dot, x1, x1d_dot, 0.0, 0.0, 0.0, 1e-3)
        assert ctrl.steps == k + 1
        e1 = x1 - x1d
        assert ctrl.epsilon1 == e1
        if ctrl.funnel_restarts > restarts:  # restarted at this sample: ρ = ρs, τ = 0
            restarts += 1
            origin = t
            side = vu if e1 >= 0.0 else vl
            rho_start = max(params.rho0, abs(e1) / (params.restart_fill * side))
            expected_rho = rho_start
            expected_rho_dot = performance(0.0, rho_start, params.rho_inf, params.phi)[1]
        else:
            expected_rho, expected_rho_dot = performance(
                t - origin, rho_start, params.rho_inf, params.phi
            )
        assert ctrl.rho == expected_rho, k
        assert ctrl.rho_dot == expected_rho_dot, k
        lam, violated = saturate_lambda(e1 / expected_rho, low, high)
        if violated:
            saturated.append(lam)
        assert ctrl.funnel_violations == len(saturated), k
        if ppc:
            assert ctrl.lambda_ == lam, k
            assert ctrl.z1 == transform(lam, vl, vu), k
            assert ctrl.zeta == zeta(lam, expected_rho, vl, vu), k
        else:
            assert ctrl.lambda_ == e1 / expected_rho, k
            assert (ctrl.z1, ctrl.zeta) == (e1, 1.0), k
    if policy == 'restart':  # restarts before the edge: the request and the pulses
        assert restarts >= 2
        assert not saturated
    else:
        assert low in saturated
        assert high in saturated
