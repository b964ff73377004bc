# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""``<node> --help``: the node's parameters, from its declarations, with no DDS at all.

- each node's ``--help`` exits 0, prints every parameter row and writes nothing into the
  working directory (the recorder used to create a bag there); it runs with
  ``ROS_DOMAIN_ID=300``, which no DDS participant accepts, so creating one would fail;
- the rows are what the running node really declares: the same names, defaults and
  read-only flags as the node's own ROS parameters (a node built in a private domain, with
  the overrides of :data:`OVERRIDES` from a parameters file: the live view with
  ``port := 0`` and ``nice := 0``, so that it takes a free port and leaves the test
  process's priority alone; the valve driver with a finite ``valve_limit`` and a board
  address nothing answers at; those are compared with the overrides), and the types and
  descriptions as well: every node's ``--help`` comes from its
  :class:`~ehs_runtime.node_parameters.NodeParameters` (``PARAMETERS``), so a declaration
  added to ``__init__`` and not to ``PARAMETERS`` fails here.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from ehs_bringup.live_view_node import LiveViewNode
from ehs_bringup.recorder_node import RecorderNode
from ehs_controller.controller_node import ControllerNode
from ehs_hardware.valve_driver_node import ValveDriverNode
from ehs_observers.estimator_node import EstimatorNode
from ehs_planner.planner_node import PlannerNode
from ehs_plant.plant_node import PlantNode

NODES = {
    'ehs_plant.plant_node': PlantNode,
    'ehs_observers.estimator_node': EstimatorNode,
    'ehs_planner.planner_node': PlannerNode,
    'ehs_controller.controller_node': ControllerNode,
    'ehs_bringup.recorder_node': RecorderNode,
    'ehs_bringup.live_view_node': LiveViewNode,
    'ehs_hardware.valve_driver_node': ValveDriverNode,
}
#: Parameters given to a node built in the test (name -> value), per node name.
OVERRIDES: dict[str, dict[str, object]] = {
    'live_view': {'port': 0, 'nice': 0},
    'valve_driver': {'valve_limit': 1.0, 'board': 'udp://127.0.0.1:9', 'insecure': True},
}


@pytest.mark.parametrize('module', sorted(NODES))
def test_help_lists_every_parameter_without_dds_or_files(ros_env, tmp_path: Path, module: str):
    env = dict(ros_env.env, ROS_DOMAIN_ID='300')  # out of range: a participant would fail
    cwd = tmp_path / 'cwd'
    cwd.mkdir()
    done = subprocess.run(
        [sys.executable, '-m', module, '--help'],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    assert list(cwd.iterdir()) == [], 'nothing is written into the working directory'
    lines = done.stdout.splitlines()
    for row in NODES[module].parameter_help():
        line = next((x for x in lines if x.split()[:2] == [row.name, row.type]), None)
        assert line is not None, f'{row.name} missing from --help:\n{done.stdout}'
        assert ('read-only' if row.read_only else 'runtime') in line
        assert repr(row.default) in line


@pytest.mark.parametrize('module', sorted(NODES))
def test_help_is_the_help_of_the_node_parameters(module: str):
    cls = NODES[module]
    assert cls.parameter_help() == cls.PARAMETERS.help()


def _declared(node) -> dict[str, tuple[object, bool, str, str]]:
    """``name -> (value, read_only, type, description)`` of every parameter ``node``
    declared (not rclpy's own)."""
    from rclpy.parameter import Parameter

    out = {}
    for name, parameter in node._parameters.items():  # rclpy has no public listing
        if name in ('use_sim_time', 'start_type_description_service'):
            continue
        descriptor = node.describe_parameter(name)
        kind = Parameter.Type(descriptor.type).name.lower()
        out[name] = (parameter.value, descriptor.read_only, kind, descriptor.description)
    return out


def _params_file(path: Path) -> Path:
    lines = []
    for node, values in OVERRIDES.items():
        lines.append(f'{node}:\n  ros__parameters:')
        lines += [f'    {name}: {value!r}' for name, value in values.items()]
    path.write_text('\n'.join(lines) + '\n')
    return path


@pytest.mark.ros
@pytest.mark.parametrize('module', sorted(NODES))
def test_help_rows_are_what_the_running_node_declares(ros_env, tmp_path, monkeypatch, module):
    import rclpy

    cls = NODES[module]
    monkeypatch.chdir(tmp_path)  # the recorder creates its bag in ./bags
    params = _params_file(tmp_path / 'overrides.yaml')
    args = ['test', '--ros-args', '--params-file', str(params)]
    rclpy.init(args=args, domain_id=ros_env.domain_id)
    try:
        node = cls()
        try:
            given = OVERRIDES.get(node.get_name(), {})
            declared = _declared(node)
        finally:
            safe = getattr(node, 'safe_state', None)
            if safe is not None:
                safe()
            node.destroy_node()
    finally:
        rclpy.try_shutdown()
    rows = {r.name: r for r in cls.parameter_help()}
    assert set(rows) == set(declared), f'{cls.__name__}: {set(rows) ^ set(declared)}'
    for name, (value, read_only, kind, description) in declared.items():
        row = rows[name]
        assert (given.get(name, row.default), row.read_only) == (value, read_only), name
        assert row.type == kind, name
        assert row.description in ' '.join(description.split()), name
