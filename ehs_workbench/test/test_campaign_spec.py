# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Campaign files, draws, run outcomes and report statistics (no process pool).

The end-to-end runs (local pool, Dask, resume, a killed worker) are in test_campaign_runs.py.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import yaml

from ehs_runtime.config import load_model
from ehs_runtime.errors import ConfigError, ParameterError
from ehs_workbench.campaign.cluster import ClusterError, check_cluster, package_fingerprint
from ehs_workbench.campaign.execute import make_tasks, run_task
from ehs_workbench.campaign.report import summarize, wilson
from ehs_workbench.campaign.sampling import apply_draw, draws
from ehs_workbench.campaign.spec import load_campaign
from ehs_workbench.campaign.store import row_schema
from ehs_workbench.latency import LatencyParams
from ehs_workbench.offline import run_offline

NOMINAL = load_model()


@pytest.fixture
def write_campaign(short_case2):
    """``write_campaign(folder, **campaign keys)``: a campaign on a 0.3 s case 2."""

    def write(folder: Path, **overrides: object) -> Path:
        short_case2(folder, 0.3, (0.1, 0.3))
        return _campaign_file(folder, overrides)

    return write


def _campaign_file(folder: Path, overrides: dict) -> Path:
    doc = {
        'name': 'unit',
        'scenario': 'case2_short.yaml',
        'controllers': ['proposed', 'deso_bc', 'seso_bc'],
        'sampling': {'method': 'lhs', 'samples': 10, 'seed': 3},
        'factors': {'J': {'dist': 'uniform', 'percent': 20}},
    }
    doc.update(overrides)
    path = folder / 'c.yaml'
    path.write_text(yaml.safe_dump({'campaign': doc}))
    return path


@pytest.mark.parametrize(
    ('overrides', 'message'),
    [
        ({'colour': 'red'}, 'unknown key(s) colour'),
        (
            {'factors': {'latency': {'dist': 'uniform', 'low': 0.0, 'high': 1.5}}},
            'reaches latency = 1.5 s, but latency must be >= 0 and < 1',
        ),
        ({'factors': {'mass': {'dist': 'uniform', 'percent': 5}}}, "unknown factor 'mass'"),
        ({'factors': {'J': {'dist': 'uniform', 'percent': 120}}}, 'reaches J = -0.04'),
        ({'factors': {'J': {'dist': 'uniform', 'low': 0.3, 'high': 0.2}}}, 'finite low < high'),
        ({'factors': {'J': {'dist': 'uniform', 'percent': 5, 'step': 1}}}, 'unknown key(s) step'),
        ({'factors': {'B': {'dist': 'normal', 'std': 10.0}}}, 'reaches B = -inf'),
        ({'factors': {'B': {'dist': 'normal', 'std': -1.0, 'low': 0.0}}}, 'must be > 0'),
        (
            {'factors': {'B': {'dist': 'normal', 'mean': 90.0, 'std': 1.0, 'low': 200.0}}},
            'holds no probability',
        ),
        ({'factors': {'valve_limit': {'dist': 'values', 'values': []}}}, 'non-empty list'),
        (
            {'factors': {'valve_limit': {'dist': 'values', 'values': [10.0, 0.0]}}},
            'reaches valve_limit = 0',
        ),
        (
            {'factors': {'encoder_resolution': {'dist': 'uniform', 'percent': 10}}},
            'non-zero base value',
        ),
        ({'factors': {}}, 'no factors'),
        ({'controllers': ['proposed', 'pid']}, "unknown controller 'pid'"),
        ({'sampling': {'method': 'sobol', 'samples': 12}}, 'power-of-two'),
        ({'sampling': {'method': 'grid'}}, 'sampling.method'),
        ({'outcome': {'divergence_bound': 0.0}}, 'divergence_bound must be > 0'),
    ],
)
def test_bad_campaigns_are_refused_at_load(
    write_campaign, tmp_path: Path, overrides, message: str
) -> None:
    with pytest.raises(ParameterError, match=None) as info:
        load_campaign(write_campaign(tmp_path, **overrides))
    assert message in str(info.value)


def test_disturbance_factor_needs_an_enabled_disturbance(write_campaign, tmp_path: Path) -> None:
    path = write_campaign(tmp_path, factors={'d1_amplitude': {'dist': 'uniform', 'percent': 10}})
    text = (tmp_path / 'case2_short.yaml').read_text().replace('enabled: true', 'enabled: false')
    (tmp_path / 'case2_short.yaml').write_text(text)
    with pytest.raises(ParameterError, match='disturbance disabled'):
        load_campaign(path)


