# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Digital stability at 1 kHz: why the observer ODEs are sub-stepped (docs/spec.md §2).

Linearised inside the boundary layer (``tanh(e1/δ) ≈ e1/δ``, ``L = ℓ1/δ = 1e4 1/s``), the ESMO
error dynamics (eq 13) has the characteristic polynomial
``s³ + (L − a)·s² + L·(2ω1 − a)·s + ω1²·L`` with ``a = ∂f2/∂x2 ∈ [−5450, −450] 1/s``. Its
fast pole (≈ −9000 1/s) lies far outside RK4's stability region for ``h = 1 ms``
(``|R(hλ)| ≈ 180``) and inside it for the default 5 sub-steps (``h = 200 µs``). The runs use the
open-loop command of docs/spec.md §2.6, ``u = 1 + 0.5·sin(2πt)`` V with the eq-60
disturbances, under which the speed crosses zero (the friction slope sweeps its whole range).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ehs_observers.estimators import ESTIMATOR_KINDS, make_estimator
from ehs_observers.params import ObserverParams

T = 1.0e-3
SETTLED = round(1.0 / T)


def rk4_amplification(z: complex) -> float:
    """``|R(z)|`` of classical RK4, ``R(z) = 1 + z + z²/2 + z³/6 + z⁴/24``."""
    return abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)


def esmo_error_poles(params: ObserverParams, a: float) -> np.ndarray:
    big_l, w = params.ell1 / params.delta, params.omega1
    return np.roots([1.0, big_l - a, big_l * (2 * w - a), w * w * big_l])


@pytest.fixture(scope='module')
def recording(open_loop):
    return open_loop(1.0, 10.0)


@pytest.mark.parametrize('a', [-450.0, -5450.0])
def test_rk4_amplifies_the_fast_esmo_error_pole_with_one_step_and_damps_it_with_the_default(a):
    default = ObserverParams()
    poles = esmo_error_poles(default, a)
    assert min(poles.real) < -7000.0  # the boundary-layer pole of docs/spec.md §2
    one_step = max(rk4_amplification(T * p) for p in poles)
    sub_stepped = max(rk4_amplification(T / default.substeps * p) for p in poles)
    assert one_step > 100.0
    assert sub_stepped < 1.0


def test_speed_crosses_the_coulomb_band_in_this_run(recording):
    speeds = [tr.x2 for tr in recording.truth[SETTLED:]]
    assert min(speeds) < -0.1 < 0.1 < max(speeds)


@pytest.mark.parametrize('kind', ESTIMATOR_KINDS)
def test_default_substeps_keep_every_estimator_bounded_for_10_s(kind, model, recording, run):
    """Bounded: finite, and within a few times the linear steady levels of
    test_convergence (e2 ≈ 4e-3/1.2e-2/4e-2 rad/s, d̂2 error ≈ 5e3/8e3/1e5 rad/s³);
    SESO's x̂3 carries d1 (≤ 500 rad/s²) by construction."""
    estimates = run(make_estimator(kind, model, ObserverParams()), recording)
    assert all(math.isfinite(v) for est in estimates for v in est)
    pairs = list(zip(recording.truth[SETTLED:], estimates[SETTLED:], strict=True))
    assert max(abs(tr.x2 - est.x2_hat) for tr, est in pairs) < 0.1
    assert max(abs(tr.d2 - est.d2_hat) for tr, est in pairs) < 1.5e5
    if kind == 'seso':
        assert max(abs(tr.x3 - est.x3_hat) for tr, est in pairs) < 1.2 * 500.0
    else:
        assert max(abs(tr.d1 - est.d1_hat) for tr, est in pairs) < 100.0
        assert max(abs(tr.x3 - est.x3_hat) for tr, est in pairs) < 50.0


def test_one_rk4_step_per_period_makes_the_esmo_unstable(model, recording, run):
    """The fast mode's amplification (≈ 180 per step) makes x̂1 overshoot by ≫ δ every step;
    tanh bounds the injection, so the instability shows as a chattering limit cycle whose
    velocity error is two orders of magnitude above the sub-stepped observer's."""
    errors = {}
    for substeps in (1, ObserverParams().substeps):
        est = run(make_estimator('esmo_leso', model, ObserverParams(substeps=substeps)), recording)
        errors[substeps] = max(
            abs(tr.x2 - e.x2_hat)
            for tr, e in zip(recording.truth[SETTLED:], est[SETTLED:], strict=True)
        )
    assert errors[1] > 0.5
    assert errors[1] > 100.0 * errors[ObserverParams().substeps]


@pytest.mark.parametrize('kind', ESTIMATOR_KINDS)
def test_default_substeps_match_a_fine_grid(kind, model, recording, run):
    """Discretisation adds < 5 % of the linear steady error levels (test_convergence):
    x̂2 2e-4 rad/s, d̂1 0.25 rad/s², x̂3 0.2 rad/s², d̂2 250 rad/s³."""
    coarse = run(make_estimator(kind, model, ObserverParams()), recording)
    fine = run(make_estimator(kind, model, ObserverParams(substeps=40)), recording)
    diff = np.abs(np.array(coarse) - np.array(fine)).max(axis=0)
    np.testing.assert_array_less(diff[1:], [2e-4, 0.25, 0.2, 250.0])
