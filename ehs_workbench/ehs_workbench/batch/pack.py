# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""From scenarios to the kernel's arrays and back: build, pack, group, run, unpack.

Every run's cores are built by the scalar code (:func:`~ehs_workbench.setup_loop.build_loop`)
and packed from the constructed objects, so the kernel sees exactly the numbers the scalar
cores would use (derived model terms, gains, discretisation coefficients). Runs that share a
:func:`~ehs_workbench.batch.inputs.shared_key` form one kernel call.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Sequence
from typing import Any

import numpy as np

from ehs_controller.variants import VARIANTS
from ehs_workbench.batch import kernel as bk
from ehs_workbench.batch.controller import pack_controller
from ehs_workbench.batch.engine import COUNTER_KEYS, RunResult
from ehs_workbench.batch.inputs import SharedInputs, shared_inputs, shared_key
from ehs_workbench.batch.observers import pack_estimator
from ehs_workbench.batch.plant import pack_plant
from ehs_workbench.metrics import METRIC_KEYS, RunOutcome
from ehs_workbench.scenario import Scenario
from ehs_workbench.setup_loop import build_loop

__all__ = ['PackedGroup', 'pack_runs', 'run_group', 'run_packed']

#: Shared inputs kept per worker process (a campaign's batches reuse them).
_CACHE: OrderedDict[tuple[Any, ...], SharedInputs] = OrderedDict()
_CACHE_SIZE = 8


class PackedGroup:
    """The runs of one kernel call."""

    def __init__(self, inputs: SharedInputs) -> None:
        self.inputs = inputs
        self.index: list[int] = []
        self.plant: list[np.ndarray] = []
        self.estimator: list[np.ndarray] = []
        self.controller: list[np.ndarray] = []
        self.x3_per_pa: list[float] = []
        self.bound: list[float] = []
        self.kind = -1


def _inputs(key: tuple[Any, ...], scenario: Scenario, controller: str) -> SharedInputs:
    cached = _CACHE.get(key)
    if cached is None:
        cached = shared_inputs(scenario, controller, build_loop(scenario, controller))
        _CACHE[key] = cached
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    _CACHE.move_to_end(key)
    return cached


def pack_runs(
    scenarios: Sequence[Scenario], controller: str, bounds: Sequence[float | None]
) -> tuple[dict[tuple[Any, ...], PackedGroup], dict[int, str]]:
    """The runs grouped by shared inputs, and the runs that must take the scalar engine."""
    groups: dict[tuple[Any, ...], PackedGroup] = {}
    fallback: dict[int, str] = {}
    for i, scenario in enumerate(scenarios):
        if scenario.latency is not None:
            fallback[i] = 'the latency model (scenario key latency:)'
            continue
        parts = build_loop(scenario, controller)
        try:
            plant = pack_plant(parts.plant)
            kind, estimator = pack_estimator(parts.estimator)
            ctrl = pack_controller(parts.controller, scenario.period)
        except NotImplementedError as exc:
            fallback[i] = str(exc)
            continue
        key = shared_key(scenario, controller)
        group = groups.get(key)
        if group is None:
            group = groups[key] = PackedGroup(_inputs(key, scenario, controller))
        bound = bounds[i]
        group.index.append(i)
        group.plant.append(plant)
        group.estimator.append(estimator)
        group.controller.append(ctrl)
        group.x3_per_pa.append(parts.nominal.x3_per_pa)
        group.bound.append(group.inputs.default_bound if bound is None else bound)
        group.kind = kind
    return groups, fallback


def _stack(rows: list[np.ndarray]) -> np.ndarray:
    return np.ascontiguousarray(np.stack(rows))


def run_group(group: PackedGroup, controller: str, dt: float) -> np.ndarray:
    s = group.inputs
    return bk.run_kernel(
        group.kind,
        VARIANTS[controller].x3_source == 'measured',
        dt,
        s.t, s.x1d, s.x1d_dot, s.r, s.rho, s.in_window,
        (s.overshoot_from, s.overshoot_sign, s.overshoot_final),
        _stack(group.plant), _stack(group.estimator), _stack(group.controller),
        np.array(group.x3_per_pa), np.array(group.bound),
    )  # fmt: skip


def _result(row: np.ndarray, controller: str, samples: int) -> RunResult:
    """The :class:`RunResult` of one kernel output row."""
    at = float(row[bk.O_DIVERGED_AT])
    violations = int(row[bk.O_FUNNEL_VIOLATIONS])
    if not math.isnan(at):
        outcome = RunOutcome('diverged', at, float(row[bk.O_MAX_ABS_EPS1]))
    else:
        rule = 'left_funnel' if controller == 'proposed' and violations > 0 else 'ok'
        outcome = RunOutcome(rule, None, float(row[bk.O_MAX_ABS_EPS1]))
    if outcome.diverged:
        metrics = {k: math.nan for k in METRIC_KEYS}
    else:
        metrics = {k: float(row[j]) for j, k in enumerate(METRIC_KEYS)}
    counters = dict(
        zip(
            COUNTER_KEYS,
            (violations, int(row[bk.O_PLANT_CLAMPS]), int(row[bk.O_SATURATIONS]), samples),
            strict=True,
        )
    )
    diagnostics = {
        'funnel_restarts': int(row[bk.O_FUNNEL_RESTARTS]),
        'nonfinite_outputs': int(row[bk.O_NONFINITE]),
        'invalid_inputs': int(row[bk.O_INVALID]),
        'output_clamps': int(row[bk.O_OUTPUT_CLAMPS]),
    }
    extra = {'g3_clamps': int(row[bk.O_G3_CLAMPS]), 'max_funnel_ratio': float(row[bk.O_MAX_RATIO])}
    return RunResult(metrics, counters, diagnostics, outcome, 'batch', '', extra)


def run_packed(
    scenarios: Sequence[Scenario],
    controller: str,
    bounds: Sequence[float | None],
    results: list[RunResult | None],
) -> dict[int, str]:
    """Run every scenario the kernel can on it, into ``results``; returns the others (index
    → why) for the scalar engine."""
    groups, fallback = pack_runs(scenarios, controller, bounds)
    for group in groups.values():
        first = scenarios[group.index[0]]
        out = run_group(group, controller, first.period)
        for j, i in enumerate(group.index):
            results[i] = _result(out[j], controller, scenarios[i].samples)
    return fallback
