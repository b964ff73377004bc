# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The tuning YAML of ``ehs_tune``: what is searched, over which plants, for which figure.

::

    tune:
      name: retune_2ms
      description: free text
      scenario: case2_2ms            # a shipped scenario or a YAML path (relative to here)
      controller: proposed
      draws:                         # the plants the gains must hold on (a campaign's keys)
        sampling: {method: lhs, samples: 32, seed: 2026}
        outcome: {divergence_bound: 0.5}
        factors: {J: {dist: uniform, percent: 20}, kt: {dist: uniform, percent: 20}}
      held_out: {samples: 1000, seed: 7}      # the verification draws (other plants)
      objective: {metric: mu, quantile: 0.95} # minimised over the draws (mu, Me or sigma)
      constraints: {peak_u: 10.0}    # [V]; default the scenario's valve_limit (inf: none)
      optimiser: {method: de, budget: 400, seed: 1}   # de (scipy) | cma (the cma package)
      parameters:                    # SECTION.KEY: {low, high, scale: log | linear, integer}
        controller.k1: {low: 20.0, high: 2000.0, scale: log}
        controller.Tf: {low: 5.0e-4, high: 1.0e-2, scale: log}
        observers.omega1: {low: 100.0, high: 1500.0, scale: log}
        planner.a_limit: {low: 5.0, high: 80.0}     # a_max = a_limit, a_min = -a_limit

What may be searched (:data:`SEARCHABLE`): the controller's gains and its command filter
``Tf``, the observers' bandwidths, sliding gain, boundary layer and sub-steps, the planner's
bounds (``a_limit``, ``v_limit``: symmetric) and its tanh gain. Not the funnel: ρ0, ρ∞ and its
decay φ (and v̲, v̄) are the scenario's specification, and a run holds only inside the
scenario's own funnel.

A run *holds* when its outcome is ``ok`` (not diverged, and for the proposed controller no
funnel violation: :func:`ehs_workbench.metrics.run_outcome`) and its peak |u| is within
``constraints.peak_u``. Everything is checked at load: a bad key, a bound the parameter
cannot take, an unknown factor is a :class:`~ehs_runtime.errors.ParameterError` naming it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ehs_controller.variants import VARIANTS
from ehs_runtime.config import config_dir, load_model, load_yaml, section
from ehs_runtime.errors import ConfigError, EhsError, ParameterError
from ehs_workbench.campaign.spec import (
    FACTORS,
    METHODS,
    Campaign,
    base_value,
    check_keys,
    integer_value,
    parse_factor,
)
from ehs_workbench.scenario import Scenario, load_scenario, scenario_path
from ehs_workbench.setup_loop import build_loop, estimator_params

__all__ = [
    'METRICS',
    'OPTIMISERS',
    'SEARCHABLE',
    'Parameter',
    'TuneSpec',
    'load_tune',
    'tune_path',
]

#: The searchable keys of each section (planner: ``a_limit`` and ``v_limit`` set the
#: symmetric bounds ``a_max = −a_min``, ``v_max = −v_min``).
SEARCHABLE = {
    'controller': ('k1', 'k2', 'k3', 'Tf'),
    'observers': ('omega1', 'ell1', 'delta', 'omega2', 'omega_deso', 'omega_seso', 'substeps'),
    'planner': ('a_limit', 'v_limit', 'tanh_gain'),
}
#: The figures an objective may take a quantile of (docs/spec.md §5).
METRICS = ('mu', 'Me', 'sigma')
OPTIMISERS = ('de', 'cma')
_TOP_KEYS = {
    'name', 'description', 'scenario', 'controller', 'draws', 'held_out', 'objective',
    'constraints', 'optimiser', 'parameters',
}  # fmt: skip
_PARAM_KEYS = {'low', 'high', 'scale', 'integer'}


