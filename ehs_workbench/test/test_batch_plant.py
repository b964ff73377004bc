# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The batch engine's compiled plant is the scalar PlantSimulator bit for bit."""

from __future__ import annotations

import math
import random
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('numba')

from ehs_plant.simulator import Disturbance, PlantConfig, PlantSimulator, ValveTruth
from ehs_runtime.config import load_model
from ehs_workbench.batch import plant as bp

PAPER_DISTURBANCE = Disturbance(
    enabled=True,
    d1_amplitude=500.0,
    d1_frequency=math.pi / 2,
    d2_amplitude=5e5,
    d2_frequency=math.pi / 2,
)


def _commands(n: int, seed: int, scale: float) -> list[float]:
    rng = random.Random(seed)
    return [scale * math.sin(0.01 * k) + rng.gauss(0.0, 0.3 * scale) for k in range(n)]


def _compare(plant: PlantSimulator, commands: list[float], dt: float) -> int:
    """Step both plants with ``commands``; every output equal. Returns the stiff splits seen."""
    p = bp.pack_plant(plant)
    s = np.zeros(bp.STATE_SIZE)
    bp.plant_reset(s)
    plant.reset()
    for k, u in enumerate(commands):
        y = plant.measure()
        assert bp.plant_measure(p, s) == (y.theta, y.p_a, y.p_b), k
        applied = plant.step(u, dt)
        assert bp.plant_step(p, s, u, dt) == applied, k
        assert (s[bp.S_X1], s[bp.S_X2], s[bp.S_X3]) == plant.x, k
        assert s[bp.S_T] == plant.t
    assert s[bp.S_CLAMPS] == plant.clamp_count
    assert s[bp.S_SATURATIONS] == plant.saturation_count
    assert s[bp.S_REJECTED] == plant.rejected_count
    return plant.clamp_count


def test_paper_plant_under_the_disturbances():
    plant = PlantSimulator(load_model(), PAPER_DISTURBANCE)
    _compare(plant, _commands(3000, 1, 2.0), 1e-3)


def test_deviated_plant_with_sensors_saturation_and_null_offset():
    model = load_model().with_overrides({'J': 0.25, 'B': 80.0, 'beta_e': 4.2e8, 'Af': 30.0})
    config = PlantConfig(substeps=7, valve_limit=1.5, encoder_resolution=1.5e-4)
    plant = PlantSimulator(model, PAPER_DISTURBANCE, config, ValveTruth(null_offset=0.15))
    _compare(plant, _commands(2000, 2, 2.0), 2e-3)
    assert plant.saturation_count > 100


