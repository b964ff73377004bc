# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The one-joint URDF (ehs_hardware/urdf/hra.urdf) is the contract's joint with the rig's
limits: the joint name of joint_states, a revolute joint between two links that exist, and
limits equal to the valve driver's default travel and overspeed limits and to the nominal
model's largest hydraulic torque Dm·Ps; setup.py installs it."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

from ehs_hardware.safety import SafetyLimits
from ehs_runtime import contract
from ehs_runtime.config import load_model

PACKAGE = Path(__file__).resolve().parents[1]
URDF = PACKAGE / 'urdf' / 'hra.urdf'


def test_the_joint_is_the_contracts_with_the_rigs_limits() -> None:
    robot = ET.parse(URDF).getroot()
    links = {link.get('name') for link in robot.iter('link')}
    (joint,) = robot.iter('joint')
    assert joint.get('name') == contract.JOINT_NAME
    assert joint.get('type') == 'revolute'
    assert {joint.find('parent').get('link'), joint.find('child').get('link')} <= links
    axis = [float(v) for v in joint.find('axis').get('xyz').split()]
    assert math.isclose(math.hypot(*axis), 1.0)
    limit = joint.find('limit')
    defaults = SafetyLimits()
    model = load_model()
    assert float(limit.get('lower')) == defaults.theta_min
    assert float(limit.get('upper')) == defaults.theta_max
    assert float(limit.get('velocity')) == defaults.velocity_max
    assert math.isclose(float(limit.get('effort')), model.Dm * model.Ps, rel_tol=1e-12)


def test_setup_installs_it() -> None:
    assert "glob('urdf/*.urdf')" in (PACKAGE / 'setup.py').read_text()