def test_latin_hypercube_is_stratified_bounded_and_reproducible(
    write_campaign, tmp_path: Path
) -> None:
    factors = {
        'J': {'dist': 'uniform', 'percent': 20},
        'beta_e': {'dist': 'uniform', 'low': 5.0e8, 'high': 9.0e8},
    }
    campaign = load_campaign(write_campaign(tmp_path, factors=factors), samples=25)
    first, again = draws(campaign), draws(load_campaign(tmp_path / 'c.yaml', samples=25))
    assert [d.values for d in first] == [d.values for d in again]
    for name, lo, hi in (('J', 0.16, 0.24), ('beta_e', 5.0e8, 9.0e8)):
        v = np.array([d.values[name] for d in first])
        assert lo <= v.min()
        assert v.max() <= hi
        # Latin hypercube: exactly one draw in each of the 25 equal strata of the range.
        strata = np.floor((v - lo) / (hi - lo) * 25).astype(int)
        assert sorted(strata) == list(range(25))
    other = replace(campaign, seed=4)
    assert [d.values for d in draws(other)] != [d.values for d in first]


def test_values_and_truncated_normal_draws(write_campaign, tmp_path: Path) -> None:
    factors = {
        'valve_limit': {'dist': 'values', 'values': [math.inf, 10.0]},
        'pressure_noise_std': {'dist': 'normal', 'mean': 1.0e4, 'std': 2.0e4, 'low': 0.0},
    }
    campaign = load_campaign(write_campaign(tmp_path, factors=factors), samples=40)
    ds = draws(campaign)
    limits = [d.values['valve_limit'] for d in ds]
    assert limits.count(math.inf) == 20  # LHS: balanced
    assert limits.count(10.0) == 20
    noise = np.array([d.values['pressure_noise_std'] for d in ds])
    assert noise.min() >= 0.0
    # Half-normal mass above the mean of N(1e4, 2e4²) truncated at 0: P(X > 1e4 | X > 0).
    above = 0.5 / (1.0 - 0.5 * math.erfc(0.5 / math.sqrt(2.0)))
    assert abs(np.mean(noise > 1.0e4) - above) < 1.5 / 40


def test_one_at_a_time_holds_the_others_at_base(write_campaign, tmp_path: Path) -> None:
    factors = {
        'J': {'dist': 'uniform', 'percent': 20},
        'kt': {'dist': 'uniform', 'percent': 10},
        'valve_limit': {'dist': 'values', 'values': [5.0, 10.0]},
    }
    sampling = {'method': 'oat', 'levels': 3}
    campaign = load_campaign(write_campaign(tmp_path, factors=factors, sampling=sampling))
    ds = draws(campaign)
    assert len(ds) == 1 + 3 + 3 + 2
    assert ds[0].values == {'J': NOMINAL.J, 'kt': NOMINAL.kt, 'valve_limit': math.inf}
    j_levels = [d.values['J'] for d in ds if d.oat_factor == 'J']
    assert j_levels == pytest.approx([0.16, 0.2, 0.24])
    for d in ds[1:]:
        others = {k: v for k, v in d.values.items() if k != d.oat_factor}
        assert others == {k: v for k, v in ds[0].values.items() if k != d.oat_factor}


def test_every_controller_of_a_draw_gets_the_same_plant(write_campaign, tmp_path: Path) -> None:
    factors = {
        'J': {'dist': 'uniform', 'percent': 20},
        'pressure_noise_std': {'dist': 'uniform', 'low': 1.0e3, 'high': 1.0e4},
    }
    campaign = load_campaign(write_campaign(tmp_path, factors=factors), samples=3)
    tasks = make_tasks(campaign, draws(campaign))
    assert [(t.draw, t.controller) for t in tasks][:3] == [
        (0, 'proposed'),
        (0, 'deso_bc'),
        (0, 'seso_bc'),
    ]
    for d in range(3):
        mine = [t for t in tasks if t.draw == d]
        plants = {
            (dict(t.values)['J'], t.noise_seed, dict(t.values)['pressure_noise_std']) for t in mine
        }
        assert len(plants) == 1
    seeds = {t.noise_seed for t in tasks}
    assert len(seeds) == 3  # each draw its own noise
    scenario = apply_draw(campaign.scenario, dict(tasks[0].values), tasks[0].noise_seed)
    assert scenario.true_model['J'] == dict(tasks[0].values)['J']
    assert scenario.plant.pressure_noise_std == dict(tasks[0].values)['pressure_noise_std']
    assert scenario.plant.seed == tasks[0].noise_seed
    assert scenario.disturbance == campaign.scenario.disturbance


