# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""One control period under a valve input that switches inside it (``dac_update: immediate``).

A command written on arrival switches the valve part-way through a period; the plant then
sees a piecewise-constant input, integrated here one constant segment at a time with
:meth:`PlantSimulator.step` (zero-order hold on each segment).
"""

from __future__ import annotations

from collections.abc import Sequence

from ehs_plant.simulator import PlantSimulator

__all__ = ['step_piecewise']


def step_piecewise(
    sim: PlantSimulator, dt: float, u_start: float, switches: Sequence[tuple[float, float]]
) -> float:
    """Integrate ``[t, t + dt]`` starting with input ``u_start`` [V].

    ``switches`` are ``(offset, u)`` pairs, ``offset`` in [0, dt) seconds after the start of
    the period, in time order: from ``offset`` on the input is ``u``. Returns the input held
    at the end of the period.
    """
    u = u_start
    done = 0.0
    for offset, u_next in switches:
        if not 0.0 <= offset < dt:
            raise ValueError(f'switch at {offset!r} s lies outside the period [0, {dt})')
        if offset < done:
            raise ValueError('switches must be in time order')
        if offset > done:
            sim.step(u, offset - done)
            done = offset
        u = u_next
    sim.step(u, dt - done)
    return u
