# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""How an actuator's sensor samples reach the spin thread of its host node.

One of three ways:

- ``thread``: a reader thread blocks on :meth:`~ehs_hardware.backend.ActuatorBackend.read`,
  queues each new sample in :attr:`SampleReader.inbox` and wakes the spin thread (a guard
  condition);
- ``polled`` (a backend whose read does not block on I/O): a steady timer at the backend's
  period reads it in the spin thread itself;
- ``driven``: nothing of its own; the process's loop calls :meth:`SampleReader.read_driven`,
  which waits on the backend and hands the new samples on in that thread
  (:class:`~ehs_runtime.direct_loop.DirectLoop`: no thread hand-over, no wait set on the
  path).
"""

from __future__ import annotations

import collections
import threading
from collections.abc import Callable

from rclpy.node import Node

from ehs_hardware.backend import ActuatorBackend, SensorReading
from ehs_runtime.spinner import steady_clock

__all__ = ['MODES', 'READ_TIMEOUT', 'SampleReader']

#: How samples reach the host (see the module doc).
MODES = ('thread', 'polled', 'driven')

READ_TIMEOUT = 0.05  # [s] the reader thread's wait, so it sees a stop within this


class SampleReader:
    """Reads ``backend`` for the host ``node``.

    Parameters
    ----------
    on_samples : called in the spin thread when the reader thread has queued samples (and
        by :meth:`read_driven` once it has).
    on_sample : polled: called in the spin thread with each sample read.
    mode : ``thread``, ``polled`` or ``driven`` (see the module doc).
    """

    def __init__(
        self,
        node: Node,
        backend: ActuatorBackend,
        on_samples: Callable[[], None],
        on_sample: Callable[[SensorReading], None],
        mode: str = 'thread',
    ) -> None:
        if mode not in MODES:
            raise ValueError(f'mode must be one of {", ".join(MODES)}, got {mode!r}')
        self.node = node
        self.backend = backend
        self.inbox: collections.deque[SensorReading] = collections.deque()
        self.mode = mode
        self._on_sample = on_sample
        self._on_samples = on_samples
        self._wake = node.create_guard_condition(on_samples)
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self._read_loop, name='actuator-reader', daemon=True
        )

    @property
    def alive(self) -> bool:
        """The reader thread runs."""
        return self._thread.is_alive()

    def start(self) -> None:
        """Start reading (the backend is open; ``driven``: nothing to start)."""
        if self.mode == 'driven':
            return
        if self.mode == 'polled':
            # sample 0 first (the backend's clock starts there), then the timer, whose ticks
            # then fall just after each due time
            self._poll()
            self._poll_timer = self.node.create_timer(
                self.backend.period, self._poll, clock=steady_clock()
            )
        else:
            self._thread.start()

    def stop(self) -> None:
        """Stop the reader thread (waits for it, bounded)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0 * READ_TIMEOUT + 1.0)

    def read_driven(self, timeout: float) -> bool:
        """``driven``: wait up to ``timeout`` [s] for new samples, queue them all and hand
        them on (``on_samples``) in this thread; whether any came."""
        readings = self.backend.read_all(timeout)
        if not readings or not self.node.context.ok():
            return False
        self.inbox.extend(readings)
        self._on_samples()
        return True

    def _poll(self) -> None:
        reading = self.backend.read(0.0)
        if reading is not None and self.node.context.ok():
            self._on_sample(reading)

    def _read_loop(self) -> None:
        backend, inbox, stop, wake = self.backend, self.inbox, self._stop, self._wake
        while not stop.is_set():
            try:
                reading = backend.read(READ_TIMEOUT)
            except (OSError, RuntimeError):
                if stop.is_set():
                    return
                raise
            if reading is not None:
                inbox.append(reading)
                wake.trigger()
