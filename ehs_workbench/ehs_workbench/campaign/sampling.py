# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The draws of a campaign and the scenario of each draw.

- ``lhs``: a scrambled Latin hypercube of ``samples`` points in ``[0, 1)^d`` (one axis per
  factor; every factor's range is cut into ``samples`` equally likely strata, each hit once);
- ``sobol``: the first ``samples`` points of a scrambled Sobol sequence (a power of two);
- ``oat``: one factor at a time: draw 0 holds every factor at its base value, then each factor
  in turn takes ``levels`` values (:meth:`~ehs_workbench.campaign.spec.Factor.levels`) with the
  others at base.

Unit points go through each factor's inverse CDF. Both generators are seeded from the
campaign's seed (``scipy.stats.qmc``), so the same file gives the same draws on any machine.
Every draw also has its own pressure-noise seed, derived from the campaign seed and the draw
index, so the controllers of one draw see the same noise (paired comparison).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from ehs_workbench.campaign.spec import FACTORS, Campaign
from ehs_workbench.latency import LatencyParams
from ehs_workbench.scenario import Scenario

__all__ = ['Draw', 'apply_draw', 'draws', 'noise_seed', 'unit_points']


@dataclass(frozen=True)
class Draw:
    """One plant of the campaign: its index, every factor's value, the factor varied (OAT)."""

    index: int
    values: Mapping[str, float]
    oat_factor: str = ''


def unit_points(method: str, dimensions: int, samples: int, seed: int) -> np.ndarray:
    """``samples × dimensions`` points in ``[0, 1)`` (``lhs`` or ``sobol``)."""
    from scipy.stats import qmc  # here: the run workers import this module, not scipy

    if method == 'lhs':
        engine = qmc.LatinHypercube(d=dimensions, rng=np.random.default_rng(seed))
        return engine.random(samples)
    if method == 'sobol':
        engine = qmc.Sobol(d=dimensions, rng=np.random.default_rng(seed))
        return engine.random_base2(int(samples).bit_length() - 1)
    raise ValueError(f'no unit points for method {method!r}')


def draws(campaign: Campaign) -> list[Draw]:
    """Every draw of the campaign, in index order."""
    factors = campaign.factors
    if campaign.method == 'oat':
        base = {f.name: f.base for f in factors}
        out = [Draw(0, dict(base))]
        for f in factors:
            for level in f.levels(campaign.levels):
                out.append(Draw(len(out), {**base, f.name: level}, oat_factor=f.name))
        return out
    u = unit_points(campaign.method, len(factors), campaign.samples, campaign.seed)
    columns = [f.ppf(u[:, j]) for j, f in enumerate(factors)]
    return [
        Draw(i, {f.name: float(col[i]) for f, col in zip(factors, columns, strict=True)})
        for i in range(campaign.samples)
    ]


def noise_seed(campaign_seed: int, index: int) -> int:
    """The pressure-noise seed of draw ``index`` (shared by its controllers)."""
    return int(np.random.SeedSequence([campaign_seed, index]).generate_state(1)[0])


def apply_draw(scenario: Scenario, values: Mapping[str, float], seed: int) -> Scenario:
    """The base scenario with a draw's values (true model, disturbance, plant settings)."""
    by_section: dict[str, dict[str, float]] = {
        'true_model': {},
        'disturbance': {},
        'plant': {},
        'latency': {},
    }
    for name, value in values.items():
        by_section[FACTORS[name].section][name] = value
    latency = scenario.latency
    if 'latency' in by_section['latency']:
        base = latency if latency is not None else LatencyParams()
        latency = base.with_values({'fixed': by_section['latency']['latency']})
    return replace(
        scenario,
        true_model={**scenario.true_model, **by_section['true_model']},
        disturbance=scenario.disturbance.with_values(by_section['disturbance']),
        plant=scenario.plant.with_values({**by_section['plant'], 'seed': seed}),
        latency=latency,
    )