def _task(write_campaign, tmp_path: Path, controller: str, values: dict, bound: float = 0.5):
    factors = {name: {'dist': 'values', 'values': [v]} for name, v in values.items()}
    campaign = load_campaign(
        write_campaign(tmp_path, factors=factors, outcome={'divergence_bound': bound}),
        samples=1,
    )
    return next(t for t in make_tasks(campaign, draws(campaign)) if t.controller == controller)


def test_a_raising_run_is_recorded_as_raised(write_campaign, tmp_path: Path) -> None:
    # Ps = 500 Pa is positive but below the model's square-root floor (1 kPa): the true
    # plant cannot be built.
    row = run_task(_task(write_campaign, tmp_path, 'proposed', {'Ps': 500.0}))
    assert row['outcome'] == 'raised'
    assert row['failed']
    assert 'sqrt_floor' in row['error']
    assert math.isnan(row['mu'])
    pa.Table.from_pylist([row], schema=row_schema(['Ps']))  # the row fits the schema


def test_diverged_left_funnel_and_ok_outcomes(write_campaign, tmp_path: Path) -> None:
    # A 0.05 V valve cannot follow the 0.79 rad sine: |ε1| grows past any small bound.
    row = run_task(_task(write_campaign, tmp_path, 'deso_bc', {'valve_limit': 0.05}, bound=0.05))
    assert row['outcome'] == 'diverged'
    assert row['max_abs_eps1'] > 0.05
    row = run_task(_task(write_campaign, tmp_path, 'proposed', {'valve_limit': 0.05}, bound=10.0))
    assert row['outcome'] == 'left_funnel'
    assert row['funnel_violations'] > 0
    row = run_task(_task(write_campaign, tmp_path, 'seso_bc', {'valve_limit': 0.05}, bound=10.0))
    assert row['outcome'] == 'ok'  # a baseline has no funnel to leave
    assert row['funnel_violations'] > 0
    assert not row['failed']


def test_wilson_interval_against_the_formula() -> None:
    z = 1.959963984540054
    for k, n in ((0, 4), (5, 20), (20, 20)):
        p = k / n
        centre = (p + z * z / (2 * n)) / (1 + z * z / n)
        half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
        assert wilson(k, n) == pytest.approx((centre - half, centre + half), abs=1e-12)


def test_claim_fraction_on_paired_draws() -> None:
    # Draw 0 and 2 hold Proposed < DESO-BC < SESO-BC; draw 1 swaps DESO and SESO; draw 3
    # has a raised (NaN) run and draw 4 a diverged DESO-BC (its huge μ is no tracking
    # figure): they do not hold.
    mus = [
        (1.0, 2.0, 3.0),
        (1.0, 3.0, 2.0),
        (0.5, 0.6, 0.7),
        (1.0, math.nan, 3.0),
        (1.0, 1e300, 3.0),
    ]
    controllers = ('proposed', 'deso_bc', 'seso_bc')
    rows = []
    for d, triple in enumerate(mus):
        for c, mu in zip(controllers, triple, strict=True):
            rows.append(
                {
                    'campaign': 'h',
                    'draw': d,
                    'controller': c,
                    'oat_factor': '',
                    'J': 0.2 + 0.01 * d,
                    'mu': mu,
                    'Me': 2 * mu,
                    'funnel_max_ratio': 0.1,
                    'outcome': 'diverged' if mu == 1e300 else 'ok',
                    'failed': mu == 1e300,
                }
            )
    table = pa.Table.from_pylist(rows, schema=row_schema(['J']))
    meta = {
        'name': 'synthetic',
        'hash': 'h',
        'scenario': 's',
        'method': 'lhs',
        'controllers': list(controllers),
        'draws': [{}] * 5,
        'divergence_bound': 0.5,
        'factor_names': ['J'],
        'factors': {'J': {'label': 'J', 'unit': 'kg m²'}},
    }
    doc = summarize(table, meta)
    claim = doc['claim']['mu']
    assert (claim['order']['holds'], claim['order']['draws']) == (2, 5)
    assert claim['order']['draws_without_mu'] == 2
    assert claim['proposed<deso_bc']['holds'] == 3
    assert claim['deso_bc<seso_bc']['holds'] == 2
    assert claim['proposed<seso_bc']['holds'] == 5
    deso = doc['controllers']['deso_bc']
    assert (deso['failures'], deso['outcomes']) == (1, {'ok': 4, 'diverged': 1})
    assert deso['mu']['max'] == 3.0  # the diverged run is left out
    assert deso['mu']['median'] == 2.0  # of 2, 3 and 0.6


