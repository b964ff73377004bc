# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Every declared parameter, given a wrong type or a value out of range, is refused by name.

The cases are generated from the field specs (:func:`ehs_runtime.params.field_specs`) of every
settings class a node declares, so a new parameter is covered the day it is added:

- in process, for every field: a value of a wrong type, and for every finite end of a range
  the value just outside it (the end itself when open), NaN and ±inf where the range does not
  admit them, an unknown choice: ``with_values`` raises a ``FieldError`` naming the field;
- the ROS descriptor built from the same spec never admits less than the Python check:
  every value the check accepts at and around each end is inside the descriptor's range (an
  open end is declared as the closed ROS bound and refused by the check, docs/architecture.md);
- real nodes for a sample: the process exits 2 with one line naming the parameter.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from ros_harness import node_command

from ehs_bringup.live_view_settings import LiveViewSettings
from ehs_bringup.recorder_settings import RecorderSettings
from ehs_controller.controller_node import ControllerNodeSettings
from ehs_controller.params import ControllerParams, load_controller_params
from ehs_hardware.safety import SafetyLimits
from ehs_hardware.valve_driver_node import ValveDriverSettings
from ehs_observers.estimator_node import EstimatorNodeSettings
from ehs_observers.params import ObserverParams, load_observer_params
from ehs_planner.config import load_planner_params
from ehs_planner.planner import PlannerParams
from ehs_planner.planner_node import PlannerNodeSettings
from ehs_plant.defaults import load_plant_defaults
from ehs_plant.emulator.faults import FaultPlan
from ehs_plant.plant_node import PlantNodeSettings
from ehs_plant.simulator import Disturbance, PlantConfig, ValveTruth
from ehs_runtime.config import load_model
from ehs_runtime.engagement import EngagementSettings
from ehs_runtime.model import ModelParams
from ehs_runtime.params import FieldError, Params, Spec, field_specs
from ehs_runtime.ros_params import descriptor_for
from ehs_workbench.latency import LatencyParams

_PLANT = load_plant_defaults()

#: Every settings class a node declares, built from the defaults the node uses.
INSTANCES: dict[type[Params], Params] = {
    ModelParams: load_model(),
    PlantNodeSettings: PlantNodeSettings.from_mapping(_PLANT['node']),
    PlantConfig: PlantConfig.from_mapping(_PLANT['plant']),
    Disturbance: Disturbance.from_mapping(_PLANT['disturbance']),
    ValveTruth: ValveTruth(),
    EstimatorNodeSettings: EstimatorNodeSettings(),
    ObserverParams: load_observer_params(),
    PlannerNodeSettings: PlannerNodeSettings(),
    PlannerParams: load_planner_params(model=load_model()),
    ControllerNodeSettings: ControllerNodeSettings(),
    ControllerParams: load_controller_params('proposed'),
    RecorderSettings: RecorderSettings(),
    EngagementSettings: EngagementSettings(),
    LatencyParams: LatencyParams(),
    SafetyLimits: SafetyLimits(),
    FaultPlan: FaultPlan(),
    LiveViewSettings: LiveViewSettings(),
    ValveDriverSettings: ValveDriverSettings(valve_limit=1.0),  # no default with hardware
}

_WRONG_TYPES: dict[type, tuple[Any, ...]] = {
    float: ('1.0e5', True, None, [1.0]),
    int: (1.5, True, '3', None),
    bool: (1, 'true', None),
    str: (1.0, True, None),
}


def _outside(kind: type, spec: Spec) -> list[Any]:
    """The values just outside the range (and the non-finite ones it does not admit)."""
    if kind is str:
        return ['no-such-choice'] if spec.choices else []
    if kind not in (int, float):
        return []
    out: list[Any] = []
    if math.isfinite(spec.low):
        low = spec.low if spec.low_open else math.nextafter(spec.low, -math.inf)
        out.append(int(spec.low) - (0 if spec.low_open else 1) if kind is int else low)
    if math.isfinite(spec.high):
        high = spec.high if spec.high_open else math.nextafter(spec.high, math.inf)
        out.append(int(spec.high) + (0 if spec.high_open else 1) if kind is int else high)
    if kind is float:
        out.append(math.nan)
        if not spec.contains(math.inf):
            out.append(math.inf)
        if not spec.contains(-math.inf):
            out.append(-math.inf)
    return out


def _cases(values: Any) -> list[Any]:
    cases = []
    for cls in INSTANCES:
        for name, kind, spec in field_specs(cls):
            for bad in values(kind, spec):
                cases.append(pytest.param(cls, name, bad, id=f'{cls.__name__}.{name}={bad!r}'))
    return cases


def test_every_settings_class_of_the_packages_is_covered():
    def subclasses(cls: type) -> set[type]:
        return {c for s in cls.__subclasses__() for c in (s, *subclasses(s))}

    ours = {
        c
        for c in subclasses(Params)
        if c.__module__.startswith('ehs_') and '.test.' not in c.__module__
    }
    assert ours - set(INSTANCES) == set(), 'add the new settings class to INSTANCES'


