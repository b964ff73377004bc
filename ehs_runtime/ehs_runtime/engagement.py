# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""When a real-time run engages, on the actuator's time base (docs/realtime.md).

In real time the actuator (the simulated plant in ``mode: realtime``, or a valve driver)
streams its samples from its own start, stamped ``k·T`` on its own clock. The planner and
the controller do not own a clock: they take ``t_k`` from those stamps and engage at one of
them, chosen by the launcher once the sensors are seen (parameter ``engage_stamp``, the same
value on both nodes). From that sample on:

- the planner starts at the measured position (and the estimated velocity) and evaluates the
  scenario's reference at ``t_k − t_engage``;
- the controller resets and steps, so its funnel ``ρ(t)`` starts at ``t_engage`` (docs/spec.md
  §4.6), while the error is still 0;
- the controller drops a sample that reaches it ``max_sample_age`` later than the fastest
  sample did (a backlog in the middleware queues), instead of answering it late;
- after ``duration`` (0 = unbounded) the planner stops publishing and the controller ramps its
  command linearly to 0 V over ``stop_ramp``, then streams 0 V (the safe stop).

Before ``t_engage`` the controller streams 0 V (standby), which keeps the actuator's command
watchdog fed. ROS-free: the nodes only feed it stamps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ehs_runtime.params import Params, param
from ehs_runtime.timebase import NS_PER_S

__all__ = ['ENGAGED', 'STANDBY', 'STOPPED', 'STOPPING', 'Engagement', 'EngagementSettings']

STANDBY = 'standby'
ENGAGED = 'engaged'
STOPPING = 'stopping'
STOPPED = 'stopped'


@dataclass(frozen=True)
class EngagementSettings(Params):
    """The engagement of a real-time run (planner and controller node; ignored in lockstep)."""

    what: ClassVar[str] = 'engagement'

    engage_stamp: int = param(
        -1,
        'realtime: actuator stamp [ns] of the first engaged sample; -1 = standby (0 V)',
        unit='ns',
        ge=-1,
        runtime=True,
    )
    duration: float = param(
        0.0,
        'realtime: run length after engagement [s]; then the safe stop (0 = unbounded)',
        unit='s',
        ge=0.0,
    )
    stop_ramp: float = param(
        0.2, 'realtime: the command ramps to 0 V over this time at the end [s]', unit='s', gt=0.0
    )
    max_sample_age: float = param(
        0.05,
        'realtime (controller): an engaged sample that reaches the node later than this after '
        'the fastest one seen is dropped, not answered [s]',
        unit='s',
        gt=0.0,
    )


class Engagement:
    """Engagement state of one node, from the actuator's stamps."""

    def __init__(self, settings: EngagementSettings) -> None:
        self.settings = settings
        self.origin: int | None = None  # the stamp of the first engaged sample
        self.newest: int | None = None  # the newest stamp judged by :meth:`state`
        self._fastest: int | None = None  # the smallest arrival − stamp seen [ns]

    def age(self, t_ns: int, arrival_ns: int) -> float:
        """How much later [s] than the fastest sample seen the sample ``t_ns`` arrives.

        ``arrival_ns`` is the node's own steady clock; the clocks' offset cancels, so this
        holds for an actuator on another machine as well (over a short run).
        """
        delay = arrival_ns - t_ns
        if self._fastest is None or delay < self._fastest:
            self._fastest = delay
        return (delay - self._fastest) / NS_PER_S

    def late(self, t_ns: int, arrival_ns: int) -> bool:
        """True when the sample is too late to be answered (see ``max_sample_age``)."""
        return self.age(t_ns, arrival_ns) > self.settings.max_sample_age

    def refusal(self, settings: EngagementSettings) -> str | None:
        """Why ``settings`` cannot be taken now: an ``engage_stamp`` this node has already
        seen a sample at or after (it would engage late, at another sample than its peers);
        None when it can."""
        stamp = settings.engage_stamp
        if stamp == self.settings.engage_stamp or stamp < 0 or self.newest is None:
            return None
        if stamp <= self.newest:
            return (
                f'engage_stamp {stamp} ns has passed: the newest sample here is {self.newest} '
                'ns (ask again with a later stamp)'
            )
        return None

    def set(self, settings: EngagementSettings) -> None:
        """New settings (a new ``engage_stamp``: engage again at that stamp)."""
        if settings.engage_stamp != self.settings.engage_stamp:
            self.origin = None
        self.settings = settings

    def state(self, t_ns: int) -> str:
        """What the node does at the sample stamped ``t_ns``."""
        s = self.settings
        self.newest = t_ns
        if s.engage_stamp < 0 or (self.origin is None and t_ns < s.engage_stamp):
            return STANDBY
        if self.origin is None:
            return ENGAGED  # the caller engages (and sets the origin) at this sample
        if s.duration <= 0.0:
            return ENGAGED
        elapsed = (t_ns - self.origin) / NS_PER_S
        if elapsed < s.duration:
            return ENGAGED
        return STOPPING if elapsed < s.duration + s.stop_ramp else STOPPED

    def engaging(self, t_ns: int) -> bool:
        """True at the first engaged sample (and records it as the origin)."""
        if self.origin is None and self.state(t_ns) == ENGAGED:
            self.origin = t_ns
            return True
        return False

    def run_time(self, t_ns: int) -> float:
        """Time [s] since engagement (the scenario's time)."""
        return 0.0 if self.origin is None else (t_ns - self.origin) / NS_PER_S

    def ramp(self, t_ns: int) -> float:
        """The factor on the command while stopping: 1 → 0 over ``stop_ramp``."""
        s = self.settings
        left = s.duration + s.stop_ramp - self.run_time(t_ns)
        return min(1.0, max(0.0, left / s.stop_ramp))
