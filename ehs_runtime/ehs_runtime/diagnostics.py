# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Per-node status on ``/diagnostics`` (diagnostic_msgs/DiagnosticArray), on wall-clock time.

Each node owns one :class:`Diagnostics`: a steady-clock timer (never sim time: the loop
nodes do not use ``use_sim_time`` and sim-time timers drop ticks) calls the node's
``report()`` about once a second and publishes one ``DiagnosticStatus`` named
``<node name>: <task>`` with level OK / WARN / ERROR, a short message and the node's
counters as key/values. :class:`RateMeter` turns a step counter into a rate over the
reporting window. The hot loop only increments counters; all formatting happens here, at 1 Hz.

Every status also carries ``inputs_matched`` (``true`` once each of the node's subscriptions
is matched to at least one publisher at the DDS level, ``rmw_subscription_count_matched_
publishers``; what a user sends, ``setpoint`` and ``joint_trajectory``, excepted) and
``unmatched_inputs``. The
launcher starts time only when every node reports ``inputs_matched: true``: the ROS graph
lists an endpoint before the DDS match that decides whether a volatile sample is delivered.
Until then the status is published every 0.1 s, so the start is not delayed by the 1 Hz rate.

Faults that concern the process's place in the ROS graph rather than the node's own loop
(a second node of the same name, a peer with an incompatible QoS: :mod:`ehs_runtime.
graph_guard`) are added with :meth:`Diagnostics.add_condition`; the published level is the
worst of the node's report and its conditions.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from ehs_runtime.contract import TOPIC_DIAGNOSTICS, USER_TOPICS
from ehs_runtime.spinner import steady_clock

__all__ = [
    'ERROR',
    'OK',
    'OPTIONAL_INPUTS',
    'STALE',
    'WARN',
    'Diagnostics',
    'RateMeter',
    'Report',
    'StatusRule',
    'level_name',
    'unmatched_inputs',
]

#: Inputs a node may have without any publisher (what a user sends: a setpoint, a trajectory).
OPTIONAL_INPUTS = USER_TOPICS

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
STALE = DiagnosticStatus.STALE

_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR', STALE: 'STALE'}


def level_name(level: bytes) -> str:
    """'OK', 'WARN', 'ERROR' or 'STALE'."""
    return _NAMES.get(level, repr(level))


@dataclass
class Report:
    """What a node reports: a level, a one-line message and its counters."""

    level: bytes = OK
    message: str = 'ok'
    values: Mapping[str, Any] = field(default_factory=dict)


class RateMeter:
    """Rate [1/s] of a monotonically increasing counter between two reads (steady time)."""

    def __init__(self) -> None:
        self._last_count: int | None = None
        self._last_ns = time.monotonic_ns()

    def rate(self, count: int) -> float:
        now = time.monotonic_ns()
        last, self._last_count = self._last_count, count
        elapsed = (now - self._last_ns) * 1e-9
        self._last_ns = now
        if last is None or elapsed <= 0.0:
            return 0.0
        return (count - last) / elapsed


class StatusRule:
    """The one rule by which every node turns its state and counters into a :class:`Report`.

    - ERROR: a standing ``fault`` (its message), or ``errors`` counted since the previous
      report (``error_message`` formatted with ``new``, the count since then);
    - WARN: any anomaly counted so far (the reported ``values`` named in the rule's
      ``anomalies``, then the report's own ``(count, what)`` pairs, listed when the count is
      not 0) or a ``warning`` that holds now;
    - OK: otherwise, with the node's ``state`` as message ('running', 'waiting for ...').

    The anomalies and warnings are appended to the message at every level, so an ERROR
    still says what else was counted.

    Parameters
    ----------
    error_message : the ERROR message of new ``errors`` (``{new}``: their count).
    anomalies : reported value key → what it counts ('stale_inputs' → 'stale inputs'); an
        absent key counts 0.
    """

    def __init__(
        self, error_message: str = '{new} errors', anomalies: Mapping[str, str] | None = None
    ) -> None:
        self._errors_seen = 0
        self._error_message = error_message
        self._anomalies = dict(anomalies or {})

    def report(
        self,
        values: Mapping[str, Any],
        state: str,
        *,
        fault: str = '',
        errors: int = 0,
        error_message: str | None = None,
        anomalies: Iterable[tuple[int, str]] = (),
        warnings: Iterable[str] = (),
    ) -> Report:
        new = errors - self._errors_seen
        self._errors_seen = errors
        counted = [(values.get(key, 0), what) for key, what in self._anomalies.items()]
        listed = [f'{count} {what}' for count, what in (*counted, *anomalies) if count]
        listed += list(warnings)
        if fault or new:
            message = fault or (error_message or self._error_message).format(new=new)
            level = ERROR
        else:
            message, level = state, WARN if listed else OK
        if listed:
            message = f'{message}; {", ".join(listed)}'
        return Report(level, message, values)