def test_the_shipped_paper_campaign() -> None:
    campaign = load_campaign('paper_robustness')
    assert campaign.scenario.name == 'case2'
    assert campaign.controllers == ('proposed', 'deso_bc', 'seso_bc')
    assert (campaign.method, campaign.samples) == ('lhs', 200)
    assert [f.name for f in campaign.factors] == ['J', 'B', 'beta_e', 'kt', 'Af']
    for f in campaign.factors:
        nominal = getattr(NOMINAL, f.name)
        assert (f.kind, f.low, f.high) == (
            'uniform',
            pytest.approx(0.8 * nominal),
            pytest.approx(1.2 * nominal),
        )
    restart = load_campaign('paper_robustness_restart')
    assert restart.scenario.controller == {'funnel_policy': 'restart'}
    assert [d.values for d in draws(restart)] == [d.values for d in draws(campaign)]
    with pytest.raises(ConfigError, match='paper_robustness_restart'):
        load_campaign('paper_robustnes')


class _FakeClient:
    """The calls of distributed.Client that check_cluster makes, with one stale worker."""

    def __init__(self, theirs: dict[str, dict[str, str]]) -> None:
        self.theirs = theirs

    def wait_for_workers(self, n: int, timeout: float) -> None:
        assert n == 1

    def get_versions(self, check: bool) -> None:
        assert check

    def run(self, function):
        return self.theirs

    def scheduler_info(self) -> dict:
        return {'workers': dict.fromkeys(self.theirs)}


def test_a_worker_with_other_packages_is_refused() -> None:
    here = package_fingerprint()
    assert set(here) >= {'python', 'numpy', 'scipy', 'ehs_controller', 'ehs_bringup'}
    stale = {**here, 'ehs_controller': '0.1.0+000000000000'}
    good = _FakeClient({'tcp://127.0.0.1:1': here, 'tcp://127.0.0.1:2': here})
    assert check_cluster(good) == 2
    with pytest.raises(ClusterError, match=r'tcp://127.0.0.1:2: ehs_controller 0.1.0\+0{12}'):
        check_cluster(_FakeClient({'tcp://127.0.0.1:1': here, 'tcp://127.0.0.1:2': stale}))


def test_a_latency_factor_sets_the_offline_command_latency(write_campaign, tmp_path: Path):
    """The drawn latency is the fixed τ of the offline latency model: the run equals one of
    the base scenario with ``latency: {fixed: τ}`` written by hand."""
    tau = 1.5e-3
    task = _task(write_campaign, tmp_path, 'proposed', {'latency': tau})
    campaign_scenario = load_campaign(
        write_campaign(tmp_path, factors={'latency': {'dist': 'values', 'values': [tau]}}),
        samples=1,
    ).scenario
    drawn = apply_draw(campaign_scenario, dict(task.values), task.noise_seed)
    assert drawn.latency == LatencyParams(fixed=tau)
    by_hand = replace(
        campaign_scenario,
        latency=LatencyParams(fixed=tau),
        plant=replace(campaign_scenario.plant, seed=task.noise_seed),
    )
    delayed = run_offline(drawn, 'proposed').signals['u_applied']
    assert np.array_equal(delayed, run_offline(by_hand, 'proposed').signals['u_applied'])
    # and the latency is there: the applied command lags the computed one
    assert not np.array_equal(delayed, run_offline(campaign_scenario, 'proposed').signals['u'])


def test_the_valve_null_offset_is_a_factor_that_reaches_the_true_plant(
    write_campaign, tmp_path: Path
) -> None:
    """Negative offsets are admitted (a spool centred on either side); the drawn value is
    the run's ``true_model.valve_null_offset``, which the plant integrates with."""
    task = _task(write_campaign, tmp_path, 'deso_bc', {'valve_null_offset': -0.1})
    scenario = apply_draw(task.scenario, dict(task.values), task.noise_seed)
    assert scenario.true_model['valve_null_offset'] == -0.1
    row = run_task(task)
    assert row['valve_null_offset'] == -0.1
    assert row['outcome'] == 'ok', row  # the run holds with the offset
