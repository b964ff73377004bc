# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Convergence on the true plant: steady estimation errors match the linearised error dynamics.

The true plant (ehs_plant.simulator, RK4 at 50 µs) runs open loop under
``u = 3 + 0.5·sin(2πt)`` V with the eq-60 disturbances ``d1 = 500·sin(πt/2)``,
``d2 = 5e5·sin(πt/2)``. The 3 V offset keeps the speed above 0.1 rad/s (checked), outside the
Coulomb band of ``S_f = tanh(100·x2)``, where the linearisation holds with a known slope
(at 1 V the speed crosses zero: see test_digital_stability).

Derivation. With ``e = x − x̂``, ``ẽ1 = d1 − d̂1``, ``ẽ2 = d2 − d̂2`` and, inside the ESMO's
boundary layer, ``tanh(e1/δ) ≈ e1/δ`` (``L = ℓ1/δ``), eqs 13 and 25 linearise to

    e1' = e2 − L·e1
    e2' = a·e2 + ẽ1 − 2ω1·L·e1          a = ∂f2/∂x2 = −B/J − (Af/J)·100·sech²(100·x2)
    ẽ1' = ḋ1 − ω1²·L·e1
    e3' = −c2·e2 + ẽ2 − 2ω2·e3           f̃3 = −c2·e2 (x3 measured), c2 = 4βe·Dm²/(J·Vt)
    ẽ2' = ḋ2 − ω2²·e3

(DESO-BC: ``(L, 2ω1L, ω1²L)`` → ``(3ω, 3ω², ω³)``). SESO-BC, with no ``d1`` state and
``b = ∂(g3·u)/∂x3 = −g3_gain·|u| / (2·(Dm/J)·sqrt(Ps − sgn(u)·P_L))``:

    e1' = e2 − 4ω·e1
    e2' = a·e2 + e3 + d1 − 6ω²·e1
    e3' = −c2·e2 + (b − c3)·e3 + ẽ2 − 4ω³·e1
    ẽ2' = ḋ2 − ω⁴·e1

For a sinusoidal input of amplitude ``A`` at ``w = π/2`` the steady amplitude of error ``j`` is
``A·|G_j(jw)|`` with ``G = (jwI − M)⁻¹·b_in``; both disturbances act at once, so the bound is the
sum ``A1·w·|G_j,ḋ1| + A2·w·|G_j,ḋ2|`` (SESO: ``A1·|G_j,d1|`` for d1 itself). ``a`` and ``b`` vary
slowly along the trajectory: frozen-time analysis, worst case over their observed range. The
allowance of 15 % covers the 1 kHz sampling with interpolated measurements, RK4 and the
frozen-time approximation; the errors must also reach half the predicted level (the linear
analysis predicts the error, it is not a loose bound).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ehs_observers.estimators import ESTIMATOR_KINDS, make_estimator
from ehs_observers.params import ObserverParams

T = 1.0e-3  # s, the sample period of the recordings
D1_AMPLITUDE = 500.0  # rad/s², eq 60
D2_AMPLITUDE = 5.0e5  # rad/s³, eq 60
D_FREQUENCY = math.pi / 2.0  # rad/s, eq 60
OFFSET = 3.0  # V
DURATION = 5.0  # s
SETTLED = 1.0  # s: slowest error pole ≈ −39 1/s (SESO), e^(−39) ≈ 0
ALLOWANCE = 1.15
FLOOR_RATIO = 0.5
PARAMS = ObserverParams()


def _mech_leso_matrix(a: float, g: tuple[float, float, float], c2: float, w2: float):
    return np.array(
        [
            [-g[0], 1.0, 0.0, 0.0, 0.0],
            [-g[1], a, 1.0, 0.0, 0.0],
            [-g[2], 0.0, 0.0, 0.0, 0.0],
            [0.0, -c2, 0.0, -2.0 * w2, 1.0],
            [0.0, 0.0, 0.0, -(w2**2), 0.0],
        ]
    )


def _seso_matrix(a: float, b: float, c2: float, c3: float, w: float):
    return np.array(
        [
            [-4.0 * w, 1.0, 0.0, 0.0],
            [-6.0 * w**2, a, 1.0, 0.0],
            [-4.0 * w**3, -c2, b - c3, 1.0],
            [-(w**4), 0.0, 0.0, 0.0],
        ]
    )


def _response(m: np.ndarray, column: int, amplitude: float) -> np.ndarray:
    """Steady amplitudes of all error states for a unit-input column driven at D_FREQUENCY."""
    g = np.linalg.solve(1j * D_FREQUENCY * np.eye(len(m)) - m, np.eye(len(m))[:, column])
    return amplitude * np.abs(g)


