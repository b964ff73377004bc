# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The campaign YAML: a base scenario, controllers, sampling and the factors drawn.

::

    campaign:
      name: paper_robustness
      description: free text
      scenario: case2                  # built-in name or a scenario YAML (relative to here)
      controllers: [proposed, deso_bc, seso_bc]
      sampling: {method: lhs, samples: 200, seed: 2026}   # lhs | sobol | oat (levels: 5)
      outcome: {divergence_bound: 0.5}                    # |ε1| above it [rad]: diverged
      factors:
        J: {dist: uniform, percent: 20}                   # ±20 % about the base value
        d1_amplitude: {dist: uniform, low: 0.0, high: 1000.0}
        pressure_noise_std: {dist: normal, mean: 1.0e+4, std: 5.0e+3, low: 0.0}
        valve_limit: {dist: values, values: [.inf, 10.0]}

Factors (:data:`FACTORS`) are the true-model parameters (the plant = nominal model with the
drawn values; the cores keep the nominal model), the true valve's null offset
``valve_null_offset`` [V] (any sign; a ``percent`` of its base 0 is no spread: give
``low``/``high``), its spool's ``valve_bandwidth`` [Hz] (0: none) and ``valve_damping``,
the eq-60 disturbance amplitudes and frequencies, the encoder quantum, the pressure noise,
the valve limit and the command latency ``latency`` (the fixed part of the offline latency
model, :mod:`ehs_workbench.latency`; the base scenario's jitter, drop and ``dac_update``
rule are kept). The base value of a factor (the centre of ``percent``, the mean of
``normal`` by default, the value held in the one-factor-at-a-time mode) is the base
scenario's.

Everything is checked at load: unknown keys, unknown factors or controllers, and
distributions that are impossible (empty or reversed ranges, non-positive spreads) or that
reach values the plant cannot take (a non-positive inertia, a negative noise, …) are a
:class:`~ehs_runtime.errors.ParameterError` naming the key.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ehs_controller.variants import VARIANTS
from ehs_plant.simulator import MAX_SPOOL_BANDWIDTH, VALVE_PREFIX, ValveTruth
from ehs_runtime.config import config_dir, load_model, load_yaml, section
from ehs_runtime.errors import ConfigError, ParameterError
from ehs_runtime.params import key_list
from ehs_workbench.scenario import OVERRIDE_SECTIONS, Scenario, load_scenario, scenario_path

__all__ = [
    'FACTORS',
    'METHODS',
    'Campaign',
    'Factor',
    'FactorTarget',
    'campaign_path',
    'check_keys',
    'integer_value',
    'load_campaign',
]

#: Version of the campaign schema (part of the campaign hash).
SCHEMA_VERSION = 1

METHODS = ('lhs', 'sobol', 'oat')

_TOP_KEYS = {'name', 'description', 'scenario', 'controllers', 'sampling', 'outcome', 'factors'}
_SAMPLING_KEYS = {'method', 'samples', 'seed', 'levels'}
_OUTCOME_KEYS = {'divergence_bound'}
_FACTOR_KEYS = {
    'uniform': {'dist', 'percent', 'low', 'high'},
    'normal': {'dist', 'mean', 'std', 'std_percent', 'low', 'high'},
    'values': {'dist', 'values'},
}


@dataclass(frozen=True)
class FactorTarget:
    """What a factor changes in the scenario and which values it may take.

    ``section`` is ``true_model`` (a field of the true plant's model, or of its valve,
    :class:`~ehs_plant.simulator.ValveTruth`, as ``valve_<field>``), ``disturbance`` (of
    :class:`~ehs_plant.simulator.Disturbance`), ``plant`` (of
    :class:`~ehs_plant.simulator.PlantConfig`) or ``latency`` (of
    :class:`~ehs_workbench.latency.LatencyParams`, the offline command latency). The domain is
    ``lower < v`` (``lower <= v`` when ``closed``), ``v < upper``, and ``v`` finite unless
    ``infinite_ok``.
    """

    name: str
    section: str
    unit: str
    label: str
    lower: float
    closed: bool = False
    infinite_ok: bool = False
    upper: float = math.inf

    def admits(self, value: float) -> bool:
        """Whether the plant can take ``value``."""
        if math.isnan(value) or (math.isinf(value) and not (self.infinite_ok and value > 0)):
            return False
        if self.upper < math.inf and not value < self.upper:
            return False
        return value >= self.lower if self.closed else value > self.lower

    def domain(self) -> str:
        """The domain in words (for error messages)."""
        sign = '>=' if self.closed else '>'
        text = f'{sign} {self.lower:g}'
        if self.upper < math.inf:
            text += f' and < {self.upper:g}'
        return text + (' (inf allowed)' if self.infinite_ok else ', finite')


