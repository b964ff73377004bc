# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Scenario files: what a run simulates (reference, disturbances, plant, overrides, metrics).

A scenario is a YAML mapping under the key ``scenario``::

    scenario:
      name: case1                      # the key of this run in results and bag names
      description: free text
      duration: 10.0                   # [s]
      period: 1.0e-3                   # control period T [s]
      reference: {type: step, time: 5.0, amplitude: 0.3927}   # ehs_planner.references
      disturbance: {enabled: true, d1_amplitude: 500.0, ...}  # eq 60
      plant: {substeps: 20, valve_limit: .inf, ...}           # ehs_plant PlantConfig
      true_model: {J: 0.22}            # true plant = model.yaml + these deviations;
                                       # valve_null_offset [V]: the spool's centre
      nominal_model: rig.yaml          # the model the estimator, planner and controller
                                       # use: a model YAML (relative to this file, e.g. what
                                       # ehs_identify wrote) or a mapping of model.yaml's
                                       # fields over it; default model.yaml (Table 1)
      planner: {law: sat}              # overrides of ehs_planner/config/planner.yaml
      observers: {}                    # overrides of ehs_observers/config/observers.yaml
      controller: {}                   # overrides of ehs_controller/config/controller.yaml
      metrics: {windows: [[1.0, 3.0], [7.0, 9.0]]}           # steady-state windows [s]
      latency: {fixed: 4.0e-4, dac_update: next_tick}   # offline only (ehs_workbench.latency)

``--overrides FILE`` (:func:`add_overrides_argument`, on ``ehs_offline``, ``ehs_launch``,
``ehs_study`` and ``ehs_campaign run``) merges a scenario fragment of gains over the scenario
(:func:`load_overrides`, :meth:`Scenario.with_overrides`): a YAML of the same shape holding
only the override sections, what ``ehs_tune`` writes as ``gains.yaml``::

    scenario:
      controller: {k1: 180.0, k2: 120.0, k3: 90.0, Tf: 2.0e-3}
      observers: {omega1: 300.0, omega2: 300.0}
      planner: {a_max: 30.0, a_min: -30.0}

Each section is merged key by key over the scenario's own (the fragment's keys win, the
scenario's other keys stay; a key's value replaces the scenario's whole, a mapping too); the
values are checked as the scenario's own are, when the cores are built. With ``--model`` both
apply.

The paper's two case studies ship as ``config/scenarios/case1.yaml`` and ``case2.yaml``
(:data:`BUILTIN_SCENARIOS`, what ``all`` runs); every YAML in that folder is a shipped
scenario, named by its file name (:func:`shipped_scenarios`, ``ehs_offline --list``).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ehs_plant.simulator import Disturbance, PlantConfig
from ehs_runtime.config import config_dir, load_model, load_yaml, section
from ehs_runtime.errors import ConfigError, ParameterError
from ehs_runtime.model import ModelParams
from ehs_runtime.params import key_list
from ehs_runtime.timebase import SampledRun, period_ns
from ehs_workbench.latency import LatencyParams

__all__ = [
    'BUILTIN_SCENARIOS',
    'OVERRIDE_SECTIONS',
    'Scenario',
    'add_model_argument',
    'add_overrides_argument',
    'load_overrides',
    'load_scenario',
    'scenario_path',
    'scenarios_dir',
    'shipped_scenarios',
    'with_model',
    'with_overrides',
    'write_shortened',
]

BUILTIN_SCENARIOS = ('case1', 'case2')

#: The scenario sections an overrides file (``--overrides``) may hold.
OVERRIDE_SECTIONS = ('controller', 'observers', 'planner')

_KEYS = {
    'name',
    'description',
    'duration',
    'period',
    'reference',
    'disturbance',
    'plant',
    'true_model',
    'nominal_model',
    'planner',
    'observers',
    'controller',
    'metrics',
    'latency',
}


