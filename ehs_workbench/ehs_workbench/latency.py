# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Command latency in the offline simulator: real-time conditions, deterministically.

A scenario's ``latency:`` section (default: none, so the offline loop is unchanged)::

    latency: {fixed: 4.0e-4, jitter: 2.0e-4, distribution: uniform, drop: 0.01,
              dac_update: next_tick, seed: 1}

The command computed from the sample ``t_k`` takes effect at ``t_k + τ_k`` with
``τ_k = fixed + jitter·X_k`` (``X_k`` uniform in [0, 1) or exponential with mean 1), or
never, with probability ``drop``. ``dac_update`` says when the valve changes:

- ``immediate``: at ``t_k + τ_k``, inside the period (the plant integrates the part before
  it under the previous command, the rest under the new one);
- ``next_tick``: at the first period start at or after ``t_k + τ_k`` (for ``τ_k > 0`` at
  least ``t_(k+1)``), as an actuator that updates its DAC once per tick does; the simulated
  plant in real-time mode does this with ``0 < τ ≤ T``.

A command overtaken by a newer one that takes effect first is never applied. The estimator
is given the time average of the voltage over each period (what it would integrate). The
random numbers come from ``numpy.random.default_rng(seed)``, so a run is reproducible.
ROS-free (docs/realtime.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Protocol

import numpy as np

from ehs_runtime.params import Params, param

__all__ = ['CommandPath', 'LatencyParams']


class _Plant(Protocol):
    def step(self, u: float, dt: float) -> float: ...


@dataclass(frozen=True)
class LatencyParams(Params):
    """The ``latency:`` section of a scenario (see the module docstring)."""

    what: ClassVar[str] = 'latency'

    fixed: float = param(0.0, 'fixed command latency', unit='s', ge=0.0, lt=1.0)
    jitter: float = param(0.0, 'scale of the random extra latency', unit='s', ge=0.0, lt=1.0)
    distribution: str = param(
        'uniform',
        'random extra latency: jitter·U[0, 1) or jitter·Exp(1)',
        choices=('uniform', 'exponential'),
    )
    drop: float = param(0.0, 'probability that a command is lost', ge=0.0, lt=1.0)
    dac_update: str = param(
        'immediate',
        'when the valve takes a command: at t_k + tau, or at the next period start',
        choices=('immediate', 'next_tick'),
    )
    seed: int = param(0, 'seed of the random latency and drops', ge=0)


class CommandPath:
    """The commands on their way to the valve, for one run at period ``dt`` [s]."""

    def __init__(self, params: LatencyParams, dt: float) -> None:
        self.params = params
        self.dt = dt
        self._rng = np.random.default_rng(params.seed)
        self._queue: list[tuple[float, int, float]] = []  # (effect time, k, u)
        self._u = 0.0  # the valve voltage now
        self._k_applied = -1
        self.dropped = 0
        self.overtaken = 0

    def submit(self, k: int, u: float, latency: float | None = None) -> None:
        """The command ``u`` computed from sample ``k`` leaves the controller.

        ``latency`` [s]: this command's own latency (one measured in a real-time run, e.g.
        ``bench/study_sample_loss.py --replay``) instead of one drawn from the parameters;
        it is never dropped, and the ``dac_update`` rule still applies.
        """
        p = self.params
        if latency is not None:
            self._enqueue(k, u, k * self.dt + latency)
            return
        x = self._rng.random()
        if p.distribution == 'exponential':
            x = -math.log1p(-x)
        lost = self._rng.random() < p.drop
        if lost:
            self.dropped += 1
            return
        self._enqueue(k, u, k * self.dt + p.fixed + p.jitter * x)

    def _enqueue(self, k: int, u: float, t: float) -> None:
        if self.params.dac_update == 'next_tick' and t > k * self.dt:
            t = math.ceil(t / self.dt - 1e-9) * self.dt
        self._queue.append((t, k, u))

    def advance(self, plant: _Plant, k: int) -> float:
        """Integrate ``plant`` over ``[t_k, t_(k+1)]``; the period's mean voltage."""
        start, end = k * self.dt, (k + 1) * self.dt
        self._queue.sort()
        t, total = start, 0.0
        while self._queue and self._queue[0][0] < end - 1e-12:
            effect, k_cmd, u = self._queue.pop(0)
            if k_cmd < self._k_applied:
                self.overtaken += 1
                continue
            if effect > t + 1e-12:
                total += plant.step(self._u, effect - t) * (effect - t)
                t = effect
            self._u, self._k_applied = u, k_cmd
        if t == start:  # one voltage over the whole period: exactly that voltage
            return plant.step(self._u, self.dt)
        total += plant.step(self._u, end - t) * (end - t)
        return total / self.dt
