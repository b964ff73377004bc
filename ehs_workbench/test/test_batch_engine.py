# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The batch engine against the scalar one (ehs_workbench.offline.run_offline) on the same draws.

Independent expectation: the scalar engine, the loop the node graph is held to sample by
sample. The batch engine's vectorised loops take ``tanh`` from vmath instead of libm, so a
trajectory is the scalar one within a few ulp per step, not to the bit. On a run that holds,
every metric (maxima and streamed sums) and max |ε1| within TOLERANCE relative; on an edge
run, within EDGE_TOLERANCE; every counter equal and a diverging run diverging in both, at the
same sample. test_the_kernel_with_libms_tanh_is_the_scalar_loop_to_the_bit holds the kernel's
arithmetic to the scalar loop's exactly.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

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


#: The issue's bound on how far the engines may part on a run that holds (no divergence, no
#: funnel violation). The engine's vectorised loops use vmath.tanh (within 2 ulp of libm's),
#: so the runs are not the same to the bit: the largest difference measured over these draws
#: was 9.5e-13 (the proposed controller on a deviated case 2).
TOLERANCE = 1e-9
#: An edge run (one that leaves its funnel: the baselines do by design) may part further: a
#: sample at the funnel's edge switches the loop's law, and an ulp can decide on which side it
#: falls. Measured: SESO-BC on case 1 parts by 5.3e-5 (its overshoot), every other edge run by
#: at most 1.1e-11; every counter was equal, and must stay so.
EDGE_TOLERANCE = 1e-3


def _relative(a: float, b: float) -> float:
    if a == b:  # infinities included
        return 0.0
    return abs(a - b) / max(abs(a), abs(b), 1e-300)


def _agree(batch: RunResult, scalar: RunResult, what: str) -> float:
    """Assert the two runs agree (TOLERANCE for a run that holds, EDGE_TOLERANCE otherwise);
    returns the largest relative difference of the metrics and counters."""
    assert batch.engine == 'batch', (what, batch.why_scalar)
    assert batch.outcome.outcome == scalar.outcome.outcome, what
    assert batch.outcome.diverged_at == scalar.outcome.diverged_at, what
    assert batch.extra.keys() == scalar.extra.keys(), what
    assert set(batch.metrics) == set(METRIC_KEYS)
    holds = scalar.outcome.outcome == 'ok' and scalar.counters['funnel_violations'] == 0
    assert batch.counters == scalar.counters, what
    assert batch.diagnostics == scalar.diagnostics, what
    numbers = [(batch.extra[k], scalar.extra[k]) for k in scalar.extra]
    numbers += [(batch.outcome.max_abs_eps1, scalar.outcome.max_abs_eps1)]
    if scalar.outcome.diverged:
        assert all(math.isnan(batch.metrics[k]) for k in METRIC_KEYS), what
    else:
        for key in (*MAXIMA, *SUMS):
            assert math.isfinite(scalar.metrics[key]), (what, key)
            numbers.append((batch.metrics[key], scalar.metrics[key]))
    worst = max(_relative(float(x), float(y)) for x, y in numbers)
    assert worst < (TOLERANCE if holds else EDGE_TOLERANCE), (what, worst)
    return worst


@pytest.mark.parametrize('controller', CONTROLLERS)
def test_batch_equals_scalar_on_every_draw(controller: str) -> None:
    draws = _draws()
    batch = run_runs(draws, controller)
    for i, (scenario, result) in enumerate(zip(draws, batch, strict=True)):
        scalar = scalar_result(run_offline(scenario, controller), controller)
        _agree(result, scalar, f'{controller} draw {i} ({scenario.name})')


