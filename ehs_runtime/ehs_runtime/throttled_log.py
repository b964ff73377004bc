# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""A log throttle that costs nothing when it suppresses, for messages a loop may raise
every sample.

rclpy's ``logger.error(msg, throttle_duration_sec=…)`` looks up the caller's frame with
``inspect`` on every call, also when it then suppresses the message, which can take longer than
a control period (docs/performance.md). A node that logged an incomplete sample with it every
period spent more time in the logger than in its loop, fell further behind and logged more (the
real-time runs of docs/realtime.md). :class:`ThrottledLog` decides on the steady clock *before*
calling the logger, so a suppressed message costs one ``time.monotonic`` call; the next message
it lets through says how many it suppressed.
"""

from __future__ import annotations

import time
from typing import Any

__all__ = ['ThrottledLog']


class ThrottledLog:
    """At most one message per ``period`` [s] (steady clock) through ``logger``.

    Parameters
    ----------
    logger : an rclpy logger (anything with ``info``, ``warning`` and ``error``).
    period : the shortest time [s] between two messages that reach the logger.
    """

    def __init__(self, logger: Any, period: float = 1.0) -> None:
        if not period > 0.0:
            raise ValueError(f'period must be > 0 s, got {period}')
        self._logger = logger
        self._period = period
        self._next = -float('inf')
        #: Messages suppressed since the last one that went through.
        self.suppressed = 0

    def _due(self) -> bool:
        now = time.monotonic()
        if now < self._next:
            self.suppressed += 1
            return False
        self._next = now + self._period
        return True

    def _tail(self) -> str:
        n, self.suppressed = self.suppressed, 0
        return f' ({n} more suppressed since the previous message)' if n else ''

    def info(self, message: str) -> None:
        if self._due():
            self._logger.info(message + self._tail())

    def warning(self, message: str) -> None:
        if self._due():
            self._logger.warning(message + self._tail())

    def error(self, message: str) -> None:
        if self._due():
            self._logger.error(message + self._tail())
