# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The recorder's hot path: its subscriptions and what their callbacks queue for the bag.

:class:`Capture` subscribes to each recorded topic with a raw callback (the CDR bytes are
written as received, never deserialized) and :data:`~ehs_runtime.contract.RECORDER_QOS`,
or takes the topic from the composed process's ``record_feed``. A callback only reads the
stamp and appends ``(log time, channel id, CDR)`` to :attr:`Capture.batch` (``/diagnostics``
and ``setpoint``, which carry no sample time: ``(channel id, CDR)`` to
:attr:`Capture.unstamped`). A topic's bag channel is created at its first message with the
QoS its publishers offer (as the graph reports them, like ``ros2 bag record``).
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rosbags.interfaces import Qos
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Float64, UInt8MultiArray
from trajectory_msgs.msg import JointTrajectory

from ehs_runtime import contract
from ehs_runtime.contract import TOPIC_TYPES
from ehs_runtime.record_feed import decode_batch
from ehs_runtime.throttled_log import ThrottledLog
from ehs_runtime.timebase import NS_PER_S
from ehs_runtime.wire import MalformedMessageError
from ehs_workbench.bag.format import qos_profile
from ehs_workbench.bag.writer import BagWriter

__all__ = ['MSG_CLASSES', 'Capture', 'offered_qos']

#: The message class of each message type of the contract.
MSG_CLASSES = {
    'sensor_msgs/msg/JointState': JointState,
    'sensor_msgs/msg/FluidPressure': FluidPressure,
    'trajectory_msgs/msg/JointTrajectory': JointTrajectory,
    'std_msgs/msg/Float64': Float64,
    'rosgraph_msgs/msg/Clock': Clock,
    'diagnostic_msgs/msg/DiagnosticArray': DiagnosticArray,
}
#: Topics whose messages carry no sample time (their log time is the newest one seen).
_UNSTAMPED = (contract.TOPIC_SETPOINT, contract.TOPIC_DIAGNOSTICS, contract.TOPIC_TRAJECTORY)
_UNSTAMPED_TYPES = ('std_msgs/msg/Float64', 'diagnostic_msgs/msg/DiagnosticArray')
_USER_SUFFIXES = tuple('/' + topic for topic in contract.USER_TOPICS)

_STAMP_LE = struct.Struct('<iI').unpack_from
_STAMP_BE = struct.Struct('>iI').unpack_from


def _ns(duration: Any) -> int | None:
    """Nanoseconds of an rclpy Duration; None for infinite (rosbag2 writes RMW's ∞)."""
    ns = int(duration.nanoseconds)
    return None if ns >= 2**63 - 1 else ns


