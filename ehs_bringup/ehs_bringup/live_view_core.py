# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The live view on a given node: what :class:`~ehs_bringup.live_view_node.LiveViewNode`
runs in its own process and :class:`~ehs_bringup.live_view_hosted_node.LiveViewHost` in a
host's.

:class:`LiveView` declares the view's parameters on the node it is given (a node named
``live_view``), lowers the priority, serves the channels (:mod:`ehs_bringup.live_view_server`),
forwards messages from its own readers or from a host (:mod:`ehs_bringup.live_view_forwarding`),
takes control from clients when allowed (:mod:`ehs_bringup.live_view_control`,
:mod:`ehs_bringup.live_view_parameters`) and reports on ``/diagnostics``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import foxglove
from rclpy.node import Node

from ehs_bringup.live_view_control import SetpointInput, SpinJobs
from ehs_bringup.live_view_forwarding import HostFeed, ReaderForwarding
from ehs_bringup.live_view_parameters import ParameterBridge
from ehs_bringup.live_view_priority import lower_priority, lower_thread_priority
from ehs_bringup.live_view_server import ViewServer
from ehs_bringup.live_view_settings import LIVE_VIEW_PARAMETERS, NODES, SETTINGS
from ehs_runtime.diagnostics import Diagnostics, Report, StatusRule
from ehs_runtime.ros_params import unused_overrides
from ehs_runtime.timebase import NS_PER_S

__all__ = ['LiveView']


class LiveView:
    """Serves the run to Foxglove clients from ``node``; optionally takes setpoints and
    parameter changes.

    ``fed_by``: '' for a view with its own readers; else the name of the node whose process
    hosts it and feeds it (:attr:`feed`: :meth:`HostFeed.bind`, :meth:`HostFeed.offer`;
    construct it on the thread that will spin ``node``). Raises ``ParameterError`` for a bad
    parameter or a port that cannot be served.
    """

    def __init__(self, node: Node, fed_by: str = '') -> None:
        self.node = node
        declared = LIVE_VIEW_PARAMETERS.declare(node)
        self.settings = s = declared[SETTINGS]
        nodes = declared[NODES]
        for name in unused_overrides(node):
            node.get_logger().warning(f'parameter {name!r} is not a parameter of the live view')
        self.fed_by = fed_by
        # before the SDK starts its threads
        self.niceness = lower_thread_priority(s.nice) if fed_by else lower_priority(s.nice)
        self.control = s.control != 'none'
        every = s.max_rate == 0.0
        period_ns = round(NS_PER_S * (s.batch_period if every else 1.0 / s.max_rate))
        self.jobs = SpinJobs(node, s.service_timeout)
        self.server = ViewServer()
        limits = (s.setpoint_min, s.setpoint_max)
        self.setpoints = SetpointInput(node, self.jobs, self._refuse, limits, self.control)
        self.parameters = ParameterBridge(
            node, self.jobs, self._refuse, nodes if self.control else ()
        )
        self.server.start(s, self, self.control)
        self._status = StatusRule()
        self.diagnostics = Diagnostics(node, self._report, task='live view')
        #: The host's entry (fed by a host), else None.
        self.feed = HostFeed(self.server, every, period_ns) if fed_by else None
        #: The own readers (not fed by a host), else None.
        self.readers: ReaderForwarding | None = None
        if not fed_by:
            self.readers = ReaderForwarding(node, self.server, s.depth, every, period_ns)
            self.readers.start()
        rate = 'every message' if every else f'the newest message {s.max_rate:g} times/s'
        source = f'fed by the {fed_by}' if fed_by else 'own DDS readers'
        node.get_logger().info(
            f'live view on ws://{s.host}:{self.server.port} ({len(self.server.channels)} '
            f'channels, {rate}, {source}, nice {self.niceness}, control {s.control})'
        )

    # -- the clients' requests (SDK threads) ------------------------------------------------

    def _refuse(self, what: str) -> None:
        self.node.get_logger().warning(what)
        self.server.publish_status(what)

    def client_subscribed(self, topic: str, change: int) -> None:
        """A client (un)subscribed ``topic`` (thread-safe)."""
        if self.feed is not None:
            self.feed.client_subscribed(topic, change)
        elif self.readers is not None:
            self.readers.client_subscribed(topic, change)

    def client_message(self, topic: str, encoding: str, data: bytes) -> None:
        self.setpoints.client_message(topic, encoding, data)

    def client_get_parameters(self, names: Sequence[str]) -> list[foxglove.Parameter]:
        return self.parameters.client_get_parameters(names)

    def client_set_parameters(
        self, parameters: Sequence[foxglove.Parameter]
    ) -> list[foxglove.Parameter]:
        return self.parameters.client_set_parameters(parameters)

    # -- lifecycle and diagnostics ----------------------------------------------------------

    def spin_loop(self, spinner: Any, stopped: Callable[[], bool]) -> None:
        """Spin ``node`` and run the posted jobs until ``stopped()``; no reader is in its
        wait set (the readers are the forwarding thread's)."""
        self.jobs.spin_loop(spinner, stopped)

    def safe_state(self) -> None:
        """Stop forwarding and the server: clients are disconnected, the readers destroyed
        (by the forwarding thread, before the node is)."""
        if self.readers is not None:
            self.readers.stop()
        self.server.stop()

    def _report(self) -> Report:
        forwarded, ticks = self.server.counts
        subscribed = self.feed.subscribed if self.feed is not None else 0
        readers = self.readers.readers if self.readers is not None else {}
        setpoints, parameters = self.setpoints, self.parameters
        values = {
            'port': self.server.port,
            'subscribed_topics': subscribed if self.fed_by else len(readers),
            'forwarded': forwarded,
            'forwarding_ticks': ticks,
            'nice': self.niceness,
            'control': self.settings.control,
            'setpoints': setpoints.accepted,
            'rejected_setpoints': setpoints.rejected,
            'parameter_sets': parameters.sets,
            'refused_parameter_sets': parameters.refused,
            'service_timeouts': self.jobs.timeouts,
        }
        serving = subscribed if self.fed_by else readers
        state = 'serving' if serving else 'waiting for clients'
        error = self.readers.error if self.readers is not None else ''
        fault = f'forwarding stopped: {error}' if error else ''
        anomalies = (
            (setpoints.rejected, 'rejected setpoints'),
            (parameters.refused, 'refused parameter changes'),
            (self.jobs.timeouts, 'parameter service timeouts'),
        )
        return self._status.report(values, state, fault=fault, anomalies=anomalies)