@dataclass(frozen=True)
class Parameter:
    """One searched parameter: ``section.key`` in ``[low, high]`` (log or linear scale)."""

    section: str
    key: str
    low: float
    high: float
    log: bool
    integer: bool
    #: The scenario's own value (the starting gains).
    start: float

    @property
    def name(self) -> str:
        return f'{self.section}.{self.key}'

    def value(self, unit: float) -> float:
        """The value at ``unit`` ∈ [0, 1] of the search box."""
        u = min(1.0, max(0.0, float(unit)))
        if self.log:
            v = math.exp(math.log(self.low) + u * (math.log(self.high) - math.log(self.low)))
        else:
            v = self.low + u * (self.high - self.low)
        if self.integer:  # the nearest whole value inside the box
            return float(min(math.floor(self.high), max(math.ceil(self.low), round(v))))
        return v

    def unit(self, value: float) -> float:
        """Where ``value`` lies in the search box (clipped to [0, 1])."""
        if self.log:
            u = (math.log(value) - math.log(self.low)) / (math.log(self.high) - math.log(self.low))
        else:
            u = (value - self.low) / (self.high - self.low)
        return min(1.0, max(0.0, u))


def overrides(parameters: tuple[Parameter, ...], values: Mapping[str, float]) -> dict[str, Any]:
    """The scenario sections ``controller:``, ``observers:``, ``planner:`` of named values."""
    out: dict[str, dict[str, Any]] = {}
    for p in parameters:
        v = values[p.name]
        target = out.setdefault(p.section, {})
        if p.key in ('a_limit', 'v_limit'):
            letter = p.key[0]
            target[f'{letter}_max'], target[f'{letter}_min'] = v, -v
        else:
            target[p.key] = int(v) if p.integer else v
    return out


@dataclass(frozen=True)
class TuneSpec:
    """A validated tuning file (see the module docstring)."""

    name: str
    description: str
    scenario: Scenario
    controller: str
    draws: Campaign
    held_out: Campaign
    metric: str
    quantile: float
    peak_u: float
    method: str
    budget: int
    seed: int
    parameters: tuple[Parameter, ...]
    source: str = ''

    def start(self) -> dict[str, float]:
        """The starting values (the scenario's own gains), by name."""
        return {p.name: p.start for p in self.parameters}

    def with_values(self, scenario: Scenario, values: Mapping[str, float]) -> Scenario:
        """``scenario`` with the named values merged over its sections."""
        sections = overrides(self.parameters, values)
        return replace(
            scenario,
            controller={**scenario.controller, **sections.get('controller', {})},
            observers={**scenario.observers, **sections.get('observers', {})},
            planner={**scenario.planner, **sections.get('planner', {})},
        )


def tune_path(name_or_path: str | Path) -> Path:
    """A tuning YAML path, or the name of a shipped one (``retune_2ms``)."""
    path = Path(name_or_path)
    if path.suffix in ('.yaml', '.yml'):
        if not path.is_file():
            raise ConfigError(f'no tuning file {path}')
        return path
    folder = config_dir('ehs_workbench') / 'tuning'
    installed = folder / f'{name_or_path}.yaml'
    if not installed.is_file():
        names = sorted(p.stem for p in folder.glob('*.yaml'))
        raise ConfigError(
            f'unknown tuning {name_or_path!r}: give a YAML path or one of {", ".join(names)}'
        )
    return installed


