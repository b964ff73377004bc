# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The node-graph contract of docs/spec.md §6 in one module: topic names, QoS, stamps, joint names.

Plant, valve driver, estimator, planner, controller and recorder all import from here, so a
driver that implements this contract can replace the simulated plant unchanged.
Topic names are relative: nodes run in the ``/ehs`` namespace and users may remap them.
"""

from __future__ import annotations

import math
from typing import Any

from builtin_interfaces.msg import Time
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ehs_plant.timebase import NS_PER_S

__all__ = [
    'CHAMBER_A_FRAME',
    'CHAMBER_B_FRAME',
    'ESTIMATE_NAMES',
    'JOINT_NAME',
    'LOOP_QOS',
    'NAMESPACE',
    'RECORDER_QOS',
    'SERVICE_SIM_START',
    'TOPIC_CLOCK',
    'TOPIC_DIAGNOSTICS',
    'TOPIC_ENCODER',
    'TOPIC_ESTIMATE',
    'TOPIC_PRESSURE_A',
    'TOPIC_PRESSURE_B',
    'TOPIC_REFERENCE_PLANNED',
    'TOPIC_REFERENCE_RAW',
    'TOPIC_SETPOINT',
    'TOPIC_SIM_TRUTH',
    'TOPIC_VALVE_APPLIED',
    'TOPIC_VALVE_COMMAND',
    'TRUTH_NAMES',
    'VALVE_NAME',
    'set_stamp',
    'stamp_from_ns',
    'stamp_to_ns',
    'valve_effort',
]

NAMESPACE = '/ehs'

TOPIC_ENCODER = 'encoder'
TOPIC_PRESSURE_A = 'pressure/a'
TOPIC_PRESSURE_B = 'pressure/b'
TOPIC_VALVE_COMMAND = 'valve/command'
TOPIC_VALVE_APPLIED = 'valve/applied'
TOPIC_REFERENCE_RAW = 'reference/raw'
TOPIC_REFERENCE_PLANNED = 'reference/planned'
TOPIC_SETPOINT = 'setpoint'
TOPIC_ESTIMATE = 'estimate'
TOPIC_SIM_TRUTH = 'sim/truth'
TOPIC_CLOCK = '/clock'
TOPIC_DIAGNOSTICS = '/diagnostics'

#: std_srvs/srv/Trigger of the lockstep plant: publish sample 0 (the launcher calls it once
#: every subscription of the graph is matched).
SERVICE_SIM_START = 'sim/start'

JOINT_NAME = 'hra_joint'
VALVE_NAME = 'servo_valve'
CHAMBER_A_FRAME = 'chamber_a'
CHAMBER_B_FRAME = 'chamber_b'
ESTIMATE_NAMES = ('x1', 'x3', 'x2_hat', 'd1_hat', 'x3_hat', 'd2_hat')
TRUTH_NAMES = ('x1', 'x2', 'x3', 'd1', 'd2')

#: Every loop topic: reliable, volatile, deep enough that a lagging reader loses nothing
#: (docs/spec.md §6 asks depth ≥ 1000; 10 000 samples = 10 s at 1 kHz: a recorder frozen for 1 s
#: under load lost ~420 samples per topic at depth 1000).
LOOP_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
    depth=10000,
)

#: The recorder's subscriptions: reliable and keep-all.
RECORDER_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_ALL,
    depth=10000,
)


def stamp_from_ns(t_ns: int) -> Time:
    """A ``builtin_interfaces/Time`` from integer nanoseconds."""
    sec, nanosec = divmod(t_ns, NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def stamp_to_ns(stamp: Time) -> int:
    """Integer nanoseconds of a ``builtin_interfaces/Time``."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def set_stamp(header: Any, t_ns: int) -> None:
    """Set ``header.stamp`` in place to ``t_ns`` integer nanoseconds (no float on the way)."""
    sec, nanosec = divmod(t_ns, NS_PER_S)
    header.stamp.sec = sec
    header.stamp.nanosec = nanosec


def valve_effort(msg: Any) -> float:
    """The valve voltage of a ``valve/command`` JointState; NaN when it holds none.

    The effort labelled ``servo_valve`` when names are given, else ``effort[0]``. A NaN
    return is rejected by the plant/driver like a NaN command (0 V applied, counted).
    """
    effort = msg.effort
    names = msg.name
    if names:
        try:
            index = list(names).index(VALVE_NAME)
        except ValueError:
            return math.nan
        return float(effort[index]) if index < len(effort) else math.nan
    return float(effort[0]) if len(effort) else math.nan