@pytest.mark.parametrize(('cls', 'name', 'bad'), _cases(lambda kind, _spec: _WRONG_TYPES[kind]))
def test_every_field_refuses_a_wrong_type(cls: type[Params], name: str, bad: Any):
    with pytest.raises(FieldError) as caught:
        INSTANCES[cls].with_values({name: bad})
    assert caught.value.name == name
    assert str(caught.value).startswith(f'{name} must be')


@pytest.mark.parametrize(('cls', 'name', 'bad'), _cases(_outside))
def test_every_bounded_field_refuses_just_outside(cls: type[Params], name: str, bad: Any):
    with pytest.raises(FieldError) as caught:
        INSTANCES[cls].with_values({name: bad})
    assert caught.value.name == name
    assert str(caught.value).startswith(f'{name} must be')


@pytest.mark.parametrize(
    ('cls', 'name'),
    [
        pytest.param(cls, name, id=f'{cls.__name__}.{name}')
        for cls in INSTANCES
        for name, kind, spec in field_specs(cls)
        if kind in (int, float) and spec.bounded
    ],
)
def test_the_ros_descriptor_admits_every_value_the_check_admits(cls: type[Params], name: str):
    kind, spec = next((k, s) for n, k, s in field_specs(cls) if n == name)
    descriptor = descriptor_for(spec, kind)
    ranges = descriptor.integer_range if kind is int else descriptor.floating_point_range
    assert len(ranges) == 1, f'{name}: a bounded field has a ROS range'
    low, high = ranges[0].from_value, ranges[0].to_value
    probes: list[float] = []
    for end in (spec.low, spec.high):
        if math.isfinite(end):
            probes += [end, math.nextafter(end, -math.inf), math.nextafter(end, math.inf)]
            if kind is int:
                probes += [end - 1, end + 1]
    for value in probes:
        value = int(value) if kind is int else value
        if spec.contains(value):
            assert low <= value <= high, f'{name}={value!r}: the check admits it, ROS does not'
    if kind is float:
        assert (low, high) == (spec.low, spec.high), 'the float range is the spec range'


# A sample of real nodes: a wrong type, a value out of range, NaN, each named in one line.
REAL_CASES = [
    ('ehs_plant.plant_node', 'plant', 'period', '2.0'),
    ('ehs_observers.estimator_node', 'estimator', 'omega1', 'fast'),
    ('ehs_planner.planner_node', 'planner', 'v_max', '.nan'),
    ('ehs_controller.controller_node', 'controller', 'k1', '-5.0'),
    ('ehs_controller.controller_node', 'controller', 'restart_threshold', '2'),
]


@pytest.mark.ros
def test_real_nodes_refuse_a_bad_parameter_with_exit_2_and_one_line(launch):
    procs = [
        (launch(node_command(module, '-p', f'{param}:={value}'), label), label, param)
        for module, label, param, value in REAL_CASES
    ]
    for proc, label, param in procs:
        assert proc.wait(timeout=60.0) == 2, proc.output
        lines = [line for line in proc.output.splitlines() if line.strip()]
        assert len(lines) == 1, proc.output
        assert lines[0].startswith(f"{label}: parameter '{param}'"), proc.output


@pytest.mark.ros
@pytest.mark.parametrize(
    'content',
    [
        pytest.param(b'/ehs/controller:\n  ros__parameters: [k1\n', id='malformed'),
        pytest.param(bytes(range(256)) * 4, id='binary'),
    ],
)
def test_a_malformed_or_binary_params_file_is_exit_2_naming_the_file(launch, tmp_path, content):
    """rcl parses ``--params-file`` itself (one ``[ERROR]`` line of its own); the node then
    says in one line that the file could not be parsed, and starts nothing."""
    path = tmp_path / 'params.yaml'
    path.write_bytes(content)
    proc = launch(
        node_command('ehs_controller.controller_node', '--params-file', str(path)), 'controller'
    )
    assert proc.wait(timeout=60.0) == 2, proc.output
    ours = [line for line in proc.output.splitlines() if line.startswith('controller:')]
    assert len(ours) == 1, proc.output
    assert 'invalid command-line arguments' in ours[0]
    assert "Couldn't parse params file" in ours[0]
    assert str(path) in ours[0]
    others = [line for line in proc.output.splitlines() if line.strip() and line not in ours]
    assert all('[rcl]' in line for line in others), proc.output


@pytest.mark.ros
def test_the_planner_refuses_an_excitation_beyond_its_bounds_with_exit_2_and_one_line(launch):
    """A chirp to 10 Hz at 0.2 rad needs 790 rad/s² against the planner's 40 (docs/spec.md
    §3.5): refused at start, naming the amplitude scale that fits."""
    fast = '"{type: chirp, amplitude: 0.2, f_start: 0.5, f_end: 10.0, duration: 10.0}"'
    proc = launch(node_command('ehs_planner.planner_node', '-p', f'reference:={fast}'), 'planner')
    assert proc.wait(timeout=60.0) == 2, proc.output
    lines = [line for line in proc.output.splitlines() if line.strip()]
    assert len(lines) == 1, proc.output
    assert lines[0].startswith('planner: chirp: peak velocity'), proc.output
    assert 'scale its amplitude by 0.0' in lines[0], proc.output
