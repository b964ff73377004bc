# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""A valve that switches inside a period (``dac_update: immediate``): the estimator integrates
what was applied, the time average the driver publishes in ``valve/applied``."""

from __future__ import annotations

import math

import pytest

from ehs_hardware.safety import period_mean
from ehs_observers.estimators import ESTIMATOR_KINDS, make_estimator, step_switched
from ehs_observers.params import load_observer_params
from ehs_runtime import contract, wire
from ehs_runtime.config import load_model

T = 1.0e-3
BEFORE, AFTER, FRACTION = 0.0, 2.0, 0.6  # the valve switched 0.6 ms into the period


def test_the_estimators_input_is_the_mean_of_the_drivers_report() -> None:
    """The estimator node reads the ``servo_valve`` entry (wire.labelled), which is the mean."""
    encode = wire.JointStateEncoder(contract.APPLIED_DETAIL_NAMES, 'effort').encode
    mean = period_mean(BEFORE, AFTER, FRACTION)
    buf = encode(5_000_000, mean, BEFORE, AFTER, FRACTION * T, 4.0e6)
    _t, names, _position, _velocity, effort = wire.read_joint_state(buf)
    u = wire.labelled(names, effort, contract.VALVE_NAME.encode())
    assert u == pytest.approx(BEFORE * FRACTION + AFTER * (1.0 - FRACTION), abs=1e-15)
    assert u == mean


@pytest.mark.parametrize('kind', ESTIMATOR_KINDS)
def test_a_switch_inside_a_period_is_integrated_in_its_two_pieces(kind: str) -> None:
    """Reference: the same observer integrated in 1 µs steps under the piecewise input (its
    integration converged). ``step_switched`` (what the estimator node does when the driver
    reports a switch) lands on it; one step with the value after the switch, what a driver
    claiming its command would give, does not, and the mean alone is only part of the way."""
    model, params = load_model(), load_observer_params()
    x1_0, x3_0, x1_1, x3_1 = 0.1, 5.0, 0.1002, 5.5

    def settled():
        est = make_estimator(kind, model, params)
        est.reset(x1_0, x3_0)
        for _ in range(20):  # settle on a constant state first
            est.step(x1_0, x3_0, 0.0, T)
        return est

    def at(f: float) -> tuple[float, float]:
        return x1_0 + f * (x1_1 - x1_0), x3_0 + f * (x3_1 - x3_0)

    fine = settled()
    n = 1000
    for i in range(1, n + 1):
        u = BEFORE if (i - 0.5) / n < FRACTION else AFTER
        out = fine.step(*at(i / n), u, T / n)
    reference = tuple(out)
    switched = tuple(
        step_switched(settled(), (x1_0, x3_0), x1_1, x3_1, (BEFORE, AFTER, FRACTION * T), T)
    )
    after = tuple(settled().step(x1_1, x3_1, AFTER, T))
    mean = tuple(settled().step(x1_1, x3_1, period_mean(BEFORE, AFTER, FRACTION), T))

    def distance(a: tuple[float, ...]) -> float:
        return math.sqrt(sum((x - y) ** 2 for x, y in zip(a, reference, strict=True)))

    assert distance(switched) < 0.01 * distance(after)
    assert distance(switched) < 0.05 * distance(mean)


def test_step_switched_refuses_a_switch_outside_the_period() -> None:
    est = make_estimator('esmo_leso', load_model(), load_observer_params())
    est.reset(0.0, 0.0)
    with pytest.raises(ValueError, match='outside'):
        step_switched(est, (0.0, 0.0), 0.0, 0.0, (0.0, 1.0, T), T)
    with pytest.raises(ValueError, match='non-finite'):
        step_switched(est, (0.0, 0.0), 0.0, 0.0, (math.nan, 1.0, 0.5 * T), T)