@dataclass(frozen=True)
class Scenario(SampledRun):
    """A validated scenario (see the module docstring for the YAML form)."""

    name: str
    duration: float
    period: float
    reference: dict[str, Any]
    disturbance: Disturbance = field(default_factory=Disturbance)
    plant: PlantConfig = field(default_factory=PlantConfig)
    true_model: dict[str, Any] = field(default_factory=dict)
    planner: dict[str, Any] = field(default_factory=dict)
    observers: dict[str, Any] = field(default_factory=dict)
    controller: dict[str, Any] = field(default_factory=dict)
    windows: tuple[tuple[float, float], ...] = ()
    description: str = ''
    source: str = ''
    #: Command latency of the offline loop (ehs_workbench.latency); None: none (the default).
    latency: LatencyParams | None = None
    #: The model file the loop's cores use ('' = model.yaml); see :meth:`nominal`.
    nominal_model_file: str = ''
    #: Fields over model.yaml for the loop's cores (a scenario's ``nominal_model:`` mapping).
    nominal_model: dict[str, Any] = field(default_factory=dict)

    def nominal(self) -> ModelParams:
        """The model the estimator, planner and controller use (the true plant is model.yaml
        with ``true_model``'s deviations, whatever this says)."""
        model = load_model(self.nominal_model_file or None)
        return model.with_overrides(self.nominal_model) if self.nominal_model else model

    def with_model(self, path: str | Path) -> Scenario:
        """This scenario with the loop's nominal model from ``path`` (``--model``)."""
        resolved = Path(path).resolve()
        load_model(resolved)  # refused here, with the file's name, when it is no model
        return replace(self, nominal_model_file=str(resolved), nominal_model={})

    def with_overrides(self, fragment: Mapping[str, Mapping[str, Any]]) -> Scenario:
        """This scenario with ``fragment``'s sections (``{'controller': {...}, ...}``, see
        :func:`load_overrides`) merged key by key over its own: the fragment's keys win, the
        scenario's other keys stay. The values are checked when the cores are built."""
        unknown = set(fragment) - set(OVERRIDE_SECTIONS)
        if unknown:
            raise ParameterError(
                f'overrides: {key_list(unknown)} cannot be overridden (only '
                f'{", ".join(OVERRIDE_SECTIONS)})'
            )
        merged: dict[str, Any] = {}
        for key, values in fragment.items():
            if not isinstance(values, Mapping):
                raise ParameterError(f'overrides: {key} must be a mapping, got {values!r:.80}')
            merged[key] = {**getattr(self, key), **values}
        return replace(self, **merged)

    def __post_init__(self) -> None:
        if not self.name or not isinstance(self.name, str):
            raise ParameterError('scenario name must be a non-empty string')
        for what, value in (('duration', self.duration), ('period', self.period)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ParameterError(f'scenario {what} must be a positive number, got {value!r}')
        period_ns(self.period)
        if self.samples < 1:
            raise ParameterError('scenario duration must cover at least one period')
        for lo, hi in self.windows:
            if not (0.0 <= lo < hi):
                raise ParameterError(f'metrics window [{lo}, {hi}) is empty or negative')

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], source: str = '<mapping>') -> Scenario:
        """Build from the mapping under ``scenario:``."""
        if not isinstance(data, Mapping):
            raise ParameterError(f'{source}: a scenario must be a mapping, got {data!r:.80}')
        unknown = set(data) - _KEYS
        if unknown:
            raise ParameterError(f'{source}: unknown scenario key(s): {key_list(unknown)}')
        if 'reference' not in data or not isinstance(data['reference'], Mapping):
            raise ParameterError(f'{source}: a scenario needs a reference mapping')
        for key in ('name', 'description'):
            if data.get(key) is not None and not isinstance(data[key], str):
                raise ParameterError(f'{source}: scenario {key} must be a string')
        try:
            return cls(
                name=data.get('name') or Path(source).stem,
                description=data.get('description') or '',
                duration=_number(data.get('duration', 10.0), 'duration'),
                period=_number(data.get('period', 1.0e-3), 'period'),
                reference=dict(data['reference']),
                disturbance=Disturbance.from_mapping(section(data, 'disturbance', source)),
                plant=PlantConfig.from_mapping(section(data, 'plant', source)),
                true_model=section(data, 'true_model', source),
                planner=section(data, 'planner', source),
                observers=section(data, 'observers', source),
                controller=section(data, 'controller', source),
                windows=_windows(section(data, 'metrics', source).get('windows', [])),
                source=source,
                latency=(
                    LatencyParams.from_mapping(section(data, 'latency', source))
                    if 'latency' in data
                    else None
                ),
                **_nominal_model(data.get('nominal_model'), source),
            )
        except (TypeError, ValueError, OverflowError) as exc:
            raise ParameterError(f'{source}: {exc}') from None