def _number(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ParameterError(f'{where} must be a finite number, got {value!r}')
    return float(value)


def _start_value(scenario: Scenario, controller: str, sec: str, key: str) -> float:
    """The scenario's own value of ``sec.key`` (installed defaults + its overrides)."""
    parts = build_loop(scenario, controller)
    if sec == 'controller':
        return float(getattr(parts.controller.params, key))
    if sec == 'observers':
        return float(getattr(estimator_params(scenario.observers), key))
    params = parts.planner.params
    if key in ('a_limit', 'v_limit'):
        letter = key[0]
        return float(min(getattr(params, f'{letter}_max'), -getattr(params, f'{letter}_min')))
    return float(getattr(params, key))


def _parameter(name: str, data: Any, scenario: Scenario, controller: str, where: str) -> Parameter:
    sec, _, key = str(name).partition('.')
    if sec not in SEARCHABLE or key not in SEARCHABLE[sec]:
        allowed = ', '.join(f'{s}.{k}' for s, keys in SEARCHABLE.items() for k in keys)
        raise ParameterError(f'{where}: {name!r} cannot be searched; searchable: {allowed}')
    if not isinstance(data, Mapping):
        raise ParameterError(f'{where}: a mapping {{low, high, scale}} is needed')
    check_keys(where, data, _PARAM_KEYS)
    low = _number(f'{where}.low', data.get('low'))
    high = _number(f'{where}.high', data.get('high'))
    scale = data.get('scale', 'linear')
    if scale not in ('log', 'linear'):
        raise ParameterError(f'{where}.scale must be log or linear, got {scale!r}')
    integer = bool(data.get('integer', key == 'substeps'))
    if not 0.0 < low < high:
        raise ParameterError(f'{where}: need 0 < low < high, got [{low}, {high}]')
    start = _start_value(scenario, controller, sec, key)
    return Parameter(sec, key, low, high, scale == 'log', integer, start)


def _check_sobol(method: str, samples: int, where: str) -> None:
    if method == 'sobol' and samples & (samples - 1):
        raise ParameterError(
            f'{where}: Sobol draws need a power-of-two count (their balance), got {samples}'
        )


def _draws(data: Any, scenario: Scenario, controller: str, where: str) -> Campaign:
    """The plant draws: a campaign of one controller on ``scenario``."""
    data = section({'d': data}, 'd', where)
    check_keys(where, data, {'sampling', 'outcome', 'factors'})
    sampling = section(data, 'sampling', where)
    check_keys(f'{where}.sampling', sampling, {'method', 'samples', 'seed'})
    method = sampling.get('method', 'lhs')
    if method not in METHODS or method == 'oat':
        raise ParameterError(f'{where}.sampling.method must be lhs or sobol, got {method!r}')
    outcome = section(data, 'outcome', where)
    check_keys(f'{where}.outcome', outcome, {'divergence_bound'})
    bound = _number(f'{where}.outcome.divergence_bound', outcome.get('divergence_bound', 0.5))
    if not bound > 0.0:
        raise ParameterError(f'{where}.outcome.divergence_bound must be > 0 [rad], got {bound}')
    nominal = load_model().as_dict()
    factors = []
    for name, spec in section(data, 'factors', where).items():
        target = FACTORS.get(name)
        base = base_value(target, scenario, nominal) if target else math.nan
        if target and target.section == 'disturbance' and not scenario.disturbance.enabled:
            raise ParameterError(
                f'{where}.factors.{name} would do nothing: the scenario {scenario.name} has its '
                'disturbance disabled'
            )
        factors.append(parse_factor(str(name), spec, base, f'{where}.factors.{name}'))
    if not factors:
        raise ParameterError(f'{where}.factors: the gains need plants to hold on')
    samples = integer_value(f'{where}.sampling.samples', sampling.get('samples', 32), 1)
    _check_sobol(method, samples, f'{where}.sampling.samples')
    return Campaign(
        name=where,
        scenario=scenario,
        scenario_doc={},
        controllers=(controller,),
        method=method,
        samples=samples,
        seed=integer_value(f'{where}.sampling.seed', sampling.get('seed', 0), 0),
        levels=2,
        divergence_bound=bound,
        factors=tuple(factors),
        nominal=nominal,
    )


def load_tune(name_or_path: str | Path) -> TuneSpec:
    """Load and validate a tuning file (a path or a shipped name, :func:`tune_path`)."""
    path = tune_path(name_or_path)
    doc = load_yaml(path)
    if set(doc) != {'tune'}:
        raise ConfigError(f'{path}: the only top-level key must be `tune:`')
    data = section(doc, 'tune', path)
    where = str(path)
    check_keys(where, data, _TOP_KEYS)
    raw = data.get('scenario')
    if not isinstance(raw, str) or not raw:
        raise ParameterError(f'{where}: tune.scenario must be a shipped name or a YAML path')
    relative = raw.endswith(('.yaml', '.yml')) and not Path(raw).is_absolute()
    scenario = load_scenario(scenario_path(path.parent / raw if relative else raw))
    controller = data.get('controller', 'proposed')
    if not isinstance(controller, str) or controller not in VARIANTS:
        raise ParameterError(f'{where}: unknown controller {controller!r}')
    draws = _draws(data.get('draws'), scenario, controller, f'{where}: draws')
    held = section(data, 'held_out', where)
    check_keys(f'{where}: held_out', held, {'samples', 'seed'})
    held_out = replace(
        draws,
        samples=integer_value(f'{where}: held_out.samples', held.get('samples', 1000), 1),
        seed=integer_value(f'{where}: held_out.seed', held.get('seed', draws.seed + 1), 0),
    )
    _check_sobol(held_out.method, held_out.samples, f'{where}: held_out.samples')
    if held_out.seed == draws.seed:
        raise ParameterError(f'{where}: held_out.seed must differ from draws.sampling.seed')
    objective = section(data, 'objective', where)
    check_keys(f'{where}: objective', objective, {'metric', 'quantile'})
    metric = objective.get('metric', 'mu')
    if metric not in METRICS:
        raise ParameterError(f'{where}: objective.metric must be one of {", ".join(METRICS)}')
    q = _number(f'{where}: objective.quantile', objective.get('quantile', 0.95))
    if not 0.0 < q <= 1.0:
        raise ParameterError(f'{where}: objective.quantile must be in (0, 1], got {q}')
    constraints = section(data, 'constraints', where)
    check_keys(f'{where}: constraints', constraints, {'peak_u'})
    peak_u = constraints.get('peak_u', scenario.plant.valve_limit)
    if isinstance(peak_u, bool) or not isinstance(peak_u, (int, float)) or not peak_u > 0:
        raise ParameterError(f'{where}: constraints.peak_u must be > 0 [V], got {peak_u!r}')
    opt = section(data, 'optimiser', where)
    check_keys(f'{where}: optimiser', opt, {'method', 'budget', 'seed'})
    method = opt.get('method', 'de')
    if method not in OPTIMISERS:
        raise ParameterError(f'{where}: optimiser.method must be one of {", ".join(OPTIMISERS)}')
    raw_params = section(data, 'parameters', where)
    if not raw_params:
        raise ParameterError(f'{where}: tune.parameters is empty: nothing to search')
    parameters = tuple(
        _parameter(n, d, scenario, controller, f'{where}: parameters.{n}')
        for n, d in raw_params.items()
    )
    spec = TuneSpec(
        name=str(data.get('name', path.stem)),
        description=str(data.get('description', '')),
        scenario=scenario,
        controller=controller,
        draws=draws,
        held_out=held_out,
        metric=metric,
        quantile=q,
        peak_u=float(peak_u),
        method=method,
        budget=integer_value(f'{where}: optimiser.budget', opt.get('budget', 400), 2),
        seed=integer_value(f'{where}: optimiser.seed', opt.get('seed', 0), 0),
        parameters=parameters,
        source=str(path),
    )
    _check_buildable(spec, where)
    return spec


def _check_buildable(spec: TuneSpec, where: str) -> None:
    """The cores must accept the starting values and both corners of the search box (a
    planner bound on a ``bounds: capability`` scenario, say, is refused here, not after the
    search)."""
    corners = (
        ('the starting values', spec.start()),
        ('the low corner of the box', {p.name: p.value(0.0) for p in spec.parameters}),
        ('the high corner of the box', {p.name: p.value(1.0) for p in spec.parameters}),
    )
    for label, values in corners:
        try:
            build_loop(spec.with_values(spec.scenario, values), spec.controller)
        except EhsError as exc:
            raise ParameterError(f'{where}: the cores refuse {label}: {exc}') from None
