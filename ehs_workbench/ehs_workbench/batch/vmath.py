# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""``tanh`` in plain arithmetic, so that a compiled loop over runs can be vectorised.

libm's ``tanh`` is a call, which stops LLVM from vectorising the batch engine's loops over
runs (docs/performance.md, "Batch engine"). This one is branch-free arithmetic (both halves
are evaluated and one is selected):

- ``|x| < 0.625``: ``x + x³·P(x²)/Q(x²)``, Cephes' rational approximation (``tanh.c``,
  S. L. Moshier), good to about 1e-16 relative on that interval;
- otherwise ``1 − 2/(e^{2|x|} + 1)``, with ``e^y`` reduced by Cody and Waite (``y = k·ln 2 +
  r``, ``|r| ≤ ln 2 / 2``, ln 2 in two parts), a degree-13 Taylor polynomial in ``r`` and
  ``2^k`` as an exact integer shift; ``|x|`` beyond 20 gives ±1 as libm does.

It is within 2 ulp of libm's ``tanh`` (``test_batch_vmath.py``) and keeps ``tanh``'s odd
symmetry, signed zeros, ±1 at ±inf and NaN. That, not libm's bits, is why the batch engine is
held to the scalar cores within a tolerance (docs/tuning.md §4).
"""

from __future__ import annotations

import math
import os

import numba
import numpy as np

__all__ = ['tanh']

_LN2_HI = 6.93147180369123816490e-01  # ln 2, high part (exact in its 32 leading bits)
_LN2_LO = 1.90821492927058770002e-10  # ln 2 − _LN2_HI
_INV_LN2 = 1.44269504088896338700e00
_SMALL = 0.625  # Cephes' switch between the rational form and the exponential one
_SATURATED = 20.0  # tanh(20) is 1 − 8.5e-18, which rounds to 1.0
# Cephes tanh.c: P(z) = P0·z² + P1·z + P2, Q(z) = z³ + Q0·z² + Q1·z + Q2.
_P0, _P1, _P2 = -9.64399179425052238628e-1, -9.92877231001918586564e1, -1.61468768441708447952e3
_Q0, _Q1, _Q2 = 1.12811678491632931402e2, 2.23548839060100448583e3, 4.84406305325125486048e3


@numba.njit(cache=True, inline='always', error_model='numpy')
def _exp_reduced(y: float) -> float:  # pragma: no cover - compiled
    """``e^y`` for ``0 ≤ y ≤ 40`` (NaN for NaN)."""
    kf = np.floor(y * _INV_LN2 + 0.5)  # a float (math.floor would convert NaN to an integer)
    kf = kf if kf == kf else 0.0  # NaN stays NaN through r; the shift needs an integer
    r = (y - kf * _LN2_HI) - kf * _LN2_LO
    q = 1.0 / 6227020800.0  # 1/13!, then Horner down to 1
    q = q * r + 1.0 / 479001600.0
    q = q * r + 1.0 / 39916800.0
    q = q * r + 1.0 / 3628800.0
    q = q * r + 1.0 / 362880.0
    q = q * r + 1.0 / 40320.0
    q = q * r + 1.0 / 5040.0
    q = q * r + 1.0 / 720.0
    q = q * r + 1.0 / 120.0
    q = q * r + 1.0 / 24.0
    q = q * r + 1.0 / 6.0
    q = q * r + 0.5
    q = q * r + 1.0
    q = q * r + 1.0
    return q * float(np.int64(1) << np.int64(kf))


def _libm_wanted() -> bool:
    """``EHS_BATCH_TANH=libm``: :func:`tanh` is libm's, so the kernels are the scalar cores to
    the bit (the exactness check of docs/tuning.md §4; not vectorised). numba's cache does not
    know the switch, so it needs a ``NUMBA_CACHE_DIR`` of its own."""
    choice = os.environ.get('EHS_BATCH_TANH', '')
    if choice not in ('', 'vmath', 'libm'):
        raise ValueError(f'EHS_BATCH_TANH must be vmath or libm, not {choice!r}')
    if choice == 'libm' and not os.environ.get('NUMBA_CACHE_DIR'):
        raise RuntimeError('EHS_BATCH_TANH=libm needs NUMBA_CACHE_DIR set to a folder of its own')
    return choice == 'libm'


@numba.njit(cache=True, inline='always', error_model='numpy')
def _vector_tanh(x: float) -> float:  # pragma: no cover - compiled
    """``tanh(x)`` within 2 ulp of libm's, vectorisable (see the module docstring)."""
    ax = abs(x)
    ax = _SATURATED if ax > _SATURATED else ax  # NaN passes (the comparison is false)
    z2 = ax * ax
    q = ((z2 + _Q0) * z2 + _Q1) * z2 + _Q2
    e = _exp_reduced(2.0 * ax)
    small = ax < _SMALL
    # one division for both forms: ax + ax·z²·P/Q, or 1 + (−2)/(e^{2|x|} + 1)
    base = ax if small else 1.0
    numerator = ax * z2 * ((_P0 * z2 + _P1) * z2 + _P2) if small else -2.0
    denominator = q if small else e + 1.0
    return math.copysign(base + numerator / denominator, x)


@numba.njit(cache=True, inline='always')
def _libm_tanh(x: float) -> float:  # pragma: no cover - compiled
    return math.tanh(x)


tanh = _libm_tanh if _libm_wanted() else _vector_tanh