def add_model_argument(parser: argparse.ArgumentParser) -> None:
    """``--model FILE``, the same on every tool that runs a scenario."""
    parser.add_argument(
        '--model',
        metavar='FILE',
        help='the nominal model of the estimator, planner and controller (a model YAML, e.g. '
        "ehs_identify's; replaces the scenario's nominal_model:); the simulated plant stays "
        "model.yaml with the scenario's true_model",
    )


def with_model(scenario: Scenario, path: str | Path | None) -> Scenario:
    """``scenario`` with ``--model``'s file, or unchanged when none was given."""
    return scenario if path is None else scenario.with_model(path)


def add_overrides_argument(parser: argparse.ArgumentParser) -> None:
    """``--overrides FILE``, the same on every tool that runs a scenario."""
    parser.add_argument(
        '--overrides',
        metavar='FILE',
        help='a scenario fragment of gains merged key by key over the scenario: a YAML with '
        'only scenario: {controller: {...}, observers: {...}, planner: {...}} (what ehs_tune '
        'writes as gains.yaml); with --model both apply',
    )


def load_overrides(path: str | Path) -> dict[str, dict[str, Any]]:
    """The sections of an overrides file (``--overrides``): ``{section: {key: value}}`` of
    those it has of :data:`OVERRIDE_SECTIONS` (an empty or null section is ``{}``).

    Refused with a :class:`ConfigError` naming the file and the key: a top level other than
    exactly ``scenario:``, another key in it (``plant:``, ``duration:``, ...), a section that
    is not a mapping. The values are not checked here (see :meth:`Scenario.with_overrides`).
    """
    data = load_yaml(path)
    if set(data) != {'scenario'}:
        found = f'top-level key(s) {key_list(set(data) - {"scenario"})}' if data else 'nothing'
        raise ConfigError(
            f'{path}: an overrides file holds exactly one top-level key, `scenario:`; '
            f'found {found}'
        )
    body = data['scenario']
    if body is None:
        return {}
    if not isinstance(body, Mapping):
        raise ConfigError(f'{path}: scenario must be a mapping of sections, got {body!r:.80}')
    unknown = set(body) - set(OVERRIDE_SECTIONS)
    if unknown:
        raise ConfigError(
            f'{path}: scenario key(s) {key_list(unknown)} cannot be overridden: an overrides '
            f'file holds only {", ".join(OVERRIDE_SECTIONS)}'
        )
    out: dict[str, dict[str, Any]] = {}
    for key, value in body.items():
        if value is not None and not isinstance(value, Mapping):
            raise ConfigError(f'{path}: scenario.{key} must be a mapping, got {value!r:.80}')
        out[key] = dict(value or {})
    return out


def with_overrides(scenario: Scenario, path: str | Path | None) -> Scenario:
    """``scenario`` with ``--overrides``'s file merged in, or unchanged when none was given."""
    return scenario if path is None else scenario.with_overrides(load_overrides(path))