def test_stiff_commands_split_and_clamp():
    """Hundreds of volts drive the load pressure to the supply: the guard splits sub-steps
    and the square-root argument is clamped; the two plants still agree to the bit."""
    plant = PlantSimulator(load_model())
    commands = [300.0 * (1 if (k // 50) % 2 else -1) for k in range(600)]
    commands[100] = math.nan  # rejected: 0 V
    commands[101] = math.inf
    assert _compare(plant, commands, 1e-3) > 0
    assert plant.rejected_count == 2


def test_pressure_noise_and_spool_fall_back():
    with pytest.raises(NotImplementedError, match='pressure noise'):
        bp.pack_plant(PlantSimulator(load_model(), config=PlantConfig(pressure_noise_std=1e4)))
    with pytest.raises(NotImplementedError, match='spool'):
        bp.pack_plant(PlantSimulator(load_model(), valve=ValveTruth(bandwidth=200.0)))


#: How far plant_step_lanes's vectorised sub-steps (vmath.tanh) may part from plant_step
#: (libm's tanh) over the runs below, relative to each state's scale (measured: 1.2e-16).
LANES_TOLERANCE = 1e-11


def _lanes(plants: list[PlantSimulator], commands: list[list[float]], dt: float) -> None:
    """plant_step_lanes on every plant at once against plant_step on each alone: the same
    counters and applied commands, states within LANES_TOLERANCE, a lane switched off mid-run
    left untouched."""
    p = np.ascontiguousarray(np.stack([bp.pack_plant(pl) for pl in plants]).T)
    together = np.zeros((bp.STATE_SIZE, len(plants)))
    apart = np.zeros((bp.STATE_SIZE, len(plants)))
    active = np.ones(len(plants), dtype=np.bool_)
    applied = np.zeros(len(plants))
    scale = np.array([[1.0], [1.0], [1e3]])  # rad, rad/s, rad/s² (x3 of Table 1 reaches 1e3)
    for k in range(len(commands[0])):
        if k == len(commands[0]) // 2:
            active[0] = False  # a lane that ended (diverged) is left as it was
            frozen = together[:, 0].copy()
        u = np.array([c[k] for c in commands])
        bp.plant_step_lanes(p, together, u, dt, active, applied)
        for j in range(len(plants)):
            if active[j]:
                assert applied[j] == bp.plant_step(p[:, j], apart[:, j], u[j], dt), (k, j)
        x, y = together[:3], apart[:3]
        assert np.all(np.abs(x - y) <= LANES_TOLERANCE * np.maximum(np.abs(y), scale)), k
        assert np.array_equal(together[3:], apart[3:]), k  # time and counters
        if not active[0]:
            assert np.array_equal(together[:, 0], frozen)


def test_lanes_in_lockstep_are_each_plant_alone() -> None:
    model = load_model()
    deviated = model.with_overrides({'J': 0.25, 'beta_e': 4.2e8})
    other_w = replace(PAPER_DISTURBANCE, d1_frequency=3.0)
    sat = PlantConfig(valve_limit=1.5, encoder_resolution=1.5e-4)
    shared = [
        PlantSimulator(model, PAPER_DISTURBANCE),
        PlantSimulator(deviated, PAPER_DISTURBANCE, sat, ValveTruth(null_offset=0.15)),
        PlantSimulator(model, replace(PAPER_DISTURBANCE, d1_amplitude=900.0)),
    ]
    stiff = [300.0 * (1 if (k // 50) % 2 else -1) for k in range(600)]
    commands = [_commands(600, 4, 2.0), _commands(600, 5, 2.0), stiff]
    _lanes(shared, commands, 1e-3)  # one sine for all, a lane split by the guard
    mixed = [*shared, PlantSimulator(model, other_w), PlantSimulator(model)]
    _lanes(mixed, [*commands, _commands(600, 6, 2.0), _commands(600, 7, 1.0)], 2e-3)
    coarse = PlantSimulator(model, PAPER_DISTURBANCE, PlantConfig(substeps=7))
    _lanes([*shared, coarse], [*commands, _commands(600, 8, 2.0)], 1e-3)  # other sub-steps
    quiet = [PlantSimulator(model if j % 2 else deviated) for j in range(12)]  # none disturbed
    _lanes(quiet, [_commands(600, 10 + j, 1.0 + 0.2 * j) for j in range(12)], 1e-3)


def test_the_cache_is_dropped_when_a_source_changes(tmp_path: Path) -> None:
    """numba keeps a caller's cache when a callee in another file changes (numba #1833): the
    package drops its cached code whenever any of its sources differs from the stamp's."""
    from ehs_workbench.batch import drop_stale_cache

    (tmp_path / 'kernel.py').write_text('x = 1\n')
    (tmp_path / 'plant.py').write_text('y = 2\n')
    cache = tmp_path / '__pycache__'
    cache.mkdir()
    compiled = [cache / 'kernel.run_kernel-1.py311.nbi', cache / 'kernel.run_kernel-1.py311.0.nbc']
    for path in compiled:
        path.write_bytes(b'old')
    assert drop_stale_cache(tmp_path)  # no stamp yet: nothing is known to be fresh
    assert not any(p.exists() for p in compiled)
    for path in compiled:
        path.write_bytes(b'new')
    assert not drop_stale_cache(tmp_path)  # the same sources: kept
    assert all(p.exists() for p in compiled)
    (tmp_path / 'plant.py').write_text('y = 3\n')  # a callee changed, the caller did not
    assert drop_stale_cache(tmp_path)
    assert not any(p.exists() for p in compiled)
