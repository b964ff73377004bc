# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The node-graph contract of SPEC §6 in one module: topic names, QoS, stamps, joint names.

Plant, valve driver, estimator, planner, controller and recorder all import from here, so a
driver that implements this contract can replace the simulated plant unchanged.
Topic names are relative: nodes run in the ``/ehs`` namespace and users may remap them.
"""

from __future__ import annotations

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
    'stamp_from_ns',
    'stamp_to_ns',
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

JOINT_NAME = 'hra_joint'
VALVE_NAME = 'servo_valve'
CHAMBER_A_FRAME = 'chamber_a'
CHAMBER_B_FRAME = 'chamber_b'
ESTIMATE_NAMES = ('x1', 'x3', 'x2_hat', 'd1_hat', 'x3_hat', 'd2_hat')
TRUTH_NAMES = ('x1', 'x2', 'x3', 'd1', 'd2')

#: Every loop topic: reliable, volatile, deep enough that a lagging reader loses nothing.
LOOP_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
)

#: The recorder's subscriptions: reliable and keep-all.
RECORDER_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_ALL,
    depth=1000,
)


def stamp_from_ns(t_ns: int) -> Time:
    """A ``builtin_interfaces/Time`` from integer nanoseconds."""
    sec, nanosec = divmod(t_ns, NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def stamp_to_ns(stamp: Time) -> int:
    """Integer nanoseconds of a ``builtin_interfaces/Time``."""
    return stamp.sec * NS_PER_S + stamp.nanosec
