# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The node-graph contract of docs/spec.md §6 in one module: topic names, QoS, stamps, joint names.

Plant, valve driver, estimator, planner, controller, recorder and the bag tools all import
from here, so a driver that implements this contract can replace the simulated plant unchanged.
Topic names are relative: nodes run in the ``/ehs`` namespace and users may remap them.

Importing this module needs no ROS: the QoS are given by policy name (:class:`QosPolicy`, the
names rmw, rclpy and rosbag2 share), and the rclpy profiles :data:`LOOP_QOS`,
:data:`RECORDER_QOS` and :data:`DIAGNOSTICS_QOS` are built from them on first use, so the
ROS-free bag and analysis tools read the same table as the nodes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, NamedTuple

from ehs_runtime.timebase import NS_PER_S

if TYPE_CHECKING:
    from builtin_interfaces.msg import Time
    from rclpy.qos import QoSProfile

    LOOP_QOS: QoSProfile
    COMMAND_QOS: QoSProfile
    RECORDER_QOS: QoSProfile
    RECORD_FEED_QOS: QoSProfile
    DIAGNOSTICS_QOS: QoSProfile

__all__ = [
    'APPLIED_DETAIL_NAMES',
    'CHAMBER_A_FRAME',
    'CHAMBER_B_FRAME',
    'COMMAND_QOS',
    'COMMAND_QOS_POLICY',
    'DIAGNOSTICS_MONITOR_QOS_POLICY',
    'DIAGNOSTICS_QOS',
    'DIAGNOSTICS_QOS_POLICY',
    'ESTIMATE_NAMES',
    'JOINT_NAME',
    'JOINT_STATES_QOS_POLICY',
    'LIVE_VIEW_QOS_POLICY',
    'LOOP_PUBLISHER',
    'LOOP_QOS',
    'LOOP_QOS_POLICY',
    'NAMESPACE',
    'NEWEST_SAMPLE_QOS_POLICY',
    'PIPELINE_TOPICS',
    'RECORDER_QOS',
    'RECORDER_QOS_POLICY',
    'RECORD_FEED_QOS',
    'RECORD_FEED_QOS_POLICY',
    'SERVICE_SIM_START',
    'SERVICE_VALVE_ARM',
    'TOPIC_CLOCK',
    'TOPIC_DIAGNOSTICS',
    'TOPIC_ENCODER',
    'TOPIC_ESTIMATE',
    'TOPIC_JOINT_STATES',
    'TOPIC_PRESSURE_A',
    'TOPIC_PRESSURE_B',
    'TOPIC_RECORD_FEED',
    'TOPIC_REFERENCE_PLANNED',
    'TOPIC_REFERENCE_RAW',
    'TOPIC_SETPOINT',
    'TOPIC_SIM_TRUTH',
    'TOPIC_TRAJECTORY',
    'TOPIC_TRAJECTORY_STATE',
    'TOPIC_TYPES',
    'TOPIC_VALVE_APPLIED',
    'TOPIC_VALVE_COMMAND',
    'TRAJECTORY_STATE_NAMES',
    'TRUTH_NAMES',
    'USER_TOPICS',
    'VALVE_NAME',
    'QosPolicy',
    'qos_profile',
    'resolve',
    'set_stamp',
    'stamp_from_ns',
    'stamp_to_ns',
    'subscribe_valve_command',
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
#: std_msgs/UInt8MultiArray: the loop messages of a composed process in batches, for the
#: recorder (:mod:`~ehs_runtime.record_feed`; not a topic of the recorded bag).
TOPIC_RECORD_FEED = 'record_feed'
#: sensor_msgs/JointState in the standard units (docs/topic_contract.md, *Standard
#: interfaces*): for visualisation tools and ros2_control users, beside the loop contract;
#: derived from the loop topics, so not recorded.
TOPIC_JOINT_STATES = 'joint_states'
#: trajectory_msgs/JointTrajectory to the planner (docs/topic_contract.md, *Trajectories in*).
TOPIC_TRAJECTORY = 'joint_trajectory'
#: sensor_msgs/JointState of a trajectory's execution, per sample while one is the reference:
#: TRAJECTORY_STATE_NAMES in ``position`` (the share of its time passed, its position [rad],
#: the measured position minus it [rad]).
TOPIC_TRAJECTORY_STATE = 'joint_trajectory/state'
TRAJECTORY_STATE_NAMES = ('progress', 'reference', 'error')

#: std_srvs/srv/Trigger of the lockstep plant: publish sample 0 (the launcher calls it once
#: every subscription of the graph is matched).
SERVICE_SIM_START = 'sim/start'

#: std_srvs/srv/SetBool of a hardware actuator (valve_driver_node): true arms the valve if
#: every condition of docs/hardware.md §5 row 3 holds (else refused with the reason), false
#: disarms it.
SERVICE_VALVE_ARM = 'valve/arm'

JOINT_NAME = 'hra_joint'
VALVE_NAME = 'servo_valve'
CHAMBER_A_FRAME = 'chamber_a'
CHAMBER_B_FRAME = 'chamber_b'
ESTIMATE_NAMES = ('x1', 'x3', 'x2_hat', 'd1_hat', 'x3_hat', 'd2_hat')
TRUTH_NAMES = ('x1', 'x2', 'x3', 'd1', 'd2')
#: ``valve/applied`` of an actuator whose valve may switch inside a period (a DAC written on
#: arrival): ``effort`` = the mean input over the period (what an estimator integrates; the
#: simulated lockstep plant publishes only this first entry), the value before and after the
#: switch [V], the switch's offset after the stamp [s] (NaN: no switch inside the period) and
#: the stamp [ns, as a double] of the command the value after came from (NaN: the actuator's
#: own safe value).
APPLIED_DETAIL_NAMES = (
    VALVE_NAME,
    f'{VALVE_NAME}/before',
    f'{VALVE_NAME}/after',
    f'{VALVE_NAME}/switch_offset',
    f'{VALVE_NAME}/command_stamp',
)

#: The loop topics in the order one sample flows through them (sensors, the estimate, the
#: references, the command): the composed container drains its subscriptions in this order,
#: so one drain pass carries a whole sample from the actuator's sensors to its command.
PIPELINE_TOPICS = (
    TOPIC_VALVE_APPLIED,
    TOPIC_ENCODER,
    TOPIC_PRESSURE_A,
    TOPIC_PRESSURE_B,
    TOPIC_CLOCK,
    TOPIC_ESTIMATE,
    TOPIC_SETPOINT,
    TOPIC_REFERENCE_RAW,
    TOPIC_REFERENCE_PLANNED,
    TOPIC_VALVE_COMMAND,
)

#: The loop role that publishes each loop topic (``actuator``: the plant or the valve driver).
LOOP_PUBLISHER: Mapping[str, str] = MappingProxyType(
    {
        TOPIC_VALVE_APPLIED: 'actuator',
        TOPIC_ENCODER: 'actuator',
        TOPIC_PRESSURE_A: 'actuator',
        TOPIC_PRESSURE_B: 'actuator',
        TOPIC_CLOCK: 'actuator',
        TOPIC_ESTIMATE: 'estimator',
        TOPIC_REFERENCE_RAW: 'planner',
        TOPIC_REFERENCE_PLANNED: 'planner',
        TOPIC_VALVE_COMMAND: 'controller',
        TOPIC_SIM_TRUTH: 'actuator',  # the simulated plant's
    }
)

#: Every topic of docs/spec.md §6 and its message type, in the order the recorder lists them.
TOPIC_TYPES: Mapping[str, str] = MappingProxyType(
    {
        TOPIC_ENCODER: 'sensor_msgs/msg/JointState',
        TOPIC_PRESSURE_A: 'sensor_msgs/msg/FluidPressure',
        TOPIC_PRESSURE_B: 'sensor_msgs/msg/FluidPressure',
        TOPIC_VALVE_COMMAND: 'sensor_msgs/msg/JointState',
        TOPIC_VALVE_APPLIED: 'sensor_msgs/msg/JointState',
        TOPIC_REFERENCE_RAW: 'trajectory_msgs/msg/JointTrajectory',
        TOPIC_REFERENCE_PLANNED: 'trajectory_msgs/msg/JointTrajectory',
        TOPIC_SETPOINT: 'std_msgs/msg/Float64',
        TOPIC_ESTIMATE: 'sensor_msgs/msg/JointState',
        TOPIC_SIM_TRUTH: 'sensor_msgs/msg/JointState',
        TOPIC_CLOCK: 'rosgraph_msgs/msg/Clock',
        TOPIC_DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
        TOPIC_TRAJECTORY: 'trajectory_msgs/msg/JointTrajectory',
        TOPIC_TRAJECTORY_STATE: 'sensor_msgs/msg/JointState',
    }
)
#: The topics a run has only when a user sends something (a setpoint, a trajectory): a bag
#: has them when they were used, as ``ros2 bag record`` would.
USER_TOPICS = (TOPIC_SETPOINT, TOPIC_TRAJECTORY, TOPIC_TRAJECTORY_STATE)


class QosPolicy(NamedTuple):
    """A QoS of the contract by rmw policy name (infinite deadline, lifespan and lease)."""

    history: str
    """``'keep_last'`` or ``'keep_all'``."""
    depth: int
    reliability: str = 'reliable'
    durability: str = 'volatile'


#: Every loop topic: reliable, volatile, deep enough that a lagging reader loses nothing
#: (docs/spec.md §6 asks depth ≥ 1000; 10 000 samples = 10 s at 1 kHz, so a reader frozen
#: for a while under load catches up; docs/performance.md).
LOOP_QOS_POLICY = QosPolicy('keep_last', 10000)
#: An actuator's ``valve/command`` subscription: reliable, only the newest few samples, so a
#: backlog can never replay old commands onto the valve (the recorder keeps its keep-all).
COMMAND_QOS_POLICY = QosPolicy('keep_last', 4)
#: The recorder's subscriptions: reliable and keep-all.
RECORDER_QOS_POLICY = QosPolicy('keep_all', 10000)
#: ``record_feed``: reliable, 1000 batches (10 s at 10 ms a batch, as the loop topics).
RECORD_FEED_QOS_POLICY = QosPolicy('keep_last', 1000)
#: ``joint_states``: rclpy's default profile, what robot_state_publisher and other tools
#: subscribe with (reliable, volatile, keep-last 10).
JOINT_STATES_QOS_POLICY = QosPolicy('keep_last', 10)
#: ``/diagnostics``: rclpy's default profile of depth 10 (reliable, volatile, keep-last).
DIAGNOSTICS_QOS_POLICY = QosPolicy('keep_last', 10)
#: The launcher's ``/diagnostics`` reader: reliable, depth 100, so the statuses of every node
#: published between two of its wake-ups are all kept.
DIAGNOSTICS_MONITOR_QOS_POLICY = QosPolicy('keep_last', 100)
#: A reader that wants only the newest sample (the launcher's encoder reader in a real-time
#: run with a recorder: progress and the engagement stamp): best-effort, depth 1, so a busy
#: reader never holds the publisher back nor sees a stale sample.
NEWEST_SAMPLE_QOS_POLICY = QosPolicy('keep_last', 1, 'best_effort')
#: The live view's DDS readers: best-effort (a reader never holds a publisher back), volatile,
#: the newest sample only; its ``depth`` parameter replaces the depth for ``/diagnostics``,
#: ``setpoint`` and every topic with ``max_rate`` 0 (``QosPolicy._replace(depth=...)``).
LIVE_VIEW_QOS_POLICY = QosPolicy('keep_last', 1, 'best_effort')

_PROFILES = {
    'LOOP_QOS': LOOP_QOS_POLICY,
    'COMMAND_QOS': COMMAND_QOS_POLICY,
    'RECORDER_QOS': RECORDER_QOS_POLICY,
    'RECORD_FEED_QOS': RECORD_FEED_QOS_POLICY,
    'DIAGNOSTICS_QOS': DIAGNOSTICS_QOS_POLICY,
}


def qos_profile(policy: QosPolicy) -> QoSProfile:
    """The rclpy ``QoSProfile`` of ``policy``."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy[policy.history.upper()],
        depth=policy.depth,
        reliability=ReliabilityPolicy[policy.reliability.upper()],
        durability=DurabilityPolicy[policy.durability.upper()],
    )


def __getattr__(name: str) -> Any:
    """``LOOP_QOS``, ``RECORDER_QOS``, ``DIAGNOSTICS_QOS``: built (with rclpy) on first use."""
    policy = _PROFILES.get(name)
    if policy is None:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    profile = qos_profile(policy)
    globals()[name] = profile
    return profile


def resolve(topic: str, namespace: str = NAMESPACE) -> str:
    """The absolute name of ``topic`` (relative names go under ``namespace``)."""
    if topic.startswith('/'):
        return topic
    return f'{namespace.rstrip("/")}/{topic}'


def stamp_from_ns(t_ns: int) -> Time:
    """A ``builtin_interfaces/Time`` from integer nanoseconds."""
    from builtin_interfaces.msg import Time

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


def subscribe_valve_command(node: Any, callback: Any) -> Any:
    """An actuator's raw ``valve/command`` subscription with :data:`COMMAND_QOS` (only the
    newest few commands are kept: a backlog never replays onto the valve)."""
    from sensor_msgs.msg import JointState

    return node.create_subscription(
        JointState, TOPIC_VALVE_COMMAND, callback, qos_profile(COMMAND_QOS_POLICY), raw=True
    )
