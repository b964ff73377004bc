# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The Fast DDS profile every process starts with: found, what it says, never forced."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from ehs_runtime.dds_profile import PROFILES_ENV, use_default_profile

_NS = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


def test_the_installed_profile_is_named_and_sets_a_100_ms_writer_heartbeat():
    env: dict[str, str] = {}
    path = Path(use_default_profile(env))
    assert env[PROFILES_ENV] == str(path)
    root = ET.parse(path).getroot()
    (writer,) = root.findall('p:data_writer', _NS)
    assert writer.get('is_default_profile') == 'true'
    period = writer.find('p:times/p:heartbeatPeriod', _NS)
    assert period is not None
    seconds = int(period.findtext('p:sec', namespaces=_NS)) + 1e-9 * int(
        period.findtext('p:nanosec', namespaces=_NS)
    )
    assert seconds == 0.1
    # nothing else: every QoS of the topics stays the ROS one
    assert [child.tag.split('}')[1] for child in writer] == ['times']
    assert [child.tag.split('}')[1] for child in writer.find('p:times', _NS)] == [
        'heartbeatPeriod'
    ]


def test_a_profile_the_user_named_is_kept():
    env = {PROFILES_ENV: '/etc/my_profiles.xml'}
    assert use_default_profile(env) == '/etc/my_profiles.xml'
    assert env == {PROFILES_ENV: '/etc/my_profiles.xml'}
