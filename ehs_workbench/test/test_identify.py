# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""ehs_identify: the fit's model against the plant's, identification of a deviated plant from
the shipped experiment, structural non-identifiability, and refusals of bad input."""

from __future__ import annotations

import json
import math
import random
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from ehs_plant.simulator import PlantConfig, PlantSimulator, ValveTruth
from ehs_runtime.config import load_model
from ehs_workbench.bag.offline import write_offline_bag
from ehs_workbench.identify import cli
from ehs_workbench.identify.data import Experiment, substep_inputs
from ehs_workbench.identify.simulate import FIT_NAMES, Fixed, simulate_segments
from ehs_workbench.offline import run_offline
from ehs_workbench.scenario import Scenario, load_scenario

#: The example deviated rig of the shipped scenario (absolute values): what to find.
TRUTH = dict(load_scenario('identify_deviated').true_model)
#: The goals' tolerances (relative; the null offset absolute [V]).
TOLERANCE = {
    'J': 0.03,
    'B': 0.05,
    'Af': 0.10,
    'beta_e': 0.05,
    'kt': 0.03,
    'Ct': 0.25,
    'valve_null_offset': 0.01,
}


def _bag(scenario: Scenario, folder: Path, name: str) -> Path:
    record = run_offline(scenario, 'proposed')
    path = folder / name
    write_offline_bag(record, scenario, path)
    return path


@pytest.fixture(scope='module')
def deviated_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The shipped 30 s experiment on the deviated plant, as the node graph records it."""
    base = load_scenario('identify_deviated')
    scenario = replace(base, plant=replace(base.plant, seed=3))
    return _bag(scenario, tmp_path_factory.mktemp('identify'), 'deviated')


@pytest.mark.parametrize('bandwidth', [0.0, 300.0])
def test_the_fit_model_steps_as_the_simulated_plant_does(bandwidth: float) -> None:
    """Independent implementations of eq 4 (the plant's scalar RK4 on x3, the fit's lanes on
    P_L; a spool by the plant's RK4 and by the fit's exact solution): a random held input on
    a deviated plant with a null offset, the same trajectory."""
    nominal = load_model()
    truth = nominal.with_overrides({k: v for k, v in TRUTH.items() if k != 'valve_null_offset'})
    valve = ValveTruth(TRUTH['valve_null_offset'], bandwidth=bandwidth, damping=0.6)
    plant = PlantSimulator(truth, config=PlantConfig(substeps=20), valve=valve)
    rng = random.Random(7)
    inputs = [0.0] + [rng.uniform(-3.0, 3.0) for _ in range(399)]  # the spool starts at rest
    theta, p_load = [0.0], [0.0]
    for u in inputs:
        plant.step(u, 1e-3)
        theta.append(plant.x[0])
        p_load.append(plant.x[2] / truth.x3_per_pa)
    values = {**TRUTH, 'valve_lag': 1 / (2 * math.pi * bandwidth) if bandwidth else 0.0}
    values['valve_damping'] = 0.6
    row = np.array([[values[n] if n in values else getattr(truth, n) for n in FIT_NAMES]])
    held = np.repeat(np.array(inputs)[:, None, None], 20, axis=1)  # (L, 20, 1)
    fixed = Fixed(truth.Dm, truth.Ps, truth.friction_gain, truth.sqrt_floor)
    th, _w, pl = simulate_segments(row, np.zeros((1, 1, 3)), held, 1e-3, fixed)
    assert np.ptp(theta) > 0.05  # the input moved it
    rtol = 1e-9 if bandwidth == 0.0 else 1e-6  # RK4's error on the spool
    np.testing.assert_allclose(th[0, 0], theta, rtol=rtol, atol=1e-12)
    np.testing.assert_allclose(pl[0, 0], p_load, rtol=rtol, atol=1e-3 if not bandwidth else 10.0)