def offered_qos(profile: Any) -> Qos:
    """An rclpy ``QoSProfile`` (as the graph reports a publisher's) as rosbag2 records it."""
    return qos_profile(
        history=profile.history.name.lower(),
        depth=profile.depth,
        reliability=profile.reliability.name.lower(),
        durability=profile.durability.name.lower(),
        deadline_ns=_ns(profile.deadline),
        lifespan_ns=_ns(profile.lifespan),
        liveliness=profile.liveliness.name.lower(),
        liveliness_lease_duration_ns=_ns(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions,
    )


class Capture:
    """The recorded topics of ``node`` into ``bag``'s channels.

    ``receive_clock``: with ``log_time`` 'receive', the clock [ns] that stamps each message
    at reception (else None: the header stamp). ``fed_topics``: those taken from
    ``record_feed`` instead of their own topic. :attr:`live` (set by the recorder): the live
    view told of each new channel, or None.
    """

    def __init__(
        self,
        node: Node,
        bag: BagWriter,
        topics: Sequence[str],
        fed_topics: Sequence[str],
        receive_clock: Callable[[], int] | None,
    ) -> None:
        self._node = node
        self._bag = bag
        self.live: Any = None
        # Hot-path state: the callbacks append (log time, channel id, CDR bytes) to batch.
        self.batch: list[tuple[int, int, bytes]] = []
        self.unstamped: list[tuple[int, bytes]] = []
        self.names: list[str] = []
        self._types: list[str] = []
        self.channels: list[int] = []
        self._spans: list[list[int]] = []  # per topic: first stamp, last stamp, count
        self._subs: list[Any] = []
        #: Callbacks of the topics taken from record_feed, by fully qualified name.
        self._fed: dict[str, Callable[[bytes], None]] = {}
        #: Samples received twice, identical, in a row (recorded once).
        self.resent_duplicates = 0
        #: record_feed messages that were not a valid batch (each logged, throttled).
        self.malformed_feed = 0
        self._feed_log = ThrottledLog(node.get_logger(), 5.0)
        for topic in topics:
            self._add(topic, topic in fed_topics, receive_clock)
        if self._fed:
            self._subs.append(
                node.create_subscription(
                    UInt8MultiArray,
                    contract.TOPIC_RECORD_FEED,
                    self._on_feed,
                    contract.RECORDER_QOS,
                    raw=True,
                )
            )

    def _add(self, topic: str, fed: bool, receive_clock: Callable[[], int] | None) -> None:
        """Record ``topic``: from its own subscription, or from record_feed if ``fed``."""
        index = len(self.names)
        resolved = self._node.resolve_topic_name(topic)
        msgtype = TOPIC_TYPES[topic]
        self.names.append(resolved)
        self._types.append(msgtype)
        self.channels.append(0)
        self._spans.append([-1, -1, 0])
        if receive_clock is not None:
            callback = self._receive_callback(index, receive_clock)
        elif topic in _UNSTAMPED:
            callback = self._unstamped_callback(index)
        else:
            callback = self._stamp_callback(index)
        if fed:
            self._fed[resolved] = callback
            return
        self._subs.append(
            self._node.create_subscription(
                MSG_CLASSES[msgtype], topic, callback, contract.RECORDER_QOS, raw=True
            )
        )

    # -- callbacks (hot path) -------------------------------------------------------------

    def _on_feed(self, data: bytes) -> None:
        """A record_feed batch: each message of a fed topic to that topic's callback."""
        try:
            entries = decode_batch(data)
        except MalformedMessageError as exc:
            self.malformed_feed += 1
            self._feed_log.warning(f'ignored a record_feed message: {exc}')
            return
        fed = self._fed
        for topic, buf in entries:
            callback = fed.get(topic)
            if callback is not None:
                callback(buf)

    def _channel(self, index: int) -> int:
        """Create the channel of topic ``index`` at its first message (QoS from the graph)."""
        name = self.names[index]
        offers = []
        hash_ = None
        try:
            for info in self._node.get_publishers_info_by_topic(name):
                offers.append(offered_qos(info.qos_profile))
                hash_ = hash_ or getattr(info, 'topic_type_hash', None) or None
        except Exception as exc:  # noqa: BLE001 - the graph query must not stop recording
            self._node.get_logger().warning(f'no publisher QoS for {name}: {exc}')
        hash_text = str(hash_) if hash_ and str(hash_).startswith('RIHS01_') else None
        channel = self._bag.add_topic(name, self._types[index], offers, type_hash=hash_text)
        self.channels[index] = channel
        if self.live is not None:
            self.live.bind(channel, name)
        return channel

    def _stamp_callback(self, index: int) -> Callable[[bytes], None]:
        append = self.batch.append
        channels = self.channels
        span = self._spans[index]

        last: list[bytes] = [b'']

        def record(data: bytes) -> None:
            channel = channels[index] or self._channel(index)
            sec, nsec = _STAMP_LE(data, 4) if data[1] == 1 else _STAMP_BE(data, 4)
            t_ns = sec * NS_PER_S + nsec
            if t_ns == span[1] and data == last[0]:
                # the same sample once more (the lockstep plant re-sends an unanswered one):
                # recorded once
                self.resent_duplicates += 1
                return
            last[0] = data
            append((t_ns, channel, data))
            span[2] += 1
            if t_ns > span[1]:
                span[1] = t_ns
                if span[0] < 0:
                    span[0] = t_ns

        return record

    def _unstamped_callback(self, index: int) -> Callable[[bytes], None]:
        append = self.unstamped.append
        channels = self.channels

        def record(data: bytes) -> None:
            append((channels[index] or self._channel(index), data))

        return record

    def _receive_callback(self, index: int, now: Callable[[], int]) -> Callable[[bytes], None]:
        append = self.batch.append
        channels = self.channels

        def record(data: bytes) -> None:
            append((now(), channels[index] or self._channel(index), data))

        return record

    # -- what was captured ----------------------------------------------------------------

    def missing_samples(self, period_ns: int, samples: int) -> dict[str, int]:
        """Samples missing per stamped topic: against ``samples`` per topic when the run
        length is known (non-zero), else gaps between the first and the last stamp on the
        ``period_ns`` grid."""
        out = {}
        for name, msgtype, (first, last, count) in zip(
            self.names, self._types, self._spans, strict=True
        ):
            if msgtype in _UNSTAMPED_TYPES or name.endswith(_USER_SUFFIXES):
                continue  # no sample grid, or only while a user sends something
            if samples:
                expected = samples
            elif count:
                expected = (last - first) // period_ns + 1
            else:
                continue
            if expected != count:
                out[name] = expected - count
        return out

    def newest_stamp(self, topic: str) -> int:
        """The newest stamp [ns] recorded of the relative ``topic`` (-1 if none)."""
        return next(
            (
                span[1]
                for n, span in zip(self.names, self._spans, strict=True)
                if n.endswith('/' + topic)
            ),
            -1,
        )

    def silent(self) -> list[str]:
        """The topics (fully qualified) that have had no message yet."""
        return [n for n, c in zip(self.names, self.channels, strict=True) if not c]
