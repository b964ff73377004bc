# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Shared fixtures: the nominal model and open-loop recordings of the true plant."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import NamedTuple

import pytest

from ehs_observers.estimators import Estimate
from ehs_plant.simulator import Disturbance, PlantSimulator, Truth
from ehs_runtime.config import load_model
from ehs_runtime.model import ModelParams, x3_from_pressures

T = 1.0e-3
D1_AMPLITUDE = 500.0
D2_AMPLITUDE = 5.0e5
D_FREQUENCY = math.pi / 2.0
COMMAND_AMPLITUDE = 0.5
COMMAND_FREQUENCY = 2.0 * math.pi


class Recording(NamedTuple):
    """Samples ``k = 0..N`` of an open-loop run: measurements, applied commands, truth."""

    x1: list[float]
    x3: list[float]
    u: list[float]  # u[k] applied over [t_k, t_(k+1)]
    truth: list[Truth]


def eq60_disturbance() -> Disturbance:
    """The paper's eq-60 disturbances: d1 = 500 sin(πt/2), d2 = 5e5 sin(πt/2)."""
    return Disturbance(
        enabled=True,
        d1_amplitude=D1_AMPLITUDE,
        d1_frequency=D_FREQUENCY,
        d2_amplitude=D2_AMPLITUDE,
        d2_frequency=D_FREQUENCY,
    )


@functools.lru_cache(maxsize=8)
def _record(offset: float, duration: float, disturbed: bool) -> Recording:
    model = load_model()
    plant = PlantSimulator(model, eq60_disturbance() if disturbed else Disturbance())
    n = round(duration / T)
    x1: list[float] = []
    x3: list[float] = []
    u: list[float] = []
    truth: list[Truth] = []
    for k in range(n + 1):
        y = plant.measure()
        x1.append(y.theta)
        x3.append(x3_from_pressures(y.p_a, y.p_b, model))
        truth.append(plant.truth())
        command = offset + COMMAND_AMPLITUDE * math.sin(COMMAND_FREQUENCY * k * T)
        u.append(plant.step(command, T))
    return Recording(x1, x3, u, truth)


def run_estimator(estimator, rec: Recording) -> list[Estimate]:
    """Estimates at every sample, in the documented order (reset at k = 0, then step)."""
    out = [estimator.reset(rec.x1[0], rec.x3[0])]
    step = estimator.step
    for k in range(1, len(rec.x1)):
        out.append(step(rec.x1[k], rec.x3[k], rec.u[k - 1], T))
    return out


@pytest.fixture(scope='session')
def model() -> ModelParams:
    return load_model()


@pytest.fixture(scope='session')
def open_loop() -> Callable[[float, float], Recording]:
    """``open_loop(offset, duration)``: the true plant under ``u = offset + 0.5·sin(2πt)`` V
    with the eq-60 disturbances, sampled at 1 kHz (cached per session)."""

    def record(offset: float, duration: float) -> Recording:
        return _record(offset, duration, True)

    return record


@pytest.fixture(scope='session')
def eq60() -> Disturbance:
    return eq60_disturbance()


@pytest.fixture(scope='session')
def run() -> Callable[..., list[Estimate]]:
    return run_estimator
