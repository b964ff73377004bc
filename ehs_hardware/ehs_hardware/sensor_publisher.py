# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""What an actuator publishes on the sample grid (docs/topic_contract.md): ``encoder``,
``pressure/a``, ``pressure/b`` of each sample and ``valve/applied`` of each period, as the
backend reported it, written as serialized CDR (:mod:`ehs_runtime.wire`)."""

from __future__ import annotations

import collections
import math

from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState

from ehs_hardware.backend import SensorReading
from ehs_hardware.command_judge import REMEMBERED_SAMPLES
from ehs_hardware.safety import period_mean
from ehs_runtime import contract, wire
from ehs_runtime.intra_process import raw_publication
from ehs_runtime.timebase import NS_PER_S

__all__ = ['SensorPublisher']

_NAN = math.nan


class SensorPublisher:
    """The contract's sensor topics and ``valve/applied`` on ``node``.

    Parameters
    ----------
    node : the host node.
    period_ns : the sample period T [ns].
    pressure_variance : the ``FluidPressure.variance`` published [Pa²] (0 = unknown).
    """

    def __init__(self, node: Node, period_ns: int, pressure_variance: float) -> None:
        self._T = period_ns
        qos = contract.LOOP_QOS
        pub = node.create_publisher
        self._pub_applied = pub(JointState, contract.TOPIC_VALVE_APPLIED, qos)
        self._pub_encoder = pub(JointState, contract.TOPIC_ENCODER, qos)
        self._pub_pa = pub(FluidPressure, contract.TOPIC_PRESSURE_A, qos)
        self._pub_pb = pub(FluidPressure, contract.TOPIC_PRESSURE_B, qos)
        self._applied = wire.JointStateEncoder(contract.APPLIED_DETAIL_NAMES, 'effort')
        self._encoder = wire.JointStateEncoder([contract.JOINT_NAME], 'position')
        variance = pressure_variance
        self._pa = wire.FluidPressureEncoder(contract.CHAMBER_A_FRAME, variance)
        self._pb = wire.FluidPressureEncoder(contract.CHAMBER_B_FRAME, variance)
        self._send_applied = raw_publication(node, self._pub_applied)
        self._send_encoder = raw_publication(node, self._pub_encoder)
        self._send_pa = raw_publication(node, self._pub_pa)
        self._send_pb = raw_publication(node, self._pub_pb)
        self._sent_stamps: collections.OrderedDict[int, int] = collections.OrderedDict()

    def sensors(self, stamp: int, r: SensorReading) -> None:
        """``encoder``, ``pressure/a``, ``pressure/b`` of sample ``r`` at ``stamp``."""
        self._send_encoder.message(self._encoder, stamp, r.theta)
        self._send_pa.message(self._pa, stamp, r.p_a)
        self._send_pb.message(self._pb, stamp, r.p_b)

    def command_sent(self, seq: int, stamp: int) -> None:
        """The backend sent command ``seq`` for the valve/command stamped ``stamp``: the
        origin ``valve/applied`` reports for the periods its value holds."""
        sent = self._sent_stamps
        sent[seq] = stamp
        while len(sent) > REMEMBERED_SAMPLES:
            sent.popitem(last=False)

    def applied(self, prev: SensorReading, prev_stamp: int, r: SensorReading, stamp: int) -> None:
        """``valve/applied`` of each period in [prev, r] (one, or more when samples were
        skipped): what the backend reported, with a switch inside a period where it lies."""
        before, after = prev.applied.u, r.applied.u
        switch, span = r.applied.switch_time_ns, r.time_ns - prev.time_ns
        if span > 0 and prev.time_ns < switch < r.time_ns:
            at = prev_stamp + (switch - prev.time_ns) * (stamp - prev_stamp) // span
        elif switch <= prev.time_ns:
            at = prev_stamp  # switched before the span: constant at the value after
        else:
            at = stamp  # switches at r's own instant (next_tick): constant before it
        sent = self._sent_stamps
        seq_after, seq_before = r.applied.command_seq, prev.applied.command_seq
        origin_after = sent.get(seq_after, -1) if seq_after is not None else -1
        origin_before = sent.get(seq_before, -1) if seq_before is not None else -1
        T = self._T
        encoder, publish = self._applied, self._send_applied.message
        for start in range(prev_stamp, stamp, T):
            if at <= start:
                u, origin, offset, b = after, origin_after, _NAN, after
            elif at >= start + T:
                u, origin, offset, b = before, origin_before, _NAN, before
            else:
                fraction = (at - start) / T
                u = period_mean(before, after, fraction)
                origin, offset, b = origin_after, (at - start) / NS_PER_S, before
            a = after if at < start + T else before
            publish(encoder, start, u, b, a, offset, float(origin) if origin >= 0 else _NAN)
