# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Fuzzed scenario and campaign YAML (:func:`load_scenario`, :func:`load_campaign`).

Shipped scenarios and a campaign with every kind of factor, with mutated values (NaN, inf,
negative, huge, an int beyond the float range, wrong types, missing and unknown keys, deep
nesting, huge strings) and as damaged bytes (truncated, bit-flipped, random, non-UTF-8).
Only an :class:`~ehs_runtime.errors.EhsError` may come out, in one line; what is accepted is
consistent:

- a scenario has a finite positive duration and period (a whole number of ns), at least one
  sample, windows ``0 <= lo < hi``, and its loop is built (:func:`build_loop`) or refused
  with an ``EhsError``;
- a campaign has a hash, its draws (when few) are all admitted by their factors' domains
  and apply to the scenario.

``EHS_FUZZ=thorough`` runs many more examples.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
import yaml
from fuzz_strategies import attempt, fuzz, mutated, mutated_bytes
from hypothesis import given
from hypothesis import strategies as st

from ehs_runtime.config import load_yaml
from ehs_runtime.errors import EhsError
from ehs_runtime.timebase import period_ns
from ehs_workbench.campaign.sampling import apply_draw, draws, noise_seed
from ehs_workbench.campaign.spec import FACTORS, Campaign, load_campaign
from ehs_workbench.scenario import Scenario, load_scenario, scenario_path
from ehs_workbench.setup_loop import build_loop

SCENARIOS = [load_yaml(scenario_path(name)) for name in ('case1', 'case2', 'setpoints_valve10')]
SCENARIOS.append(
    {
        'scenario': {
            **SCENARIOS[1]['scenario'],
            'duration': 0.5,
            'latency': {'fixed': 4.0e-4, 'jitter': 1.0e-4, 'dac_update': 'next_tick'},
            'true_model': {'J': 0.22},
            'planner': {'law': 'sat'},
            'metrics': {'windows': [[0.1, 0.2], [0.3, 0.5]]},
        }
    }
)
CAMPAIGN: dict[str, Any] = {
    'campaign': {
        'name': 'fuzz',
        'description': 'every kind of factor',
        'scenario': 'case2',
        'controllers': ['proposed', 'deso_bc'],
        'sampling': {'method': 'lhs', 'samples': 8, 'seed': 3, 'levels': 3},
        'outcome': {'divergence_bound': 0.5},
        'factors': {
            'J': {'dist': 'uniform', 'percent': 20},
            'd1_amplitude': {'dist': 'uniform', 'low': 0.0, 'high': 1000.0},
            'pressure_noise_std': {'dist': 'normal', 'mean': 1.0e4, 'std': 5.0e3, 'low': 0.0},
            'valve_limit': {'dist': 'values', 'values': [math.inf, 10.0]},
            'latency': {'dist': 'uniform', 'low': 0.0, 'high': 1.0e-3},
        },
    }
}


@pytest.fixture(scope='module')
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp('scenario_yaml')


def _write(path: Path, doc: Any) -> Path:
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')
    return path


def _check_scenario(s: Scenario) -> None:
    for value in (s.duration, s.period):
        assert isinstance(value, float)
        assert math.isfinite(value)
        assert value > 0.0
    assert period_ns(s.period) > 0
    assert s.samples >= 1
    for lo, hi in s.windows:
        assert 0.0 <= lo < hi
    # Its reference is checked by ehs_planner.references when the loop is built: an
    # EhsError, whose message may show an unknown key as it is (a newline in it too).
    attempt(build_loop, s, 'proposed', errors=(EhsError,))


def _load_scenario(path: Path) -> None:
    scenario, error = attempt(load_scenario, path, errors=(EhsError,))
    if scenario is None:
        assert '\n' not in str(error), error
        return
    _check_scenario(scenario)


def test_the_base_documents_are_valid(folder: Path):
    for i, doc in enumerate(SCENARIOS):
        _check_scenario(load_scenario(_write(folder / f'base{i}.yaml', doc)))
    _check_campaign(load_campaign(_write(folder / 'campaign.yaml', CAMPAIGN)))


@fuzz(150)
@given(st.sampled_from(SCENARIOS).flatmap(mutated))
def test_a_mutated_scenario_is_refused_or_consistent(folder: Path, doc: Any):
    _load_scenario(_write(folder / 'scenario.yaml', doc))


@fuzz(120)
@given(st.sampled_from([yaml.safe_dump(d).encode() for d in SCENARIOS]).flatmap(mutated_bytes))
def test_scenario_bytes_damaged_are_refused_or_consistent(folder: Path, data: bytes):
    path = folder / 'scenario_bytes.yaml'
    path.write_bytes(data)
    _load_scenario(path)


def _check_campaign(c: Campaign) -> None:
    assert len(c.hash) == 16
    assert c.controllers
    assert c.factors
    assert c.samples >= 1
    assert c.levels >= 2
    assert c.divergence_bound > 0.0
    few = c.samples <= 16 if c.method != 'oat' else c.levels * len(c.factors) <= 32
    if not few:
        return
    for draw in draws(c)[:4]:
        for name, value in draw.values.items():
            assert FACTORS[name].admits(value), (name, value)
        apply_draw(c.scenario, draw.values, noise_seed(c.seed, draw.index))


@fuzz(120)
@given(mutated(CAMPAIGN))
def test_a_mutated_campaign_is_refused_or_consistent(folder: Path, doc: Any):
    path = _write(folder / 'campaign_mut.yaml', doc)
    campaign, error = attempt(load_campaign, path, errors=(EhsError,))
    if campaign is None:
        assert '\n' not in str(error), error
        return
    _check_campaign(campaign)


@fuzz(100)
@given(mutated_bytes(yaml.safe_dump(CAMPAIGN).encode()))
def test_campaign_bytes_damaged_are_refused_or_consistent(folder: Path, data: bytes):
    path = folder / 'campaign_bytes.yaml'
    path.write_bytes(data)
    try:
        campaign = load_campaign(path)
    except EhsError:
        return
    _check_campaign(campaign)
