# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""How messages reach the live view's clients: from its own DDS readers, or from a host.

- :class:`ReaderForwarding` (the view in a process of its own): a raw, best-effort reader
  per topic a client subscribes (:class:`LatestReader`, in no wait set), taken by a
  forwarding thread that wakes ``max_rate`` times per second (every ``batch_period`` with
  ``max_rate`` 0) on the steady clock; no message wakes it.
- :class:`HostFeed` (the view in the recorder's process): no reader at all; the host hands
  over each batch it has taken (:meth:`HostFeed.offer`).
"""

from __future__ import annotations

import importlib
import queue
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.type_support import check_is_valid_msg_type

from ehs_bringup.live_view_server import UNSTAMPED, ViewServer
from ehs_runtime import contract
from ehs_runtime.timebase import NS_PER_S

__all__ = ['HostFeed', 'LatestReader', 'ReaderForwarding']

#: A host's sink: (channel, forward, unstamped).
_Sink = tuple[Any, Callable[[bytes], None], bool]


def _message_class(msgtype: str) -> Any:
    """The rclpy message class of ``pkg/msg/Type``."""
    package, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


def _reader_qos(depth: int) -> QoSProfile:
    """:data:`~ehs_runtime.contract.LIVE_VIEW_QOS_POLICY` with KEEP_LAST ``depth``."""
    return contract.qos_profile(contract.LIVE_VIEW_QOS_POLICY._replace(depth=depth))


class LatestReader:
    """A raw, best-effort DDS reader of one topic that no wait set holds.

    :meth:`Node.create_subscription` would put it in the node's wait set (the spin loop
    serves every subscription of the node), so each message would wake the spin thread.
    This reader is only ever *taken*, by the forwarding thread at its ticks: at most ``depth``
    messages wait in DDS (KEEP_LAST), newer ones overwrite the oldest there. Created, taken
    and destroyed on the forwarding thread only.
    """

    def __init__(
        self, node: Node, msg_type: Any, topic: str, qos: QoSProfile, forward: Callable
    ) -> None:
        check_is_valid_msg_type(msg_type)  # imports the type support
        with node.handle:
            self._handle = _rclpy.Subscription(
                node.handle, msg_type, topic, qos.get_c_qos_profile()
            )
        self._msg_type = msg_type
        self._forward = forward
        self._max = qos.depth

    def forward_all(self) -> int:
        """Forward what the reader holds, oldest first (at most ``depth``); the count."""
        take = self._handle.take_message
        for n in range(self._max):
            taken = take(self._msg_type, True)
            if taken is None:
                return n
            self._forward(taken[0])
        return self._max

    def destroy(self) -> None:
        self._handle.destroy_when_not_in_use()


class ReaderForwarding:
    """The view's own readers and the forwarding thread that alone creates, takes and
    destroys them.

    The loop topics are read KEEP_LAST 1 (the newest sample at each tick), ``/diagnostics``
    and ``setpoint`` KEEP_LAST ``depth`` (all of theirs are forwarded); with ``every``
    (``max_rate`` 0) every topic is read KEEP_LAST ``depth``. Subscribe and unsubscribe
    (:meth:`client_subscribed`, any thread) go to the thread through a queue.
    """

    def __init__(
        self, node: Node, server: ViewServer, depth: int, every: bool, period_ns: int
    ) -> None:
        self._node = node
        self._server = server
        self._qos_latest = _reader_qos(depth if every else 1)
        self._qos_queue = _reader_qos(depth)
        self._period_ns = period_ns
        #: Why the forwarding thread stopped ('' while it runs).
        self.error = ''
        # Owned by the forwarding thread: subscriber counts, readers; fed by _changes.
        self._subscribers: dict[str, int] = {}
        self.readers: dict[str, LatestReader] = {}
        self._changes: queue.SimpleQueue[tuple[str, int]] = queue.SimpleQueue()
        self._wanted = threading.Event()  # set: a change is queued, or stop
        self._stopping = False
        self._thread = threading.Thread(target=self._loop, name='live_view_forward', daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        """End the thread; it destroys the readers first."""
        self._stopping = True
        self._wanted.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def client_subscribed(self, topic: str, change: int) -> None:
        """A client (un)subscribed ``topic`` (thread-safe): queued for the thread."""
        self._changes.put((topic, change))
        self._wanted.set()

    def _apply_changes(self) -> None:
        """Create the reader of each topic a client subscribes, destroy the unwanted ones."""
        while True:
            try:
                topic, change = self._changes.get_nowait()
            except queue.Empty:
                return
            count = max(self._subscribers.get(topic, 0) + change, 0)
            self._subscribers[topic] = count
            reader = self.readers.get(topic)
            channels = self._server.channels
            if count and reader is None and topic in channels:
                channel, msgtype = channels[topic]
                qos = self._qos_queue if topic in UNSTAMPED else self._qos_latest
                forward = self._server.forwarder(topic, channel.base.log)
                msg_class = _message_class(msgtype)
                self.readers[topic] = LatestReader(self._node, msg_class, topic, qos, forward)
            elif not count and reader is not None:
                self.readers.pop(topic).destroy()

    def _loop(self) -> None:
        """The forwarding thread: every period, forward what each reader holds.

        A plain sleep on the steady clock, cheaper than a wake-up of the spin loop's wait
        set, and no message wakes it. With no reader it sleeps until a client subscribes.
        It owns the readers and destroys them on stop.
        """
        next_ns = time.monotonic_ns()
        try:
            while not self._stopping:
                self._apply_changes()
                if not self.readers:
                    self._wanted.wait()
                    self._wanted.clear()
                    next_ns = time.monotonic_ns()
                    continue
                next_ns += self._period_ns
                delay = next_ns - time.monotonic_ns()
                if delay > 0:
                    time.sleep(delay / NS_PER_S)
                else:  # late (a loaded machine): no burst of ticks to catch up
                    next_ns -= delay
                self._tick()
        except Exception as exc:  # noqa: BLE001 - e.g. the context shut down under a take
            if not self._stopping and self._node.context.ok():
                self._node.get_logger().error(f'live view: forwarding stopped: {exc!r}')
                self.error = repr(exc)
        finally:
            while self.readers:
                self.readers.popitem()[1].destroy()

    def _tick(self) -> None:
        """Forward what every reader holds; tell the clients the sample time (20 Hz)."""
        forwarded = 0
        for reader in self.readers.values():
            forwarded += reader.forward_all()
        self._server.ticked(forwarded, time.monotonic_ns())


def _send(sink: _Sink, data: bytes) -> int:
    """Send ``data`` through ``sink`` if a client subscribes its channel; 1 if sent."""
    if sink[0].has_sinks():
        sink[1](data)
        return 1
    return 0


class HostFeed:
    """The host's messages to the clients: what they subscribe, at most ``max_rate`` times
    per second (``every``: all of them)."""

    def __init__(self, server: ViewServer, every: bool, period_ns: int) -> None:
        self._server = server
        self._every = every
        self._period_ns = period_ns
        # The host's keys -> (channel, forward, unstamped); subscriber counts per topic.
        self._sinks: dict[int, _Sink] = {}
        self._subscribers: dict[str, int] = {}
        #: The number of topics some client subscribes.
        self.subscribed = 0
        self._lock = threading.Lock()
        self._next_tick_ns = 0

    def client_subscribed(self, topic: str, change: int) -> None:
        """A client (un)subscribed ``topic`` (thread-safe): counted."""
        with self._lock:
            count = max(self._subscribers.get(topic, 0) + change, 0)
            self._subscribers[topic] = count
            self.subscribed = sum(1 for c in self._subscribers.values() if c)

    def bind(self, key: int, topic: str) -> None:
        """The host's messages under ``key`` are those of ``topic`` (absolute name); a topic
        this view does not serve is left out."""
        channels = self._server.channels
        if topic in channels:
            channel = channels[topic][0].base
            forward = self._server.forwarder(topic, channel.log)
            self._sinks[key] = (channel, forward, topic in UNSTAMPED)

    def offer(
        self, batch: Sequence[tuple[int, int, bytes]], unstamped: Sequence[tuple[int, bytes]] = ()
    ) -> int:
        """Forward what the clients want of the host's messages; the number forwarded.

        ``batch``: ``(log time, key, CDR)`` in log-time order; ``unstamped``: ``(key, CDR)``
        of topics without a sample time (or in ``batch``). With no subscription this is one
        attribute test. Else, at most ``max_rate`` times per second of wall time (at the
        first batch after each tick is due; no burst after a gap), the newest message of
        each subscribed stamped topic is sent; every ``/diagnostics`` and ``setpoint``
        message is sent (every message with ``max_rate`` 0). Never blocks: the SDK queues a
        message per client and drops the oldest of a full queue.
        """
        if not self.subscribed:
            return 0
        now = time.monotonic_ns()
        due = self._every or now >= self._next_tick_ns
        if due:
            self._next_tick_ns = max(self._next_tick_ns + self._period_ns, now)
        sinks = self._sinks
        sent = 0
        newest: dict[int, bytes] = {}
        for _, key, data in batch:
            sink = sinks.get(key)
            if sink is None:
                continue
            if self._every or sink[2]:
                sent += _send(sink, data)
            elif due:
                newest[key] = data
        for key, data in newest.items():
            sent += _send(sinks[key], data)
        for key, data in unstamped:
            sink = sinks.get(key)
            if sink is not None:
                sent += _send(sink, data)
        self._server.ticked(sent, now)
        return sent
