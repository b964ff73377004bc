# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""vmath.tanh against libm's tanh (math.tanh, the scalar cores' own): within 2 ulp over the
whole double range, and tanh's exact properties (odd, signed zeros, ±1 at ±inf, NaN)."""

from __future__ import annotations

import math

import numpy as np
import pytest

numba = pytest.importorskip('numba')

from ehs_workbench.batch import vmath  # noqa: E402


@numba.njit(error_model='numpy')
def _apply(x: np.ndarray) -> np.ndarray:
    out = np.empty_like(x)
    for i in range(x.size):
        out[i] = vmath.tanh(x[i])
    return out


def _arguments() -> np.ndarray:
    rng = np.random.default_rng(7)
    magnitudes = np.concatenate(
        [
            rng.uniform(0.0, 1.0, 200_000),  # both sides of the switch at 0.625
            rng.uniform(0.0, 25.0, 200_000),  # up to saturation
            10.0 ** rng.uniform(-310.0, 3.0, 200_000),  # subnormals to far beyond
            np.nextafter(0.625, [0.0, 1.0]),
            [0.625, 19.0, 19.06, 20.0, 5e-324, 2.2e-308, 1e-8],
        ]
    )
    return np.concatenate([magnitudes, -magnitudes])


def test_within_two_ulp_of_libm() -> None:
    x = _arguments()
    got = _apply(x)
    want = np.array([math.tanh(v) for v in x])
    ulp = np.abs(got - want) / np.spacing(np.abs(want))
    assert ulp.max() <= 2.0, x[np.argmax(ulp)]
    assert (got == want).mean() > 0.5  # mostly the same double


def test_exact_properties() -> None:
    x = _arguments()
    assert np.array_equal(_apply(-x), -_apply(x))  # odd, to the bit
    special = _apply(np.array([0.0, -0.0, math.inf, -math.inf, math.nan, 1e300, -1e300]))
    assert math.copysign(1.0, special[0]) == 1.0  # +0.0
    assert math.copysign(1.0, special[1]) == -1.0  # -0.0
    assert list(special[:2]) == [0.0, 0.0]
    assert list(special[[2, 3, 5, 6]]) == [1.0, -1.0, 1.0, -1.0]
    assert math.isnan(special[4])
    assert np.all(np.abs(_apply(x)) <= 1.0)
