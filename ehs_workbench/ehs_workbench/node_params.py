# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""ROS parameters of every node of one run, from a scenario and a controller name.

The values come from :mod:`ehs_workbench.setup_loop`, the same merge of installed YAML and
scenario overrides the offline simulator uses, so the node graph runs exactly the cores
the offline run does. :func:`write_params_file` writes them as a ``--params-file`` YAML.
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import yaml

from ehs_plant.defaults import load_plant_defaults
from ehs_runtime.contract import NAMESPACE
from ehs_workbench.scenario import Scenario
from ehs_workbench.setup_loop import (
    controller_params,
    estimator_params,
    planner_params,
    variant,
)

__all__ = ['LOOP_NODES', 'node_parameters', 'write_params_file']

#: The loop nodes: ROS node name -> Python module run with ``python -m``.
LOOP_NODES = {
    'plant': 'ehs_plant.plant_node',
    'estimator': 'ehs_observers.estimator_node',
    'planner': 'ehs_planner.planner_node',
    'controller': 'ehs_controller.controller_node',
}


def _ros_value(value: Any) -> Any:
    """A value as a ROS parameter accepts it (floats stay floats, tuples become lists)."""
    if isinstance(value, tuple):
        return [_ros_value(v) for v in value]
    return value


def node_parameters(
    scenario: Scenario, controller: str, mode: str = 'lockstep'
) -> dict[str, dict[str, Any]]:
    """``{node name: {parameter: value}}`` for the loop nodes of one run."""
    v = variant(controller)
    nominal = scenario.nominal()
    model_file = {'model_file': nominal_model_file(scenario)}
    plant: dict[str, Any] = {
        'mode': mode,
        'period': scenario.period,
        'duration': scenario.duration,
        **scenario.plant.as_dict(),
    }
    if mode != 'lockstep' and not math.isfinite(scenario.plant.valve_limit):
        del plant[
            'valve_limit'
        ]  # realtime keeps the plant's own ±10 V unless the scenario sets one
    for key, value in scenario.disturbance.as_dict().items():
        plant[f'disturbance.{key}'] = value
    for key, value in scenario.true_model.items():
        plant[f'true_{key}'] = float(value)
    estimator = {
        'estimator': v.estimator,
        'period': scenario.period,
        **estimator_params(scenario.observers).as_dict(),
        **model_file,
    }
    planner = {
        **planner_params(scenario.planner, nominal).as_dict(),
        'period': scenario.period,
        'mode': mode,
        'reference': yaml.safe_dump(scenario.reference, default_flow_style=True).strip(),
        **model_file,
    }
    ctrl = {
        'controller': controller,
        'period': scenario.period,
        'mode': mode,
        **controller_params(controller, scenario.controller).as_dict(),
        **model_file,
    }
    if mode == 'realtime':
        # The actuator runs until stopped; the run is the scenario's duration after the
        # engagement, which the planner and the controller count on its stamps.
        plant['duration'] = 0.0
        # The simulated disturbance acts from the engagement (the launcher switches it on):
        # at 0 V in standby it would otherwise drive the plant away before the run.
        plant['disturbance.enabled'] = False
        planner['duration'] = scenario.duration
        ctrl['duration'] = scenario.duration
        # The controller never asks for more than the actuator applies: under load an
        # unlimited output reached 1e279 V (the actuator clipped it; the record did not).
        limit = scenario.plant.valve_limit
        if not math.isfinite(limit):
            limit = float(load_plant_defaults('realtime')['plant']['valve_limit'])
        ctrl['u_limit'] = min(ctrl['u_limit'], limit)
    return {
        'plant': plant,
        'estimator': estimator,
        'planner': planner,
        'controller': ctrl,
    }


def nominal_model_file(scenario: Scenario) -> str:
    """The ``model_file`` of the estimator, planner and controller nodes: '' (model.yaml),
    the scenario's file, or its ``nominal_model:`` mapping written once to a file named by its
    content in the temporary folder (the nodes read a file)."""
    if not scenario.nominal_model:
        return scenario.nominal_model_file
    values = scenario.nominal().as_dict()
    text = yaml.safe_dump({'model': values}, sort_keys=True)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    path = Path(tempfile.gettempdir()) / 'ehs_models' / f'{digest}.yaml'
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        part = path.with_suffix(f'.{os.getpid()}.part')
        part.write_text(text, encoding='utf-8')
        os.replace(part, path)
    return str(path)


def _yaml_float(dumper: yaml.SafeDumper, value: float) -> yaml.Node:
    # rcl's parameter parser reads .inf / -.inf / .nan; keep full precision otherwise.
    if math.isinf(value):
        text = '.inf' if value > 0 else '-.inf'
    elif math.isnan(value):
        text = '.nan'
    else:
        text = repr(float(value))
        if 'e' in text and '.' not in text.split('e')[0]:
            mantissa, exponent = text.split('e')
            text = f'{mantissa}.0e{exponent}'
    return dumper.represent_scalar('tag:yaml.org,2002:float', text)


class _ParamsDumper(yaml.SafeDumper):
    pass


_ParamsDumper.add_representer(float, _yaml_float)


def write_params_file(
    params: dict[str, dict[str, Any]], path: str | Path, namespace: str = NAMESPACE
) -> Path:
    """Write ``{node: {param: value}}`` as a ROS 2 ``--params-file`` YAML."""
    doc = {
        f'{namespace}/{node}': {'ros__parameters': {k: _ros_value(v) for k, v in values.items()}}
        for node, values in params.items()
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, 'w', encoding='utf-8') as stream:
        yaml.dump(doc, stream, Dumper=_ParamsDumper, sort_keys=False, default_flow_style=False)
    return path
