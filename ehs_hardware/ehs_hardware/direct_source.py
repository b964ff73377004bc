# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""An actuator as the source of a direct loop (:class:`~ehs_runtime.direct_loop.DirectLoop`):
the composed real-time process reads the board through it, in its one thread."""

from __future__ import annotations

from collections.abc import Callable

from ehs_hardware.actuator import Actuator

__all__ = ['ActuatorSource']


class ActuatorSource:
    """:class:`~ehs_runtime.direct_loop.DirectSource` over an :class:`Actuator` built with
    ``driven=True``."""

    def __init__(self, actuator: Actuator) -> None:
        self.actuator = actuator
        self.period = actuator.backend.period

    def read_direct(self, timeout: float) -> bool:
        """Wait up to ``timeout`` [s] for new samples and answer them; whether any came."""
        return self.actuator.read_direct(timeout)

    @property
    def newest_received_ns(self) -> int | None:
        """When the newest sample's frame arrived (``time.monotonic_ns()``)."""
        newest = self.actuator.newest
        return None if newest is None else newest.received_ns

    @property
    def armed(self) -> bool:
        return self.actuator.supervisor.armed

    def attach_timing(self, timing: Callable[[], dict[str, object]]) -> None:
        self.actuator.attach_timing(timing)