def _targets() -> dict[str, FactorTarget]:
    model = [
        ('J', 'kg m²', 'load inertia J'),
        ('B', 'N m s/rad', 'viscous friction B'),
        ('beta_e', 'Pa', 'bulk modulus βe'),
        ('kt', 'm³/(s V Pa^0.5)', 'flow gain kt'),
        ('Ct', 'm³/(s Pa)', 'leakage Ct'),
        ('Af', 'N m', 'Coulomb friction Af'),
        ('Ps', 'Pa', 'supply pressure Ps'),
        ('Vt', 'm³', 'control volume Vt'),
    ]
    out = {n: FactorTarget(n, 'true_model', u, lab, 0.0) for n, u, lab in model}
    # the true valve beyond eq 4 (ehs_plant.simulator.ValveTruth)
    out['valve_null_offset'] = FactorTarget(
        'valve_null_offset', 'true_model', 'V', 'valve null offset', -math.inf
    )
    out['valve_bandwidth'] = FactorTarget(
        'valve_bandwidth', 'true_model', 'Hz', 'valve bandwidth (0: none)', 0.0, closed=True,
        upper=MAX_SPOOL_BANDWIDTH,
    )  # fmt: skip
    out['valve_damping'] = FactorTarget(
        'valve_damping', 'true_model', '', 'valve damping', 0.0, upper=10.0
    )
    for name, unit, label in (
        ('d1_amplitude', 'rad/s²', 'd1 amplitude'),
        ('d1_frequency', 'rad/s', 'd1 frequency'),
        ('d2_amplitude', 'rad/s³', 'd2 amplitude'),
        ('d2_frequency', 'rad/s', 'd2 frequency'),
    ):
        out[name] = FactorTarget(name, 'disturbance', unit, label, 0.0, closed=True)
    out['encoder_resolution'] = FactorTarget(
        'encoder_resolution', 'plant', 'rad', 'encoder quantum', 0.0, closed=True
    )
    out['pressure_noise_std'] = FactorTarget(
        'pressure_noise_std', 'plant', 'Pa', 'pressure noise σ', 0.0, closed=True
    )
    out['valve_limit'] = FactorTarget(
        'valve_limit', 'plant', 'V', 'valve limit', 0.0, infinite_ok=True
    )
    # The offline command latency (ehs_workbench.latency): the fixed part of tau; the base
    # scenario's jitter, drop and dac_update rule are kept.
    out['latency'] = FactorTarget(
        'latency', 'latency', 's', 'command latency τ', 0.0, closed=True, upper=1.0
    )
    return out


#: Every factor a campaign can draw, by name.
FACTORS: Mapping[str, FactorTarget] = _targets()


@dataclass(frozen=True)
class Factor:
    """One drawn factor: its target, its distribution and its base value.

    ``kind`` is ``uniform`` (on ``[low, high]``), ``normal`` (``mean``, ``std``, truncated to
    ``[low, high]``, which may be infinite) or ``values`` (equally likely).
    """

    target: FactorTarget
    kind: str
    base: float
    low: float = -math.inf
    high: float = math.inf
    mean: float = math.nan
    std: float = math.nan
    values: tuple[float, ...] = ()

    @property
    def name(self) -> str:
        return self.target.name

    def ppf(self, u: np.ndarray) -> np.ndarray:
        """Values at the unit-interval points ``u`` (inverse CDF)."""
        u = np.asarray(u, dtype=float)
        if self.kind == 'uniform':
            return self.low + u * (self.high - self.low)
        if self.kind == 'normal':
            from scipy import stats  # here: the run workers never import scipy (seconds)

            a = (self.low - self.mean) / self.std
            b = (self.high - self.mean) / self.std
            return stats.truncnorm.ppf(u, a, b, loc=self.mean, scale=self.std)
        idx = np.minimum((u * len(self.values)).astype(int), len(self.values) - 1)
        return np.asarray(self.values, dtype=float)[idx]

    def levels(self, count: int) -> list[float]:
        """The one-at-a-time levels: ``count`` evenly spread points (every listed value)."""
        if self.kind == 'values':
            return list(self.values)
        if self.kind == 'uniform':
            return [float(v) for v in np.linspace(self.low, self.high, count)]
        # Normal: the quantiles (i + 1/2)/count, i.e. evenly spread in probability.
        return [float(v) for v in self.ppf((np.arange(count) + 0.5) / count)]

    def as_dict(self) -> dict[str, Any]:
        """The resolved distribution (for the campaign hash and metadata)."""
        out: dict[str, Any] = {'name': self.name, 'dist': self.kind, 'base': self.base}
        if self.kind == 'values':
            out['values'] = list(self.values)
        else:
            out.update(low=self.low, high=self.high)
        if self.kind == 'normal':
            out.update(mean=self.mean, std=self.std)
        return out


