# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Two faults of a process's place in the ROS graph, checked for every ehs_ppc node.

**A second node of the same name.** ROS 2 lets two nodes called ``/ehs/controller`` run
on one domain; both would publish the valve command. Three checks, from the surest:

1. on this machine, at once: each node holds an exclusive lock on a file named by its
   domain and fully qualified name (:func:`claim_name`; the kernel releases it when the
   process dies, even by SIGKILL). A second process of the same name on the same domain
   gets :class:`DuplicateNodeError` (``run_nodes``: exit 2, one line ``a node
   /ehs/controller is already running on ROS_DOMAIN_ID 7: refusing to start a second``);
2. on the domain, at start: :func:`refuse_duplicates` polls the ROS graph for up to
   :data:`DUPLICATE_WAIT` and raises the same error when a namesake is listed. This catches
   a namesake on another host only when discovery is quick: discovery can take seconds
   (docs/performance.md), so waiting for certainty would delay every start by that;
3. while running: :class:`GraphGuard` checks the graph every :data:`CHECK_PERIOD` of steady
   time. A node that sees a namesake within :data:`START_WINDOW` of its own start takes
   itself for the newcomer: the error leaves its spin loop, and ``run_nodes`` prints the
   same line and exits 2 (after the nodes' ``safe_state()``, like any stop). An older
   node cannot tell which of the two is legitimate: it logs an error (once per
   appearance) and its ``/diagnostics`` go ERROR while the namesake is there. Two nodes
   started within :data:`START_WINDOW` of each other on two hosts both stop.

**A peer with an incompatible QoS.** A subscription whose publisher offers less (a
BEST_EFFORT publisher for a RELIABLE subscription, VOLATILE for TRANSIENT_LOCAL), or a
publisher whose subscription asks for more, is never matched: no message flows, silently
but for rclpy's default warning. :class:`GraphGuard` replaces rclpy's default
``incompatible_qos`` event callback of each of the node's publishers and subscriptions (the
event handlers the Spinner serves with the other rarely ready entities) with one that logs
an error naming the topic and the policy and counts it; the node's ``/diagnostics`` goes
WARN (an anomaly: the node's own loop goes on with its compatible peers).

:func:`guard` does both for the nodes of one process; ``run_nodes`` calls it after
constructing them.
"""

from __future__ import annotations

import fcntl
import os
import tempfile
import time
import urllib.parse
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

from rclpy.event_handler import QoSPublisherEventType, QoSSubscriptionEventType
from rclpy.node import Node
from rclpy.qos import qos_policy_name_from_kind

from ehs_runtime.diagnostics import ERROR, WARN, Diagnostics
from ehs_runtime.errors import ConfigError
from ehs_runtime.spinner import steady_clock

__all__ = [
    'CHECK_PERIOD',
    'DUPLICATE_WAIT',
    'LOCK_DIR',
    'START_WINDOW',
    'DuplicateNodeError',
    'GraphGuard',
    'claim_name',
    'guard',
    'namesakes',
    'refuse_duplicates',
]

#: How long [s] a starting process polls the graph for a namesake (check 2 of the module doc).
DUPLICATE_WAIT = 0.5
#: How often [s] a running node checks the graph for a namesake (steady time).
CHECK_PERIOD = 1.0
#: A node that meets a namesake this soon [s] after its start is the newcomer and stops.
START_WINDOW = 10.0
#: Folder of the per-(domain, node name) lock files of this machine.
LOCK_DIR = Path(tempfile.gettempdir()) / 'ehs_ppc_nodes'
_POLL = 0.02

_INCOMPATIBLE_QOS = (
    QoSSubscriptionEventType.RCL_SUBSCRIPTION_REQUESTED_INCOMPATIBLE_QOS,
    QoSPublisherEventType.RCL_PUBLISHER_OFFERED_INCOMPATIBLE_QOS,
)


class DuplicateNodeError(ConfigError):
    """Another node with this node's name and namespace runs on the domain."""


def namesakes(node: Node) -> int:
    """How many *other* nodes of the graph have ``node``'s name and namespace."""
    me = (node.get_name(), node.get_namespace())
    return sum(1 for entry in node.get_node_names_and_namespaces() if tuple(entry) == me) - 1


def _duplicate_message(node: Node) -> str:
    return (
        f'a node {node.get_fully_qualified_name()} is already running on ROS_DOMAIN_ID '
        f'{node.context.get_domain_id()}: refusing to start a second'
    )


def claim_name(node: Node) -> IO[bytes] | None:
    """Lock the file of ``node``'s domain and name; the open file holds the lock.

    Raises :class:`DuplicateNodeError` when another process holds it. ``None`` (nothing to
    hold) when automatic discovery is off, so that same-named nodes cannot meet.
    """
    if os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '').upper() == 'OFF':
        return None
    folder = LOCK_DIR / str(node.context.get_domain_id())
    folder.mkdir(parents=True, exist_ok=True)
    name = urllib.parse.quote(node.get_fully_qualified_name(), safe='') + '.lock'
    handle = open(folder / name, 'ab')  # held open: the open file holds the lock
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.close()
        raise DuplicateNodeError(_duplicate_message(node)) from None
    return handle


