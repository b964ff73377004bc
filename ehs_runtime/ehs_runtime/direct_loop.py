# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The composed real-time loop as direct calls: read → update → write, one thread.

What ros2_control's controller manager does for C++ controllers, for the composed real-time
process with the valve driver (``ehs_launch --realtime --compose`` on a board, the emulated
one included; docs/realtime.md). Each turn of :meth:`DirectLoop.run`:

1. **read**: the actuator waits on its backend (the board's UDP socket) for new samples,
   in this thread (:meth:`DirectSource.read_direct`; no reader thread, no guard condition, no
   rcl wait on the path), and publishes them;
2. **update**: the :class:`~ehs_runtime.intra_process.IntraProcessBus` hands the sample's
   messages to the estimator, the planner and the controller, in publication order, as
   direct callbacks (no DDS between them);
3. **write**: the controller's command reaches the actuator, which judges it (every check
   of docs/hardware.md §5) and writes it to the board;
4. **off the path**, after the write: the sample's DDS publications for tools go out (the
   recorder's feed always gets every message; beside a feed, a turn that is already later
   than :data:`SKIP_AFTER` of the period since the frame arrived skips the tools' DDS
   publications and counts them, as realtime_tools' RealtimePublisher skips a busy
   publisher; without a feed they are the record and always go), the feed's batch when
   due, then one non-blocking turn of the
   :class:`~ehs_runtime.spinner.Spinner`: timers (the actuator's watchdog, stale-sensor
   and link-loss checks every 5 ms), services (``valve/arm``, parameters), diagnostics and
   whatever other processes sent.

The read waits at most :data:`READ_TIMEOUT`, so the timers run while the board is silent:
link loss and the watchdog still trip.

The loop times itself while the actuator is armed (:meth:`DirectLoop.timing`): the path
(frame received → command written, the host's part of the latency) and the busy time (frame
received → the turn's work done), both per sample as p50/p99/max [µs], and the samples whose
tool publications were skipped. The actuator reports them on its /diagnostics.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

__all__ = ['READ_TIMEOUT', 'SKIP_AFTER', 'DirectLoop', 'DirectSource', 'Histogram']

#: The longest wait [s] for a sample before the timers and services get a turn.
READ_TIMEOUT = 0.002
#: A turn later than this fraction of the period (frame received → command written) skips
#: the sample's DDS publications for tools: the next frame is due.
SKIP_AFTER = 0.5


class DirectSource(Protocol):
    """What a :class:`DirectLoop` drives: the actuator of the process."""

    period: float

    def read_direct(self, timeout: float) -> bool:
        """Wait up to ``timeout`` [s] for new samples and answer them; whether any came."""
        ...

    @property
    def newest_received_ns(self) -> int | None:
        """``time.monotonic_ns()`` when the newest sample's frame arrived."""
        ...

    @property
    def armed(self) -> bool: ...

    def attach_timing(self, timing: Callable[[], dict[str, Any]]) -> None:
        """Report ``timing()`` with the source's diagnostics."""
        ...


class Histogram:
    """Durations in 1 µs bins up to ``limit_us`` (beyond: the last bin); percentiles."""

    def __init__(self, limit_us: int = 20_000) -> None:
        self.counts = np.zeros(limit_us + 1, dtype=np.int64)
        self.n = 0
        self.max_us = 0

    def add(self, ns: int) -> None:
        us = ns // 1000
        self.max_us = max(self.max_us, us)
        self.counts[min(max(us, 0), len(self.counts) - 1)] += 1
        self.n += 1

    def percentile(self, q: float) -> float | None:
        """The ``q``-th percentile [µs], the higher of two neighbours (a tail is not
        understated; None before the first sample)."""
        if self.n == 0:
            return None
        rank = math.ceil(q / 100.0 * (self.n - 1))
        return float(np.searchsorted(np.cumsum(self.counts), rank, side='right'))

    def summary(self, prefix: str) -> dict[str, Any]:
        return {
            f'{prefix}_p50_us': self.percentile(50.0),
            f'{prefix}_p99_us': self.percentile(99.0),
            f'{prefix}_max_us': self.max_us if self.n else None,
        }


class DirectLoop:
    """Runs ``spinner``'s nodes around ``source``'s samples (see the module doc).

    Parameters
    ----------
    spinner : the :class:`~ehs_runtime.spinner.Spinner` of the process's nodes, with the
        intra-process bus (and the record feed, if any).
    source : the actuator whose samples drive the loop.
    """

    def __init__(self, spinner: Any, source: DirectSource) -> None:
        if spinner.bus is None:
            raise ValueError('a direct loop needs the intra-process bus')
        self.spinner = spinner
        self.bus = spinner.bus
        self.feed = spinner.feed
        self.source = source
        self.path = Histogram()
        self.busy = Histogram()
        self.samples = 0
        self.skipped_samples = 0
        self._period_ns = round(source.period * 1e9)
        self._skip_after_ns = round(SKIP_AFTER * source.period * 1e9)
        self._was_armed = False
        source.attach_timing(self.timing)

    def run(self, until: Callable[[], bool]) -> None:
        """Turn until ``until()`` is true (or the context is shut down)."""
        while not until():
            self.turn()

    def turn(self) -> None:
        """One read → update → write, then the work off the path."""
        bus, source = self.bus, self.source
        bus.holding = True
        try:
            got = source.read_direct(READ_TIMEOUT)
            if got:
                bus.deliver(time.monotonic_ns() + self._period_ns)
            written = time.monotonic_ns()
            received = source.newest_received_ns if got else None
            # a late turn skips the tools' DDS publications, but only beside a record feed:
            # without one, they are the record
            skip = (
                received is not None
                and self.feed is not None
                and written - received > self._skip_after_ns
            )
            bus.flush(skip_dds=skip)
        finally:
            bus.holding = False
        if self.feed is not None:
            self.feed.tick()
        self.spinner.spin_once(0.0)
        if received is not None:
            self._note(received, written, time.monotonic_ns(), skip)

    def _note(self, received: int, written: int, done: int, skipped: bool) -> None:
        armed = self.source.armed
        if armed and not self._was_armed:  # a new engagement: time it afresh
            self.path, self.busy = Histogram(), Histogram()
            self.samples = self.skipped_samples = 0
        self._was_armed = armed
        if not armed:
            return
        self.samples += 1
        self.skipped_samples += skipped
        self.path.add(written - received)
        self.busy.add(done - received)

    def timing(self) -> dict[str, Any]:
        """The loop's timing while armed (the latest arming on): see the module doc."""
        return {
            'loop': 'direct',
            'loop_samples': self.samples,
            **self.path.summary('loop_path'),
            **self.busy.summary('loop_busy'),
            'loop_tool_skipped_samples': self.skipped_samples,
        }