def test_a_fast_spool_tends_to_the_papers_valve() -> None:
    """A 5 kHz spool lags ~2ζ/ω = 45 µs: the plant's load pressure under ±2 V steps stays
    within 5 % of the valve without dynamics (eq 4 as published); a 100 Hz one does not."""
    truth = load_model()
    runs = {}
    for bandwidth in (0.0, 5000.0, 100.0):
        plant = PlantSimulator(truth, valve=ValveTruth(bandwidth=bandwidth))
        x3 = []
        for k in range(300):
            plant.step(2.0 if (k // 50) % 2 else -2.0, 1e-3)
            x3.append(plant.x[2])
        runs[bandwidth] = np.array(x3)
    scale = np.max(np.abs(runs[0.0]))
    assert np.max(np.abs(runs[5000.0] - runs[0.0])) < 0.05 * scale
    assert np.max(np.abs(runs[100.0] - runs[0.0])) > 0.2 * scale


def test_a_switch_inside_a_period_is_held_as_its_exact_time_average() -> None:
    """1 V until 0.3 T, then 3 V, on 4 sub-steps: 1, (0.05·1 + 0.2·3)/0.25 = 2.6, 3, 3."""
    nan = np.array([np.nan])
    exp = Experiment(
        Path('x'), 's', 1e-3, nan, nan, nan, np.array([1.0]), np.array([3.0]),
        np.array([0.3]), 0.0, nan,
    )  # fmt: skip
    np.testing.assert_allclose(substep_inputs(exp, 4)[0], [1.0, 2.6, 3.0, 3.0], rtol=1e-12)


def test_the_example_rig_is_one_rig() -> None:
    """case2_deviated runs on the rig identify_deviated identifies (the two YAML files each
    state it: a scenario has no includes)."""
    assert load_scenario('case2_deviated').true_model == TRUTH


def test_the_deviated_plant_is_identified_within_the_goals(
    deviated_bag: Path, tmp_path: Path
) -> None:
    """The issue's goals on the shipped experiment (encoder quantum 1.5e-4 rad, pressure noise
    2e4 Pa per chamber): each parameter within its tolerance, J, B, βe and kt inside their 95 %
    intervals; MODEL.yaml loads as a model and the report has the schema."""
    out, report = tmp_path / 'model.yaml', tmp_path / 'report.json'
    assert cli.main([str(deviated_bag), '--out', str(out), '--json', str(report), '--quiet']) == 0
    doc = json.loads(report.read_text())
    for name, truth in TRUTH.items():
        p = doc['parameters'][name]
        assert p['identifiable'], name
        err = p['value'] - truth if name == 'valve_null_offset' else p['value'] / truth - 1.0
        assert abs(err) <= TOLERANCE[name], (name, p['value'], truth)
        if name in ('J', 'B', 'beta_e', 'kt'):
            lo, hi = p['ci95']
            assert lo <= truth <= hi, (name, p['ci95'], truth)
    model = load_model(out)
    assert model.J == pytest.approx(TRUTH['J'], rel=TOLERANCE['J'])
    assert model.Vt == load_model().Vt  # the datasheet's
    assert not doc['parameters']['valve_bandwidth']['identifiable']  # the plant has no lag
    fit = doc['fit']
    # the identified model explains the data to the sensors' noise; the nominal one does not
    assert fit['identified']['position'] < 0.01 < fit['nominal']['position']
    assert fit['identified']['pressure_a'] < 0.5 * fit['nominal']['pressure_a']
    assert fit['identified']['velocity'] < fit['nominal']['velocity']
    assert set(doc) >= {'parameters', 'fit', 'validation', 'bags'}
    assert 'board_yaml' not in doc  # a simulated plant's bag: no board.yaml to correct


def test_a_spool_lag_is_identified_and_unbiases_the_bulk_modulus(tmp_path: Path) -> None:
    """A 300 Hz spool on the deviated plant: the lag is found (bandwidth within 10 %) and βe
    stays within its goal; without the lag in the model βe is biased by more than 10 %."""
    from ehs_workbench.identify.run import identify

    base = load_scenario('identify')
    lagged = {**TRUTH, 'valve_bandwidth': 300.0}
    bag = _bag(replace(base, true_model=lagged), tmp_path, 'lag')
    ident = identify([bag], load_model())
    lag = ident.intervals['valve_lag']
    assert lag.identifiable
    assert 1.0 / (2 * math.pi * lag.value) == pytest.approx(300.0, rel=0.1)
    assert ident.values['beta_e'] == pytest.approx(TRUTH['beta_e'], rel=TOLERANCE['beta_e'])
    blind = identify([bag], load_model(), free=[n for n in TRUTH])
    assert abs(blind.values['beta_e'] / TRUTH['beta_e'] - 1.0) > 0.10


def test_only_the_ratio_of_bulk_modulus_to_volume_is_identifiable(deviated_bag: Path) -> None:
    """βe and Vt enter eq 4 only as βe/Vt: freed together (the rest held at the truth), both
    are flagged, not invented."""
    from ehs_workbench.identify.run import identify

    held = {k: v for k, v in TRUTH.items() if k not in ('J', 'B', 'beta_e')}
    ident = identify([deviated_bag], load_model(), fix=held, free=('J', 'B', 'beta_e', 'Vt'))
    assert not ident.intervals['beta_e'].identifiable
    assert not ident.intervals['Vt'].identifiable
    assert ident.intervals['J'].identifiable


def _short(tmp_path: Path, name: str, **changes: object) -> Path:
    base = load_scenario('identify')
    return _bag(replace(base, **changes), tmp_path, name)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ('changes', 'message'),
    [
        ({'duration': 1.0}, 'whole segment'),
        ({'duration': 3.0, 'reference': {'type': 'constant', 'value': 0.0}}, 'no excitation'),
    ],
    ids=['cut', 'no-excitation'],
)
def test_bad_bags_get_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], changes: dict, message: str
) -> None:
    bag = _short(tmp_path, 'bad', **changes)
    assert cli.main([str(bag), '--out', str(tmp_path / 'm.yaml'), '--quiet']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert message in err[0], err
    assert not (tmp_path / 'm.yaml').exists()


def test_a_bag_without_pressures_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from ehs_workbench.bag.writer import BagWriter

    bag = _short(tmp_path, 'full', duration=3.0)
    stripped = tmp_path / 'no_pressure'
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader, BagWriter(stripped, custom_data={'scenario': 'identify'}) as out:
        conns = {}
        for conn, t, raw in reader.messages():
            if 'pressure' in conn.topic:
                continue
            if conn.topic not in conns:
                conns[conn.topic] = out.add_topic(conn.topic, conn.msgtype)
            out.write(conns[conn.topic], t, raw)
    assert cli.main([str(stripped), '--out', str(tmp_path / 'm.yaml'), '--quiet']) == 2
    assert 'pressure/a messages' in capsys.readouterr().err


@pytest.mark.parametrize('arg', ['--fix=J', '--fix=Q=1', '--fix=J=nan', '--free=J,Q'])
def test_bad_options_exit_2(tmp_path: Path, arg: str) -> None:
    assert cli.main([str(tmp_path), '--out', str(tmp_path / 'm.yaml'), arg]) == 2


def test_nominal_model_is_the_loop_cores_and_not_the_plant(tmp_path: Path) -> None:
    """A scenario's nominal_model: (a path relative to it, or a mapping) sets the model the
    cores use; the simulated plant stays model.yaml with true_model."""
    from ehs_workbench.node_params import node_parameters
    from ehs_workbench.setup_loop import build_loop

    rig = {'model': {**load_model().as_dict(), 'J': 0.3}}
    (tmp_path / 'rig.yaml').write_text(yaml.safe_dump(rig))
    text = 'scenario: {name: s, duration: 0.1, reference: {type: constant, value: 0.0}, '
    (tmp_path / 's.yaml').write_text(text + 'nominal_model: rig.yaml}')
    scenario = load_scenario(tmp_path / 's.yaml')
    parts = build_loop(scenario, 'proposed')
    assert parts.nominal.J == 0.3
    assert parts.plant.params.J == load_model().J
    params = node_parameters(scenario, 'proposed')
    assert load_model(params['controller']['model_file']).J == 0.3
    assert 'model_file' not in params['plant']
    mapped = Scenario.from_mapping(
        {
            'name': 'm',
            'reference': {'type': 'constant', 'value': 0.0},
            'nominal_model': {'B': 95.0},
        }
    )
    assert mapped.nominal().B == 95.0
    assert load_model(node_parameters(mapped, 'proposed')['estimator']['model_file']).B == 95.0
    assert math.isclose(mapped.with_model(tmp_path / 'rig.yaml').nominal().J, 0.3)
