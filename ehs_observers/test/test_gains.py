# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Observer gains: the linear error dynamics have the poles the bandwidth parametrisation says.

Without the model's stiffness (``∂f2/∂x2``, ``∂f3/∂x2``) every ESO's error dynamics is the
companion matrix of its gains, whose characteristic polynomial must be ``(s + ω)^n``. The
Jacobians of the observers' own right-hand sides (``derivative``) with respect to their states
must be that companion matrix, which checks that the code uses the gains it reports.
"""

from __future__ import annotations

import numpy as np
import pytest

from ehs_observers.deso import Deso
from ehs_observers.esmo import Esmo
from ehs_observers.leso import Leso
from ehs_observers.params import ObserverParams
from ehs_observers.seso import Seso

PARAMS = ObserverParams(omega1=400.0, omega2=350.0, omega_deso=300.0, omega_seso=250.0)


def companion(gains) -> np.ndarray:
    """Error matrix of ``x̂_i' = x̂_(i+1) + g_i·(y − x̂1)`` on a chain of integrators."""
    n = len(gains)
    a = np.diag(np.ones(n - 1), 1)
    a[:, 0] = -np.asarray(gains, dtype=float)
    return a


def jacobian(fun, x, h) -> np.ndarray:
    """Central-difference Jacobian of ``fun(*x)`` (a tuple-valued function)."""
    x = np.asarray(x, dtype=float)
    cols = []
    for i in range(len(x)):
        dx = np.zeros_like(x)
        dx[i] = h
        cols.append((np.array(fun(*(x + dx))) - np.array(fun(*(x - dx)))) / (2.0 * h))
    return np.column_stack(cols)


def assert_poles_at(a: np.ndarray, pole: float, order: int) -> None:
    np.testing.assert_allclose(np.poly(a), np.poly([pole] * order), rtol=1e-12)
    # a repeated root is ill-conditioned: eigvals scatter by ~|pole|·eps^(1/order)
    np.testing.assert_allclose(np.linalg.eigvals(a), pole, atol=1e-2 * abs(pole))


@pytest.fixture
def stiffness_free(model):
    """The nominal model with negligible friction and hydraulic coupling."""
    return model.with_overrides({'B': 1e-9, 'Af': 1e-9, 'beta_e': 1e-9})


def test_deso_error_poles_are_a_triple_pole_at_minus_omega(model):
    w = PARAMS.omega_deso
    gains = Deso(model, PARAMS).gains
    assert gains == pytest.approx((3 * w, 3 * w**2, w**3), rel=1e-15)
    assert_poles_at(companion(gains), -w, 3)


def test_seso_error_poles_are_a_quadruple_pole_at_minus_omega(model):
    w = PARAMS.omega_seso
    gains = Seso(model, PARAMS).gains
    assert gains == pytest.approx((4 * w, 6 * w**2, 4 * w**3, w**4), rel=1e-15)
    assert_poles_at(companion(gains), -w, 4)


def test_leso_error_poles_are_a_double_pole_at_minus_omega2(model):
    w = PARAMS.omega2
    l1, l2 = Leso(model, PARAMS).gains
    # eq 25 with f̃3 = 0: e3' = ẽ2 − 2ω2·e3, ẽ2' = −ω2²·e3 (A2 of eq 26, scaled by ω2)
    assert_poles_at(np.array([[-l1, 1.0], [-l2, 0.0]]), -w, 2)


def test_esmo_sliding_mode_reduced_dynamics_has_a_double_pole_at_minus_omega1(model):
    """Eq 17-18: on the sliding surface ``ℓ1·s_eq = x̃2``, so ``x̃2' = x̃e1 − (k2/k1)·x̃2``,
    ``x̃e1' = −(k3/k1)·x̃2`` (with f̃2 = 0); in the scaled error ``ε = (x̃2, x̃e1/ω1)`` that is
    ``ω1·A1`` with ``A1 = [[−2, 1], [−1, 0]]``."""
    k1, k2, k3 = Esmo(model, PARAMS).gains
    w = PARAMS.omega1
    reduced = np.array([[-k2 / k1, 1.0], [-k3 / k1, 0.0]])
    scale = np.diag([1.0, 1.0 / w])
    scaled = scale @ reduced @ np.linalg.inv(scale)
    np.testing.assert_allclose(scaled, w * np.array([[-2.0, 1.0], [-1.0, 0.0]]), rtol=1e-12)
    assert_poles_at(reduced, -w, 2)


def test_esmo_boundary_layer_linearisation_uses_ell1_over_delta(model):
    esmo = Esmo(model, PARAMS)
    k1, k2, k3 = esmo.gains
    w, ell, d = PARAMS.omega1, PARAMS.ell1, PARAMS.delta
    assert (k1, k2, k3) == pytest.approx((ell, 2 * w * ell, w * w * ell), rel=1e-15)
    assert esmo.linear_gains == pytest.approx((ell / d, 2 * w * ell / d, w * w * ell / d))


def test_deso_right_hand_side_jacobian_is_the_companion_matrix(stiffness_free):
    deso = Deso(stiffness_free, PARAMS)
    jac = jacobian(lambda a, b, c: deso.derivative(0.0, 0.0, a, b, c), (0.0, 0.0, 0.0), 1e-6)
    np.testing.assert_allclose(jac, companion(deso.gains), rtol=1e-6, atol=1e-6)


def test_esmo_right_hand_side_jacobian_is_the_linearised_companion_matrix(stiffness_free):
    esmo = Esmo(stiffness_free, PARAMS)
    # h ≪ δ keeps tanh in its linear range
    jac = jacobian(lambda a, b, c: esmo.derivative(0.0, 0.0, a, b, c), (0.0, 0.0, 0.0), 1e-9)
    np.testing.assert_allclose(jac, companion(esmo.linear_gains), rtol=1e-6, atol=1e-6)


def test_seso_right_hand_side_jacobian_is_the_companion_matrix(stiffness_free):
    seso = Seso(stiffness_free, PARAMS)
    jac = jacobian(
        lambda a, b, c, d: seso.derivative(0.0, 0.0, a, b, c, d), (0.0, 0.0, 0.0, 0.0), 1e-6
    )
    np.testing.assert_allclose(jac, companion(seso.gains), rtol=1e-6, atol=1e-6)


def test_leso_right_hand_side_jacobian_matches_its_gains(stiffness_free):
    leso = Leso(stiffness_free, PARAMS)
    l1, l2 = leso.gains
    jac = jacobian(lambda a, b: leso.derivative(0.0, 0.0, 0.0, a, b), (0.0, 0.0), 1e-6)
    np.testing.assert_allclose(jac, [[-l1, 1.0], [-l2, 0.0]], rtol=1e-9)


def test_deso_friction_stiffness_moves_the_poles_as_derived(model):
    """With ``a = ∂f2/∂x2`` the DESO's error polynomial is
    ``s³ + (3ω − a)·s² + 3ω·(ω − a)·s + ω³`` (module docstring of deso.py)."""
    deso = Deso(model, PARAMS)
    w = PARAMS.omega_deso
    a = -(model.b_over_j + model.af_over_j * model.friction_gain)  # slope at x2 = 0
    jac = jacobian(lambda p, q, r: deso.derivative(0.0, 0.0, p, q, r), (0.0, 0.0, 0.0), 1e-8)
    expected = [1.0, 3 * w - a, 3 * w * (w - a), w**3]
    np.testing.assert_allclose(np.poly(jac), expected, rtol=1e-6)