@dataclass(frozen=True)
class Campaign:
    """A validated campaign (see the module docstring)."""

    name: str
    scenario: Scenario
    scenario_doc: dict[str, Any]
    controllers: tuple[str, ...]
    method: str
    samples: int
    seed: int
    levels: int
    divergence_bound: float
    factors: tuple[Factor, ...]
    nominal: dict[str, float] = field(default_factory=dict)
    description: str = ''
    source: str = ''

    @property
    def factor_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.factors)

    def identity(self) -> dict[str, Any]:
        """Everything that decides the runs (what the hash covers)."""
        return {
            'schema': SCHEMA_VERSION,
            'name': self.name,
            'scenario': self.scenario_doc,
            'nominal_model': self.nominal,
            'controllers': list(self.controllers),
            'sampling': {
                'method': self.method,
                'samples': self.samples,
                'seed': self.seed,
                'levels': self.levels,
            },
            'outcome': {'divergence_bound': self.divergence_bound},
            'factors': [f.as_dict() for f in self.factors],
            # --model: the loop's model is then not in the scenario's text
            **(
                {'loop_model': self.scenario.nominal().as_dict()}
                if self.scenario.nominal_model_file
                else {}
            ),
            # --overrides: nor are the loop's gains (only sections that differ from the text)
            **{
                f'loop_{key}': getattr(self.scenario, key)
                for key in OVERRIDE_SECTIONS
                if getattr(self.scenario, key) != section(self.scenario_doc, key)
            },
        }

    @property
    def hash(self) -> str:
        """16 hex digits of the SHA-256 of :meth:`identity` (canonical JSON)."""
        text = json.dumps(self.identity(), sort_keys=True, allow_nan=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _number(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f'{where} must be a number, got {value!r}')
    if isinstance(value, int) and not -sys.float_info.max <= value <= sys.float_info.max:
        raise ParameterError(f'{where} must be a number, got an integer beyond a double')
    return float(value)


def integer_value(where: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ParameterError(f'{where} must be an integer >= {minimum}, got {value!r}')
    return value


def check_keys(where: str, data: Mapping[str, Any], allowed: set[str]) -> None:
    unknown = set(data) - allowed
    if unknown:
        raise ParameterError(
            f'{where}: unknown key(s) {key_list(unknown)}; allowed: {", ".join(sorted(allowed))}'
        )


def base_value(target: FactorTarget, scenario: Scenario, nominal: Mapping[str, float]) -> float:
    """The value the base scenario gives a factor."""
    if target.section == 'true_model':
        default = nominal.get(target.name)
        if default is None:  # the valve's: ValveTruth's defaults
            default = ValveTruth().as_dict()[target.name[len(VALVE_PREFIX) :]]
        return float(scenario.true_model.get(target.name, default))
    if target.section == 'latency':
        return float(scenario.latency.fixed) if scenario.latency is not None else 0.0
    holder = scenario.disturbance if target.section == 'disturbance' else scenario.plant
    return float(getattr(holder, target.name))


def parse_factor(name: str, data: Any, base: float, where: str) -> Factor:
    """One entry of ``factors:`` (checked against the factor's domain)."""
    if name not in FACTORS:
        raise ParameterError(f'{where}: unknown factor {name!r}; choose from {", ".join(FACTORS)}')
    target = FACTORS[name]
    if not isinstance(data, Mapping):
        raise ParameterError(f'{where}: must be a mapping with `dist`, got {data!r}')
    kind = data.get('dist')
    if not isinstance(kind, str) or kind not in _FACTOR_KEYS:
        raise ParameterError(f'{where}: dist must be one of {", ".join(_FACTOR_KEYS)}')
    check_keys(where, data, _FACTOR_KEYS[kind])
    if kind == 'values':
        raw = data.get('values')
        if not isinstance(raw, Sequence) or isinstance(raw, str) or not raw:
            raise ParameterError(f'{where}: values must be a non-empty list of numbers')
        values = tuple(_number(f'{where}.values', v) for v in raw)
        factor = Factor(target, kind, base, values=values)
        support = values
    elif kind == 'uniform':
        factor = _uniform(target, data, base, where)
        support = (factor.low, factor.high)
    else:
        factor = _normal(target, data, base, where)
        # Draws of a normal are finite: an infinite upper bound is never reached.
        support = (factor.low,) if factor.high == math.inf else (factor.low, factor.high)
    bad = [v for v in support if not target.admits(v)]
    if bad:
        raise ParameterError(
            f'{where}: the distribution reaches {name} = {bad[0]:g} {target.unit}, but {name} '
            f'must be {target.domain()}'
            + (' (bound a normal with `low`/`high`)' if kind == 'normal' else '')
        )
    return factor


def _uniform(target: FactorTarget, data: Mapping[str, Any], base: float, where: str) -> Factor:
    if 'percent' in data:
        if 'low' in data or 'high' in data:
            raise ParameterError(f'{where}: give either percent or low/high, not both')
        pct = _number(f'{where}.percent', data['percent'])
        if not (math.isfinite(pct) and pct > 0.0):
            raise ParameterError(f'{where}: percent must be > 0 and finite, got {pct:g}')
        if not math.isfinite(base) or base == 0.0:
            raise ParameterError(
                f'{where}: percent needs a finite, non-zero base value (the base scenario '
                f'has {target.name} = {base:g}): give low/high instead'
            )
        half = abs(base) * pct / 100.0
        return Factor(target, 'uniform', base, low=base - half, high=base + half)
    if 'low' not in data or 'high' not in data:
        raise ParameterError(f'{where}: a uniform needs percent, or low and high')
    low = _number(f'{where}.low', data['low'])
    high = _number(f'{where}.high', data['high'])
    if not (math.isfinite(low) and math.isfinite(high) and low < high):
        raise ParameterError(f'{where}: a uniform needs finite low < high, got [{low}, {high}]')
    return Factor(target, 'uniform', base, low=low, high=high)


def _normal(target: FactorTarget, data: Mapping[str, Any], base: float, where: str) -> Factor:
    mean = _number(f'{where}.mean', data.get('mean', base))
    if not math.isfinite(mean):
        raise ParameterError(f'{where}: the mean must be finite, got {mean:g}')
    if ('std' in data) == ('std_percent' in data):
        raise ParameterError(f'{where}: a normal needs exactly one of std, std_percent')
    if 'std' in data:
        std = _number(f'{where}.std', data['std'])
    else:
        std = abs(mean) * _number(f'{where}.std_percent', data['std_percent']) / 100.0
    if not (math.isfinite(std) and std > 0.0):
        raise ParameterError(f'{where}: the standard deviation must be > 0, got {std:g}')
    low = _number(f'{where}.low', data.get('low', -math.inf))
    high = _number(f'{where}.high', data.get('high', math.inf))
    if math.isnan(low) or math.isnan(high) or not low < high:
        raise ParameterError(f'{where}: the truncation needs low < high, got [{low}, {high}]')
    from scipy import stats

    mass = stats.norm.cdf(high, mean, std) - stats.norm.cdf(low, mean, std)
    if mass < 1e-9:
        raise ParameterError(
            f'{where}: [{low:g}, {high:g}] holds no probability of N({mean:g}, {std:g}²)'
        )
    return Factor(target, 'normal', base, low=low, high=high, mean=mean, std=std)


def _resolve_scenario(value: Any, folder: Path) -> Path:
    if not isinstance(value, str) or not value:
        raise ParameterError('campaign.scenario must be a built-in name or a YAML path')
    if value.endswith(('.yaml', '.yml')) and not Path(value).is_absolute():
        return scenario_path(folder / value)
    return scenario_path(value)


def campaign_path(name_or_path: str | Path) -> Path:
    """A campaign YAML path, or the name of an installed one (``paper_robustness``)."""
    path = Path(name_or_path)
    if path.suffix in ('.yaml', '.yml'):
        return path
    installed = config_dir('ehs_workbench') / 'campaigns' / f'{name_or_path}.yaml'
    if not installed.is_file():
        names = sorted(
            p.stem for p in installed.parent.glob('*.yaml') if 'campaign' in load_yaml(p)
        )
        raise ConfigError(
            f'unknown campaign {name_or_path!r}: give a YAML path or one of {", ".join(names)}'
        )
    return installed


def _controllers(controllers: Any, where: str) -> list[str]:
    """``campaign.controllers``: a non-empty list of distinct controller names."""
    if isinstance(controllers, str) or not isinstance(controllers, Sequence) or not controllers:
        raise ParameterError(f'{where}: controllers must be a non-empty list')
    for c in controllers:
        if not isinstance(c, str) or c not in VARIANTS:
            raise ParameterError(
                f'{where}: unknown controller {c!r}; choose from {", ".join(VARIANTS)}'
            )
    if len(set(controllers)) != len(controllers):
        raise ParameterError(f'{where}: a controller is listed twice')
    return list(controllers)


def load_campaign(path: str | Path, samples: int | None = None) -> Campaign:
    """Load and validate a campaign file (a path or an installed name, see
    :func:`campaign_path`); ``samples`` overrides ``sampling.samples`` (``sampling.levels``
    in the one-factor-at-a-time mode)."""
    path = campaign_path(path)
    doc = load_yaml(path)
    if set(doc) != {'campaign'}:
        raise ConfigError(f'{path}: the only top-level key must be `campaign:`')
    data = section(doc, 'campaign', path)
    where = str(path)
    check_keys(where, data, _TOP_KEYS)
    for key in ('name', 'description'):
        if not isinstance(data.get(key, ''), str):
            raise ParameterError(f'{where}: campaign.{key} must be a string')
    spath = _resolve_scenario(data.get('scenario', ''), path.parent)
    scenario = load_scenario(spath)
    scenario_doc = section(load_yaml(spath), 'scenario', spath)
    nominal = load_model().as_dict()

    controllers = _controllers(data.get('controllers', list(VARIANTS)), where)

    sampling = section(data, 'sampling', where)
    check_keys(f'{where}: sampling', sampling, _SAMPLING_KEYS)
    method = sampling.get('method', 'lhs')
    if method not in METHODS:
        raise ParameterError(f'{where}: sampling.method must be one of {", ".join(METHODS)}')
    n = integer_value(f'{where}: sampling.samples', sampling.get('samples', 100), 1)
    levels = integer_value(f'{where}: sampling.levels', sampling.get('levels', 5), 2)
    seed = integer_value(f'{where}: sampling.seed', sampling.get('seed', 0), 0)
    if samples is not None:
        if method == 'oat':
            levels = integer_value('--samples (the levels of each factor)', samples, 2)
        else:
            n = integer_value('--samples', samples, 1)
    if method == 'sobol' and n & (n - 1):
        raise ParameterError(
            f'{where}: Sobol draws need a power-of-two sample count (their balance), got {n}'
        )

    outcome = section(data, 'outcome', where)
    check_keys(f'{where}: outcome', outcome, _OUTCOME_KEYS)
    bound = _number(f'{where}: outcome.divergence_bound', outcome.get('divergence_bound', 0.5))
    if not (math.isfinite(bound) and bound > 0.0):
        raise ParameterError(f'{where}: outcome.divergence_bound must be > 0 [rad], got {bound}')

    raw_factors = section(data, 'factors', where)
    if not raw_factors:
        raise ParameterError(f'{where}: no factors: a campaign needs at least one')
    factors = []
    for name, spec in raw_factors.items():
        target = FACTORS.get(name)
        base = base_value(target, scenario, nominal) if target else math.nan
        if target and target.section == 'disturbance' and not scenario.disturbance.enabled:
            raise ParameterError(
                f'{where}: factors.{name} would do nothing: the base scenario '
                f'{scenario.name} has its disturbance disabled'
            )
        factors.append(parse_factor(str(name), spec, base, f'{where}: factors.{name}'))

    return Campaign(
        name=str(data.get('name', path.stem)),
        description=str(data.get('description', '')),
        scenario=scenario,
        scenario_doc=scenario_doc,
        controllers=tuple(controllers),
        method=method,
        samples=n,
        seed=seed,
        levels=levels,
        divergence_bound=bound,
        factors=tuple(factors),
        nominal=nominal,
        source=str(path),
    )
