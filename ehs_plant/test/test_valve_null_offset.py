# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The true valve's null offset (a scenario's ``true_model.valve_null_offset``): the spool is
centred at ``u = null_offset``, so that command holds the plant at rest (eq 4 has its
equilibrium at x = 0 for a centred spool, no disturbance), and an offset plant driven with
``u`` is, to the bit, the centred plant driven with ``u − offset``."""

from __future__ import annotations

import pytest

from ehs_plant.emulator.cli import _build, _parser
from ehs_plant.simulator import PlantSimulator, ValveTruth, split_true_model
from ehs_runtime.config import load_model
from ehs_runtime.errors import ParameterError

OFFSET = 0.15  # [V]


def _run(sim: PlantSimulator, u: float, steps: int = 500) -> tuple[float, float, float]:
    for _ in range(steps):
        sim.step(u, 1e-3)
    return sim.x


def test_the_offset_command_holds_the_plant_at_rest_and_zero_volts_moves_it():
    model = load_model()
    held = PlantSimulator(model, valve=ValveTruth(null_offset=OFFSET))
    assert _run(held, OFFSET) == (0.0, 0.0, 0.0)
    drifting = PlantSimulator(model, valve=ValveTruth(null_offset=OFFSET))
    x1, x2, _x3 = _run(drifting, 0.0)
    assert x2 < 0.0  # the spool sits 0.15 V to the negative side of its centre
    assert x1 < -1e-3


def test_an_offset_plant_is_the_centred_plant_driven_with_u_minus_the_offset():
    model = load_model()
    offset = PlantSimulator(model, valve=ValveTruth(null_offset=OFFSET))
    centred = PlantSimulator(model)
    for k in range(300):
        u = 0.4 * ((k // 50) % 3 - 1)
        offset.step(u, 1e-3)
        centred.step(u - OFFSET, 1e-3)
        assert offset.x == centred.x
    assert PlantSimulator(model).valve.null_offset == 0.0  # the paper's valve by default


def test_a_scenarios_true_model_splits_into_the_model_and_the_valve():
    model, valve = split_true_model({'J': 0.3, 'valve_null_offset': OFFSET})
    assert (model, valve) == ({'J': 0.3}, {'null_offset': OFFSET})
    assert ValveTruth.from_mapping(valve).null_offset == OFFSET
    with pytest.raises(ParameterError, match='null_offset'):
        ValveTruth.from_mapping({'null_offset': float('nan')})


def test_the_emulated_board_adds_the_scenarios_offset_to_its_calibrations(tmp_path):
    scenario = tmp_path / 's.yaml'
    scenario.write_text(
        'scenario: {name: s, duration: 1.0, reference: {type: constant, value: 0.0},\n'
        f'  true_model: {{J: 0.22, valve_null_offset: {OFFSET}}}}}\n'
    )
    args = _parser().parse_args(['--insecure', '--port', '0', '--scenario', str(scenario)])
    board, _duration = _build(args)
    try:
        calibrated = board.cal.valve.null_offset
        assert board.plant.null_offset == pytest.approx(calibrated + OFFSET, abs=1e-15)
        assert board.plant.sim.params.J == 0.22
    finally:
        board.sock.close()
    args = _parser().parse_args(
        ['--insecure', '--port', '0', '--scenario', str(scenario), '--null-offset', '0.05']
    )
    board, _duration = _build(args)
    try:
        assert board.plant.null_offset == 0.05  # the flag is the absolute value at the DAC
    finally:
        board.sock.close()