def unmatched_inputs(node: Node, optional: tuple[str, ...] = OPTIONAL_INPUTS) -> list[str]:
    """Topics of ``node``'s subscriptions with no matched publisher (optional ones skipped)."""
    out = []
    for sub in node.subscriptions:
        topic = sub.topic_name
        if any(topic == o or topic.endswith('/' + o) for o in optional):
            continue
        if sub.get_publisher_count() == 0:
            out.append(topic)
    return out


def _format(value: Any) -> str:
    if isinstance(value, float):
        if math.isfinite(value):
            return f'{value:.6g}'
        return str(value)
    return str(value)


class Diagnostics:
    """Publish ``report()`` of a node on ``/diagnostics`` every ``period`` s of wall time.

    Parameters
    ----------
    node : the node (its name prefixes the status name).
    report : returns the current :class:`Report`; called from the timer only.
    task : what the status describes ('loop', 'valve driver', ...).
    hardware_id : the device (the simulated actuator or the real one).
    period : reporting period [s] on the steady clock.
    """

    def __init__(
        self,
        node: Node,
        report: Callable[[], Report],
        *,
        task: str = 'loop',
        hardware_id: str = '',
        period: float = 1.0,
    ) -> None:
        self._node = node
        self._report = report
        self.name = f'{node.get_name()}: {task}'
        self.hardware_id = hardware_id
        self._wall = Clock(clock_type=ClockType.SYSTEM_TIME)
        self._pub = node.create_publisher(DiagnosticArray, TOPIC_DIAGNOSTICS, 10)
        self._timer = node.create_timer(period, self.publish, clock=steady_clock())
        self._matched = False
        self._startup_timer = node.create_timer(0.1, self._startup, clock=steady_clock())
        self.last: DiagnosticStatus | None = None
        self._meter = RateMeter()
        self._conditions: list[Callable[[], tuple[bytes, str] | None]] = []

    def rate(self, count: int) -> float:
        """Rate [1/s] of the step counter ``count`` since the previous report (call it once
        per report, from ``report()``)."""
        return self._meter.rate(count)

    def add_condition(self, condition: Callable[[], tuple[bytes, str] | None]) -> None:
        """Add a check called at each status: ``None`` when all is well, else ``(level,
        message)``; a level above the report's replaces it, and the message is prepended."""
        self._conditions.append(condition)

    def _startup(self) -> None:
        """Publish at 10 Hz until every input is matched (then once more, and stop)."""
        self.publish()
        if self._matched and not self._startup_timer.is_canceled():
            # Cancelled, not destroyed: the node's reused wait set still holds the timer.
            self._startup_timer.cancel()

    @property
    def publisher(self) -> Any:
        """The ``/diagnostics`` publisher (e.g. to wait for its acknowledgements at exit)."""
        return self._pub

    def status(self) -> DiagnosticStatus:
        """The current status message (also what :meth:`publish` sends)."""
        report = self._report()
        level, message = report.level, report.message
        for condition in self._conditions:
            found = condition()
            if found is not None:
                level = max(level, found[0])
                message = f'{found[1]}; {message}'
        unmatched = unmatched_inputs(self._node)
        self._matched = not unmatched
        values = [KeyValue(key=str(k), value=_format(v)) for k, v in report.values.items()]
        values.append(KeyValue(key='inputs_matched', value='true' if self._matched else 'false'))
        values.append(KeyValue(key='unmatched_inputs', value=','.join(unmatched)))
        return DiagnosticStatus(
            level=level,
            name=self.name,
            message=message,
            hardware_id=self.hardware_id,
            values=values,
        )

    def publish(self) -> None:
        """Publish the status now (the timer calls this; nodes may call it on a change)."""
        array = DiagnosticArray()
        array.header.stamp = self._wall.now().to_msg()
        self.last = self.status()
        array.status = [self.last]
        self._pub.publish(array)
