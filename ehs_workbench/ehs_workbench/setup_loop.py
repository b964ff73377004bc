# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Build the cores of one closed loop from a scenario and a controller name.

One place decides how installed YAML defaults and a scenario's overrides combine, so the
offline simulator and every node construct identical cores:

- nominal model: ``ehs_runtime/config/model.yaml`` (the single source of Table 1);
- true plant: nominal + ``scenario.true_model``; disturbances and plant settings from the
  scenario;
- estimator: ``ehs_observers/config/observers.yaml`` + ``scenario.observers``;
- planner: ``ehs_planner/config/planner.yaml`` + ``scenario.planner``;
- controller: ``ehs_controller/config/controller.yaml`` (common + variant) +
  ``scenario.controller``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from ehs_controller.controller import BacksteppingController
from ehs_controller.funnel import rho as funnel_rho
from ehs_controller.params import ControllerParams, load_controller_params
from ehs_controller.variants import VARIANTS, Variant
from ehs_observers.estimators import Estimator, make_estimator
from ehs_observers.params import ObserverParams
from ehs_planner.config import planner_params_from_mapping
from ehs_planner.excitation import check_capability
from ehs_planner.planner import PlannerParams, TrajectoryPlanner
from ehs_planner.references import Reference, reference_from_mapping
from ehs_plant.simulator import PlantSimulator, ValveTruth, split_true_model
from ehs_runtime.config import config_path, load_model, load_yaml, section
from ehs_runtime.errors import ParameterError
from ehs_runtime.model import ModelParams
from ehs_workbench.scenario import Scenario

__all__ = [
    'LoopParts',
    'build_loop',
    'controller_params',
    'estimator_params',
    'paper_rho',
    'planner_params',
    'variant',
]

_BOUND_KEYS = ('v_max', 'v_min', 'a_max', 'a_min')


def variant(controller: str) -> Variant:
    """The :class:`Variant` of a controller name, with a clear error for unknown names."""
    try:
        return VARIANTS[controller]
    except KeyError:
        raise ParameterError(
            f'unknown controller {controller!r}: choose from {", ".join(VARIANTS)}'
        ) from None


def estimator_params(overrides: Mapping[str, Any]) -> ObserverParams:
    """Installed observer defaults with a scenario's overrides."""
    path = config_path('ehs_observers', 'observers.yaml')
    merged = section(load_yaml(path), 'observers', path)
    merged.update(overrides)
    return ObserverParams.from_mapping(merged)


def planner_params(overrides: Mapping[str, Any], model: ModelParams) -> PlannerParams:
    """Installed planner defaults with a scenario's overrides.

    ``bounds: capability`` in the overrides drops the installed explicit bounds; a
    ``capability`` mapping in the overrides updates the installed options key by key (so
    ``capability: {u_max: 10.0}`` keeps the installed ``d1_peak``, ``margin``, ``a_limit``).
    """
    path = config_path('ehs_planner', 'planner.yaml')
    merged = section(load_yaml(path), 'planner', path)
    if overrides.get('bounds') == 'capability':
        for key in _BOUND_KEYS:
            merged.pop(key, None)
    installed = merged.get('capability')
    merged.update(overrides)
    capability = overrides.get('capability')
    if isinstance(capability, Mapping) and isinstance(installed, Mapping):
        merged['capability'] = {**installed, **capability}
    return planner_params_from_mapping(merged, model)


def controller_params(controller: str, overrides: Mapping[str, Any]) -> ControllerParams:
    """Installed controller defaults (common + variant) with a scenario's overrides."""
    variant(controller)
    base = load_controller_params(controller)
    if not overrides:
        return base
    return ControllerParams.from_mapping({**base.as_dict(), **overrides})


def paper_rho(params: ControllerParams) -> Callable[[float], float]:
    """ρ(t) of the given funnel parameters (the proposed controller's: the paper's eq 34)."""
    rho0, rho_inf, phi = params.rho0, params.rho_inf, params.phi

    def rho_of_t(t: float) -> float:
        return funnel_rho(t, rho0, rho_inf, phi)

    return rho_of_t


@dataclass
class LoopParts:
    """Every core of one closed loop, constructed and reset."""

    nominal: ModelParams
    plant: PlantSimulator
    estimator: Estimator
    planner: TrajectoryPlanner
    controller: BacksteppingController
    reference: Reference
    paper_rho: Callable[[float], float]


def build_loop(scenario: Scenario, controller: str) -> LoopParts:
    """Construct plant, estimator, planner, controller and reference for one run."""
    v = variant(controller)
    nominal = scenario.nominal()
    model, valve = split_true_model(scenario.true_model)
    truth = load_model().with_overrides(model)  # the plant's own, whatever the cores assume
    plant = PlantSimulator(
        truth, scenario.disturbance, scenario.plant, ValveTruth.from_mapping(valve)
    )
    plant.reset()
    estimator = make_estimator(v.estimator, nominal, estimator_params(scenario.observers))
    filter_params = planner_params(scenario.planner, nominal)
    planner = TrajectoryPlanner(filter_params)
    planner.reset()
    ctrl = BacksteppingController(nominal, controller_params(controller, scenario.controller))
    ctrl.reset()
    reference = reference_from_mapping(scenario.reference)
    check_capability(reference, filter_params)
    rho_of_t = paper_rho(load_controller_params('proposed'))
    return LoopParts(nominal, plant, estimator, planner, ctrl, reference, rho_of_t)