def _nominal_model(raw: Any, source: str) -> dict[str, Any]:
    """The ``nominal_model:`` entry as the Scenario fields it sets (checked by loading it)."""
    if raw is None:
        return {}
    if isinstance(raw, str):
        path = Path(raw).expanduser()
        if not path.is_absolute():
            path = Path(source).resolve().parent / path
        load_model(path)
        return {'nominal_model_file': str(path)}
    if isinstance(raw, Mapping):
        values = dict(raw)
        load_model().with_overrides(values)
        return {'nominal_model': values}
    raise ParameterError(
        f'{source}: nominal_model must be a model YAML path or a mapping of model fields, '
        f'got {raw!r:.80}'
    )


def _number(value: Any, what: str) -> float:
    """A number of the scenario as a float (a bool is not a number)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ParameterError(f'scenario {what} must be a positive number, got {value!r:.80}')
    if isinstance(value, int) and not -sys.float_info.max <= value <= sys.float_info.max:
        raise ParameterError(f'scenario {what} must be a number, got an integer beyond a double')
    return float(value)


def _windows(raw: Any) -> tuple[tuple[float, float], ...]:
    """``metrics.windows``: a list of ``[lo, hi]`` pairs of numbers."""
    if not isinstance(raw, (list, tuple)) or not all(
        isinstance(pair, (list, tuple)) and len(pair) == 2 for pair in raw
    ):
        raise ParameterError(f'metrics windows must be a list of [lo, hi] pairs, got {raw!r:.80}')
    return tuple((_number(lo, 'window end'), _number(hi, 'window end')) for lo, hi in raw)


def scenarios_dir() -> Path:
    """The installed folder of the shipped scenario YAML files."""
    return config_dir('ehs_workbench') / 'scenarios'


def shipped_scenarios() -> tuple[str, ...]:
    """Names of the shipped scenarios (the YAML files of :func:`scenarios_dir`), sorted."""
    return tuple(sorted(p.stem for p in scenarios_dir().glob('*.yaml')))


def scenario_path(name_or_path: str | Path) -> Path:
    """A shipped scenario name (``case1``) or a path to a scenario YAML."""
    path = Path(name_or_path)
    if path.suffix in ('.yaml', '.yml'):
        if not _is_file(path):
            problem = 'is not a file' if _exists(path) else 'not found'
            raise ConfigError(f'scenario file {path} {problem}')
        return path
    builtin = scenarios_dir() / f'{name_or_path}.yaml'
    if not _is_file(builtin):
        raise ConfigError(
            f'unknown scenario {name_or_path!r}: give a YAML path or one of the shipped '
            f'scenarios: {", ".join(shipped_scenarios())}'
        )
    return builtin


def _is_file(path: Path) -> bool:
    """``path.is_file()``, False for a name the system refuses (too long, NUL, …)."""
    try:
        return path.is_file()
    except (OSError, ValueError):
        return False


def _exists(path: Path) -> bool:
    try:
        return path.exists()
    except (OSError, ValueError):
        return False


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load and validate a scenario by built-in name or YAML path."""
    path = scenario_path(name_or_path)
    data = load_yaml(path)
    if 'scenario' not in data:
        raise ConfigError(f'{path}: the top-level key must be `scenario:`')
    return Scenario.from_mapping(section(data, 'scenario', path), source=str(path))


def write_shortened(name: str, duration: float, folder: Path, step_time: float = 0.25) -> Path:
    """A shipped scenario shortened to ``duration`` [s], written to ``folder``; its path.

    A step reference is moved to ``step_time`` so the step happens in the short run, and
    the metrics window becomes the whole run (``<name>_short``: the shortened case 1 / case 2
    of the tests and the studies; the other sections are the scenario's own).
    """
    import yaml

    data = yaml.safe_load(scenario_path(name).read_text(encoding='utf-8'))
    body = data['scenario']
    body['name'] = f'{name}_short'
    body['duration'] = duration
    if body['reference']['type'] == 'step':
        body['reference']['time'] = step_time
    body['metrics'] = {'windows': [[0.0, duration]]}
    path = Path(folder) / f'{name}_short.yaml'
    path.write_text(yaml.safe_dump(data), encoding='utf-8')
    return path
