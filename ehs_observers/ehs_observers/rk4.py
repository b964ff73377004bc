# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The RK4 grid every observer integrates on (docs/spec.md §2.6).

Each observer's ``advance`` integrates its ODE over one sample interval ``dt`` with ``n``
classical RK4 sub-steps of length ``h = dt/n``; the stages sit at the sub-step start, twice at
its midpoint and at its end, and the update weighs them ``h/6·(k1 + 2·(k2 + k3) + k4)``. The
mechanical observer and the LESO must use the same grid for their cascade to be RK4 of the
joint system, so the grid is computed here once.
"""

from __future__ import annotations

__all__ = ['rk4_sizes']


def rk4_sizes(dt: float, n: int) -> tuple[float, float, float]:
    """``(h, h/2, h/6)`` of ``n`` RK4 sub-steps over an interval of ``dt`` [s]."""
    h = dt / n
    return h, 0.5 * h, h / 6.0
