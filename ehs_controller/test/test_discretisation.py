# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Exact one-period transition of the command filters and compensators (eqs 43, 47)."""

from __future__ import annotations

import math

import pytest

from ehs_controller.discretisation import (
    compensator_coefficients,
    exp_convolution,
    exp_convolution2,
)
from ehs_runtime.errors import ParameterError

H = 1e-3


def _psi_closed(p: float, q: float, h: float) -> float:
    return (math.exp(-q * h) - math.exp(-p * h)) / (p - q)


def _chi_closed(rates: tuple[float, float, float], h: float) -> float:
    """Second divided difference of e^(−hx): Σ f(r_i)/Π_(j≠i)(r_i − r_j)."""
    total = 0.0
    for i, ri in enumerate(rates):
        den = 1.0
        for j, rj in enumerate(rates):
            if j != i:
                den *= ri - rj
        total += math.exp(-h * ri) / den
    return total


@pytest.mark.parametrize(
    ('p', 'q'), [(350.0, 1000.0), (1000.0, 250.0), (350.0, 250.0), (0.0, 5e4)]
)
def test_exp_convolution_matches_closed_form_for_distinct_rates(p, q):
    assert exp_convolution(p, q, H) == pytest.approx(_psi_closed(p, q, H), rel=1e-12)


def test_exp_convolution_of_equal_rates_is_h_exp():
    assert exp_convolution(400.0, 400.0, H) == pytest.approx(H * math.exp(-0.4), rel=1e-15)


def test_exp_convolution_is_continuous_at_equal_rates():
    near = exp_convolution(400.0, 400.0 + 1e-9, H)
    assert near == pytest.approx(H * math.exp(-0.4), rel=1e-11)


@pytest.mark.parametrize(
    'rates', [(350.0, 250.0, 1000.0), (1000.0, 350.0, 250.0), (10.0, 2000.0, 5e4)]
)
def test_exp_convolution2_matches_closed_form_for_distinct_rates(rates):
    assert exp_convolution2(*rates, H) == pytest.approx(_chi_closed(rates, H), rel=1e-10)


def test_exp_convolution2_of_equal_rates_is_half_h_squared_exp():
    expected = 0.5 * H * H * math.exp(-1.0)
    assert exp_convolution2(1000.0, 1000.0, 1000.0, H) == pytest.approx(expected, rel=1e-15)


def test_exp_convolution2_is_continuous_across_series_threshold():
    # Spreads just below and above the switch between series and difference quotient.
    for spread in (0.9e-3, 1.1e-3, 1e-2):
        rates = (1000.0, 1000.0 + 0.4 * spread / H, 1000.0 + spread / H)
        assert exp_convolution2(*rates, H) == pytest.approx(_chi_closed(rates, H), rel=1e-9)


def _rk4_compensator(state, zeta, k1, k2, c, h, n):
    """Fine RK4 of w1' = −c·w1, w2' = −c·w2, ξ2' = −k2·ξ2 + w2, ξ1' = −k1·ξ1 + ζ·(w1 + ξ2)."""

    def deriv(s):
        xi1, xi2, w1, w2 = s
        return (-k1 * xi1 + zeta * (w1 + xi2), -k2 * xi2 + w2, -c * w1, -c * w2)

    dt = h / n
    s = state
    for _ in range(n):
        a = deriv(s)
        b = deriv(tuple(x + 0.5 * dt * d for x, d in zip(s, a, strict=True)))
        cc = deriv(tuple(x + 0.5 * dt * d for x, d in zip(s, b, strict=True)))
        d = deriv(tuple(x + dt * d for x, d in zip(s, cc, strict=True)))
        s = tuple(
            x + dt / 6 * (p + 2 * q + 2 * r + w)
            for x, p, q, r, w in zip(s, a, b, cc, d, strict=True)
        )
    return s


@pytest.mark.parametrize(
    ('k1', 'k2', 'Tf', 'dt'),
    [
        (350.0, 250.0, 1e-3, 1e-3),  # the paper
        (1000.0, 1000.0, 1e-3, 1e-3),  # all rates equal
        (350.0, 350.0, 2e-3, 5e-4),  # k1 = k2
    ],
)
def test_coefficients_reproduce_fine_rk4_of_the_compensator_ode(k1, k2, Tf, dt):
    co = compensator_coefficients(k1, k2, Tf, dt)
    zeta = 37.0
    xi1, xi2, w1, w2 = 0.3, -2.0, 5.0, -800.0
    ref = _rk4_compensator((xi1, xi2, w1, w2), zeta, k1, k2, 1.0 / Tf, dt, 2000)
    new_xi1 = co.xi1_decay * xi1 + zeta * (
        co.xi1_from_xi2 * xi2 + co.xi1_from_w1 * w1 + co.xi1_from_w2 * w2
    )
    new_xi2 = co.xi2_decay * xi2 + co.xi2_from_w2 * w2
    assert new_xi1 == pytest.approx(ref[0], rel=1e-10)
    assert new_xi2 == pytest.approx(ref[1], rel=1e-10)
    assert co.filter_decay * w1 == pytest.approx(ref[2], rel=1e-10)
    assert co.filter_decay * w2 == pytest.approx(ref[3], rel=1e-10)


@pytest.mark.parametrize('bad', [0.0, -1e-3, math.nan, math.inf])
def test_coefficients_reject_non_positive_period(bad):
    with pytest.raises(ParameterError, match='dt'):
        compensator_coefficients(350.0, 250.0, 1e-3, bad)