def _strictly_agree(batch: RunResult, scalar: RunResult, what: str) -> None:
    """The same arithmetic: maxima, counters, outcome equal; sums (numpy's pairwise against
    the kernel's streamed ones) within 1e-12."""
    assert batch.engine == 'batch', (what, batch.why_scalar)
    assert batch.outcome == scalar.outcome, what
    assert (batch.counters, batch.diagnostics) == (scalar.counters, scalar.diagnostics), what
    assert batch.extra == scalar.extra, what
    if not scalar.outcome.diverged:
        for key in MAXIMA:
            assert batch.metrics[key] == scalar.metrics[key], (what, key)
        for key in SUMS:
            assert _relative(batch.metrics[key], scalar.metrics[key]) < 1e-12, (what, key)


@pytest.mark.skipif(
    os.environ.get('EHS_BATCH_TANH') != 'libm', reason='run by the test below, under libm'
)
def test_under_libms_tanh() -> None:
    for controller in CONTROLLERS:
        draws = _draws()
        results = run_runs(draws, controller)
        for i, (scenario, result) in enumerate(zip(draws, results, strict=True)):
            scalar = scalar_result(run_offline(scenario, controller), controller)
            _strictly_agree(result, scalar, f'{controller} draw {i} ({scenario.name})')
    diverging = _short('case2', 3.0, period=2.0e-3)
    scalar = scalar_result(run_offline(diverging, 'proposed'), 'proposed', 1e200)
    _strictly_agree(run_runs([diverging], 'proposed', [1e200])[0], scalar, 'diverging')


def test_the_kernel_with_libms_tanh_is_the_scalar_loop_to_the_bit(tmp_path: Path) -> None:
    """With libm's tanh (EHS_BATCH_TANH=libm, a numba cache of its own) the kernels are the
    scalar cores to the bit: every draw above, all three controllers and a diverging run, is
    the scalar run exactly. What parts the engines is then vmath.tanh alone, not the lanes,
    the kernel's order or its bookkeeping."""
    env = dict(os.environ, EHS_BATCH_TANH='libm', NUMBA_CACHE_DIR=str(tmp_path / 'numba'))
    done = subprocess.run(
        [sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider', __file__,
         '-k', 'test_under_libms_tanh'],
        env=env, capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert '1 passed' in done.stdout, done.stdout[-2000:]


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
    engines say so at the same sample, with the same counters and max |ε1| within TOLERANCE,
    also while the command grows beyond 1e19 V (the stiffness guard at its most pieces) and
    the error beyond 1e100 rad."""
    scenario = _short('case2', 3.0, period=2.0e-3, plant=plant)
    scalar = scalar_result(run_offline(scenario, 'proposed'), 'proposed', bound)
    assert scalar.outcome.diverged
    (batch,) = run_runs([scenario], 'proposed', [bound])
    assert _agree(batch, scalar, f'proposed at 2 ms, bound {bound}') < TOLERANCE
    assert batch.counters == scalar.counters


def test_a_runs_numbers_do_not_depend_on_the_runs_beside_it() -> None:
    """A draw run alone and in a batch beside others (a 300 V valve limit, other plant
    sub-steps, other observer sub-steps: that run diverges, its plant's sub-steps split and
    clamped; a deviated plant) gives the same bits: a campaign's rows do not depend on how its
    draws were split into batches. Without the other plant sub-steps every lane shares the
    vectorised loop, the diverging one's split sub-steps beside it."""
    case2 = _short('case2', 2.0)
    others = [
        replace(case2, plant=PlantConfig(substeps=20, valve_limit=300.0)),
        replace(case2, plant=PlantConfig(substeps=7)),
        replace(case2, observers={**case2.observers, 'substeps': 3}),
        replace(case2, true_model={'J': 0.1, 'beta_e': 2e8}),
    ]
    (alone,) = run_runs([case2], 'proposed')
    stiff = replace(case2, observers={**case2.observers, 'substeps': 3})
    for neighbours in (others, [stiff, others[0], others[3]]):  # the second: one sub-step grid
        beside = run_runs([*neighbours, case2, *neighbours], 'proposed')
        assert beside[len(neighbours)].metrics == alone.metrics
        assert beside[len(neighbours)].outcome == alone.outcome
        assert beside[len(neighbours)].counters == alone.counters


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
