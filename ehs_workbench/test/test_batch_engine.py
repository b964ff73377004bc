# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The batch engine against the scalar one (ehs_workbench.offline.run_offline) on the same draws.

Independent expectation: the scalar engine, the loop the node graph is held to sample by
sample. Both engines use the same libm here, so every trajectory is the same to the bit:
maxima (Me, peak |u|, funnel ratio, overshoot, max |ε1|) and counters must be equal, sums (μ,
σ: numpy's pairwise sums against the kernel's streamed ones) within 1e-12 relative (the issue
allows 1e-9). A diverging run must diverge in both, at the same sample.
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

pytest.importorskip('numba')

from ehs_plant.simulator import PlantConfig
from ehs_workbench.batch.engine import RunResult, run_runs, scalar_result
from ehs_workbench.latency import LatencyParams
from ehs_workbench.metrics import METRIC_KEYS
from ehs_workbench.offline import run_offline
from ehs_workbench.scenario import Scenario, load_scenario

CONTROLLERS = ('proposed', 'deso_bc', 'seso_bc')
#: Metrics that are a maximum over the samples: the same samples give the same bits.
MAXIMA = ('Me', 'Me_raw', 'funnel_max_ratio', 'peak_u', 'overshoot')
SUMS = ('mu', 'sigma', 'mu_raw', 'sigma_raw')


def _short(name: str, duration: float, **changes: object) -> Scenario:
    scenario = load_scenario(name)
    windows = tuple((lo, min(hi, duration)) for lo, hi in scenario.windows if lo < duration)
    return replace(scenario, duration=duration, windows=windows, **changes)  # type: ignore[arg-type]


def _draws() -> list[Scenario]:
    """Case 1, case 2, a staircase, a restarted funnel, deviated plants, a saturating valve,
    a quantised encoder."""
    case2 = _short('case2', 4.0)
    sat = PlantConfig(substeps=20, valve_limit=2.0)
    return [
        _short('case1', 6.0),
        case2,
        _short('setpoints_valve10', 4.5),  # a staircase, valve and command at 10 V
        _short('step3_paper_restart', 3.0),  # the funnel restarted
        replace(case2, true_model={'J': 0.25, 'B': 76.0, 'beta_e': 4.1e8, 'kt': 1.1e-8}),
        replace(case2, true_model={'Af': 30.0, 'Ct': 2e-12, 'valve_null_offset': 0.05}),
        replace(case2, plant=sat),
        replace(case2, plant=PlantConfig(substeps=10, encoder_resolution=1.5e-4)),
    ]


def _relative(a: float, b: float) -> float:
    return abs(a - b) / max(abs(a), abs(b), 1e-300)


def _agree(batch: RunResult, scalar: RunResult, what: str) -> float:
    """Assert the two runs agree; returns the largest relative difference of the sums."""
    assert batch.engine == 'batch', (what, batch.why_scalar)
    assert batch.outcome.outcome == scalar.outcome.outcome, what
    assert batch.outcome.diverged_at == scalar.outcome.diverged_at, what
    assert batch.counters == scalar.counters, what
    assert batch.diagnostics == scalar.diagnostics, what
    assert batch.extra == scalar.extra, what
    assert batch.outcome.max_abs_eps1 == scalar.outcome.max_abs_eps1, what
    assert set(batch.metrics) == set(METRIC_KEYS)
    if scalar.outcome.diverged:
        assert all(math.isnan(batch.metrics[k]) for k in METRIC_KEYS), what
        return 0.0
    for key in MAXIMA:
        assert batch.metrics[key] == scalar.metrics[key], (what, key)
    worst = 0.0
    for key in SUMS:
        assert math.isfinite(scalar.metrics[key]), (what, key)
        worst = max(worst, _relative(batch.metrics[key], scalar.metrics[key]))
    assert worst < 1e-12, what
    return worst


@pytest.mark.parametrize('controller', CONTROLLERS)
def test_batch_equals_scalar_on_every_draw(controller: str) -> None:
    draws = _draws()
    batch = run_runs(draws, controller)
    for i, (scenario, result) in enumerate(zip(draws, batch, strict=True)):
        scalar = scalar_result(run_offline(scenario, controller), controller)
        _agree(result, scalar, f'{controller} draw {i} ({scenario.name})')


@pytest.mark.parametrize(
    ('bound', 'plant'),
    [
        (0.5, PlantConfig()),
        (1e200, PlantConfig()),  # on for as long as |ε1| stays below 1e200 rad
        (1e200, PlantConfig(encoder_resolution=1.5e-4)),
    ],
)
def test_a_diverging_run_diverges_in_both_at_the_same_sample(
    bound: float, plant: PlantConfig
) -> None:
    """The paper's gains at T = 2 ms: the proposed controller diverges (docs/tuning.md). Both
    engines say so at the same sample, with the same counters and the same max |ε1|, also
    while the command grows beyond 1e19 V (the stiffness guard at its most pieces) and the
    error beyond 1e100 rad."""
    scenario = _short('case2', 3.0, period=2.0e-3, plant=plant)
    scalar = scalar_result(run_offline(scenario, 'proposed'), 'proposed', bound)
    assert scalar.outcome.diverged
    (batch,) = run_runs([scenario], 'proposed', [bound])
    _agree(batch, scalar, f'proposed at 2 ms, bound {bound}')


def test_what_the_kernel_cannot_run_falls_back_and_says_so() -> None:
    case2 = _short('case2', 1.5)
    noisy = replace(case2, plant=PlantConfig(pressure_noise_std=2e4, seed=3))
    late = replace(case2, latency=LatencyParams(fixed=4e-4))
    results = run_runs([case2, noisy, late], 'proposed')
    assert [r.engine for r in results] == ['batch', 'scalar', 'scalar']
    assert 'pressure noise' in results[1].why_scalar
    assert 'latency' in results[2].why_scalar
    for scenario, result in zip((noisy, late), results[1:], strict=True):
        scalar = scalar_result(run_offline(scenario, 'proposed'), 'proposed')
        assert result.metrics == scalar.metrics