def predicted_amplitudes(kind: str, model, a_range, b_range) -> dict[str, float]:
    """Worst-case (over the frozen a, b) steady error amplitudes: e2, ed1, e3, ed2."""
    w = D_FREQUENCY
    c2, c3 = model.f3_x2, model.f3_x3
    out = dict.fromkeys(('e2', 'ed1', 'e3', 'ed2'), 0.0)
    for a in np.linspace(*a_range, 5):
        if kind == 'seso':
            for b in np.linspace(*b_range, 9):
                m = _seso_matrix(a, b, c2, c3, PARAMS.omega_seso)
                amp = _response(m, 1, D1_AMPLITUDE) + _response(m, 3, D2_AMPLITUDE * w)
                for name, i in (('e2', 1), ('e3', 2), ('ed2', 3)):
                    out[name] = max(out[name], amp[i])
            continue
        if kind == 'esmo_leso':
            ell, wm = PARAMS.ell1 / PARAMS.delta, PARAMS.omega1
            g = (ell, 2.0 * wm * ell, wm * wm * ell)
        else:
            wm = PARAMS.omega_deso
            g = (3.0 * wm, 3.0 * wm**2, wm**3)
        m = _mech_leso_matrix(a, g, c2, PARAMS.omega2)
        amp = _response(m, 2, D1_AMPLITUDE * w) + _response(m, 4, D2_AMPLITUDE * w)
        for name, i in (('e2', 1), ('ed1', 2), ('e3', 3), ('ed2', 4)):
            out[name] = max(out[name], amp[i])
    return out


@pytest.fixture(scope='module')
def recording(open_loop, eq60):
    assert (eq60.d1_amplitude, eq60.d2_amplitude) == (D1_AMPLITUDE, D2_AMPLITUDE)
    assert eq60.d1_frequency == eq60.d2_frequency == D_FREQUENCY
    return open_loop(OFFSET, DURATION)


@pytest.fixture(scope='module')
def window(recording):
    k0 = round(SETTLED / T)
    return range(k0, len(recording.x1))


@pytest.fixture(scope='module')
def frozen_ranges(recording, window, model):
    """Observed range of a = ∂f2/∂x2 and b = ∂(g3·u)/∂x3 along the true trajectory."""
    a_vals, b_vals = [], []
    for k in window:
        tr, u = recording.truth[k], recording.u[k - 1]
        a_vals.append(
            -model.b_over_j
            - model.af_over_j * model.friction_gain / math.cosh(model.friction_gain * tr.x2) ** 2
        )
        load = tr.x3 / model.x3_per_pa
        b_vals.append(
            -model.g3_gain
            * abs(u)
            / (2.0 * model.x3_per_pa * math.sqrt(model.Ps - math.copysign(1.0, u) * load))
        )
    return (min(a_vals), max(a_vals)), (min(b_vals), max(b_vals))


def test_open_loop_speed_stays_outside_the_coulomb_band(recording, window):
    assert min(recording.truth[k].x2 for k in window) > 0.1


@pytest.mark.parametrize('kind', ESTIMATOR_KINDS)
def test_steady_errors_stay_within_the_linearised_error_bound(
    kind, model, recording, window, frozen_ranges, run
):
    estimates = run(make_estimator(kind, model, PARAMS), recording)
    errors = dict.fromkeys(('e2', 'ed1', 'e3', 'ed2'), 0.0)
    for k in window:
        tr, est = recording.truth[k], estimates[k]
        for name, err in (
            ('e2', tr.x2 - est.x2_hat),
            ('ed1', tr.d1 - est.d1_hat),
            ('e3', tr.x3 - est.x3_hat),
            ('ed2', tr.d2 - est.d2_hat),
        ):
            errors[name] = max(errors[name], abs(err))
    predicted = predicted_amplitudes(kind, model, *frozen_ranges)
    if kind == 'seso':
        assert all(estimates[k].d1_hat == 0.0 for k in window)
        del errors['ed1'], predicted['ed1']
    for name, bound in predicted.items():
        assert errors[name] <= ALLOWANCE * bound, (name, errors[name], bound)
        assert errors[name] >= FLOOR_RATIO * bound, (name, errors[name], bound)


def test_esmo_estimates_velocity_better_than_the_deso_at_equal_bandwidth(
    model, recording, window, run
):
    """Paper contribution 2: same ω, smaller velocity error (linear prediction ≈ 3×)."""
    worst = {}
    for kind in ('esmo_leso', 'deso'):
        est = run(make_estimator(kind, model, PARAMS), recording)
        worst[kind] = max(abs(recording.truth[k].x2 - est[k].x2_hat) for k in window)
    # the paper's claim (section 4.2, Figs 8-9): at equal bandwidth the ESMO estimates the
    # velocity better than the linear ESO
    assert worst['esmo_leso'] < 0.5 * worst['deso']
