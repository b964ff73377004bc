# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""``<node> --help``: the node's parameters, from its settings classes, with no DDS at all.

- each node's ``--help`` exits 0, prints every parameter row and writes nothing into the
  working directory (the recorder used to create a bag there); it runs with
  ``ROS_DOMAIN_ID=300``, which no DDS participant accepts, so creating one would fail;
- the rows are what the running node really declares: the same names, defaults and
  read-only flags as the node's own ROS parameters (a node built in a private domain; the
  live view with ``port := 0`` and ``nice := 0``, so that it takes a free port and leaves the
  test process's priority alone: those two are compared with the overrides).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from ehs_bringup.live_view_node import LiveViewNode
from ehs_bringup.recorder_node import RecorderNode
from ehs_controller.controller_node import ControllerNode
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
}
#: Parameters given to a node built in the test (name -> value), per node class.
OVERRIDES: dict[type, dict[str, object]] = {LiveViewNode: {'port': 0, 'nice': 0}}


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


@pytest.mark.ros
def test_help_rows_are_what_the_running_node_declares(ros_env, tmp_path, monkeypatch):
    import rclpy
    from rclpy.parameter import Parameter

    monkeypatch.chdir(tmp_path)  # the recorder creates its bag in ./bags
    rclpy.init(domain_id=ros_env.domain_id)
    try:
        for cls in NODES.values():
            given = OVERRIDES.get(cls, {})
            overrides = [Parameter(name, value=value) for name, value in given.items()]
            node = cls(parameter_overrides=overrides) if overrides else cls()
            try:
                declared = {
                    name: (p.value, node.describe_parameter(name).read_only)
                    for name, p in node._parameters.items()  # rclpy has no public listing
                    if name not in ('use_sim_time', 'start_type_description_service')
                }
                rows = {
                    r.name: (given.get(r.name, r.default), r.read_only)
                    for r in cls.parameter_help()
                }
            finally:
                safe = getattr(node, 'safe_state', None)
                if safe is not None:
                    safe()
                node.destroy_node()
            assert set(rows) == set(declared), f'{cls.__name__}: {set(rows) ^ set(declared)}'
            for name, (value, read_only) in declared.items():
                assert rows[name] == (value, read_only), f'{cls.__name__}.{name}'
    finally:
        rclpy.try_shutdown()