def refuse_duplicates(nodes: Sequence[Node], wait: float = DUPLICATE_WAIT) -> None:
    """Raise :class:`DuplicateNodeError` if a namesake of one of ``nodes`` shows up within
    ``wait`` seconds (the rmw's graph cache is updated by its own thread: no spin needed)."""
    deadline = time.monotonic() + wait
    while True:
        for node in nodes:
            if namesakes(node) > 0:
                raise DuplicateNodeError(_duplicate_message(node))
        if time.monotonic() >= deadline:
            return
        time.sleep(_POLL)


class GraphGuard:
    """While ``node`` runs: namesakes on the domain (ERROR) and incompatible-QoS peers (WARN).

    Attributes
    ----------
    duplicates : namesakes seen at the last check.
    incompatible : ``{(topic, policy): count}`` of incompatible-QoS peers seen so far.
    """

    def __init__(self, node: Node, period: float = CHECK_PERIOD) -> None:
        self.node = node
        self.started = time.monotonic()
        self.duplicates = 0
        self.incompatible: dict[tuple[str, str], int] = {}
        for entity in (*node.publishers, *node.subscriptions):
            self._watch_qos(entity)
        self._timer = node.create_timer(period, self.check, clock=steady_clock())
        diagnostics = getattr(node, 'diagnostics', None)
        if isinstance(diagnostics, Diagnostics):
            diagnostics.add_condition(self.condition)

    def _watch_qos(self, entity: Any) -> None:
        topic = entity.topic_name
        peer = 'subscription' if hasattr(entity, 'publish') else 'publisher'
        for handler in getattr(entity, 'event_handlers', ()):
            if handler.event_type not in _INCOMPATIBLE_QOS:
                continue
            previous = handler.callback
            own = getattr(previous, '__name__', '') != '_default_incompatible_qos_callback'

            def on_incompatible(event: Any, _previous: Any = previous, _own: bool = own) -> None:
                self._on_incompatible(topic, peer, event)
                if _own:
                    _previous(event)

            handler.callback = on_incompatible

    def _on_incompatible(self, topic: str, peer: str, event: Any) -> None:
        policy = qos_policy_name_from_kind(event.last_policy_kind)
        key = (topic, policy)
        self.incompatible[key] = self.incompatible.get(key, 0) + max(
            int(event.total_count_change), 1
        )
        self.node.get_logger().error(
            f"topic '{topic}': a {peer} with an incompatible QoS ({policy}) is on the domain; "
            'no message flows between them'
        )

    def check(self) -> None:
        """Look for namesakes now (the timer calls this)."""
        count = namesakes(self.node)
        if count and time.monotonic() - self.started < START_WINDOW:
            raise DuplicateNodeError(_duplicate_message(self.node))  # out of the spin: exit 2
        if count > self.duplicates:
            self.node.get_logger().error(
                f'another node {self.node.get_fully_qualified_name()} appeared on '
                f'ROS_DOMAIN_ID {self.node.context.get_domain_id()}: two nodes of one name '
                'drive the same topics; stop one of them'
            )
        self.duplicates = count

    def condition(self) -> tuple[bytes, str] | None:
        """The ``/diagnostics`` condition: ERROR for a namesake, WARN for QoS peers."""
        if self.duplicates:
            return ERROR, f'a second node {self.node.get_fully_qualified_name()} is running'
        if self.incompatible:
            listed = ', '.join(
                f'{topic} ({policy}) x{count}'
                for (topic, policy), count in sorted(self.incompatible.items())
            )
            return WARN, f'incompatible QoS peers: {listed}'
        return None


def guard(nodes: Sequence[Node], wait: float = DUPLICATE_WAIT) -> list[Any]:
    """Checks 1 and 2 of the module doc for ``nodes``, then a :class:`GraphGuard` on each.

    Returns what the process must keep while it runs (the guards and the held locks).
    """
    held: list[Any] = [claim_name(node) for node in nodes]
    refuse_duplicates(nodes, wait)
    return held + [GraphGuard(node) for node in nodes]
