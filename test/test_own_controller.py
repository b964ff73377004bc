# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""examples/own_controller.py, a controller of one's own in plain rclpy, drives the simulated
plant in real time through the actuator contract: the plant does not arm by itself
(``auto_arm:=false``), so the valve moves only once the example streams and arms it; the
proportional loop brings the joint to its target (an integrating plant: no steady error) and
the example disarms and exits 0."""

from __future__ import annotations

import re
import sys

import pytest
from actuator_harness import start_plant
from ros_harness import REPO_ROOT

pytestmark = pytest.mark.ros

EXAMPLE = REPO_ROOT / 'examples' / 'own_controller.py'
TARGET = 0.2  # [rad]


def test_the_example_arms_and_brings_the_joint_to_its_target(launch) -> None:
    plant = start_plant(launch, 'immediate', 'auto_arm:=false')
    plant.wait_for_line('realtime plant running', timeout=30.0)
    example = launch(
        [sys.executable, str(EXAMPLE), '--target', str(TARGET), '--duration', '3',
         '--ros-args', '-r', '__ns:=/ehs'],
        name='example',
    )  # fmt: skip
    assert example.wait(timeout=90.0) == 0, example.output
    assert 'valve/arm True: accepted' in example.output
    assert 'valve/arm False: accepted' in example.output
    theta = float(re.search(r'theta = (\S+) rad after (\d+) samples', example.output).group(1))
    assert abs(theta - TARGET) < 2e-3, example.output
    plant.wait_for_line('disarmed by valve/arm false', timeout=10.0)
    assert 'armed by itself' not in plant.output
    assert plant.stop() == 0, plant.output[-3000:]
