# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The emulated board's sensor-frame uplink: the peer (the board's owner), the fault
injection on the way out (:class:`~ehs_plant.emulator.faults.FaultPlan`: silence, frozen
frames, drops, corruption, delays, duplicates), the frames held back by a delay, and the
answers to claims (sent to their sender, without fault injection)."""

from __future__ import annotations

import heapq
import random
import socket
import time

from ehs_plant.emulator.faults import FaultPlan

__all__ = ['Uplink']


class Uplink:
    """Sends the board's frames to its peer, through the fault injection.

    ``counts`` is the board's counter table (the uplink's counters are incremented in it);
    ``rng`` the fault plan's random stream, shared with the board's other injected faults.
    """

    def __init__(
        self,
        sock: socket.socket,
        faults: FaultPlan,
        rng: random.Random,
        counts: dict[str, int],
    ) -> None:
        self.sock = sock
        self.faults = faults
        self.rng = rng
        self.counts = counts
        self.peer: tuple[str, int] | None = None
        self.delayed: list[tuple[int, int, bytes]] = []
        self.last_bytes: bytes | None = None

    def reset(self) -> None:
        """A reboot: no peer until the next claim, no frame to freeze on."""
        self.peer = None
        self.last_bytes = None

    def reply(self, data: bytes, addr: tuple[str, int]) -> None:
        """Answer a claim (accepted or refused) to its sender."""
        try:
            self.sock.sendto(data, addr)
            self.counts['replies_sent'] += 1
        except OSError:
            pass  # the claimer went away; it claims again

    def chance(self, percent: float) -> bool:
        """True with probability ``percent`` %."""
        return percent > 0.0 and self.rng.random() * 100.0 < percent

    def send(self, data: bytes) -> None:
        if self.peer is None:
            return
        try:
            self.sock.sendto(data, self.peer)
            self.counts['frames_sent'] += 1
        except OSError:
            pass  # the peer went away: keep sampling, the next HELLO brings it back

    def next_delayed_ns(self) -> int | None:
        """When the earliest delayed frame is due (None: none is held)."""
        return self.delayed[0][0] if self.delayed else None

    def flush_delayed(self, now_ns: int) -> None:
        """Send the delayed frames due by ``now_ns``."""
        while self.delayed and self.delayed[0][0] <= now_ns:
            _, _, data = heapq.heappop(self.delayed)
            self.send(data)

    def emit(self, data: bytes | None, wall_s: float) -> bool:
        """Send one new sensor frame through the fault injection; whether it went out
        (``data`` None: there is no owner to encode it for)."""
        f = self.faults
        if f.silent(wall_s):
            self.counts['silent'] += 1
            return False
        if f.frozen(wall_s) and self.last_bytes is not None:
            self.counts['frozen_resends'] += 1
            self.send(self.last_bytes)
            return False
        if data is None:
            self.counts['no_peer'] += 1
            return False
        self.last_bytes = data
        if self.peer is None:
            self.counts['no_peer'] += 1
            return False
        if self.chance(f.drop):
            self.counts['dropped'] += 1
            return False
        if self.chance(f.corrupt):
            self.counts['corrupted'] += 1
            i = 8 + self.rng.randrange(len(data) - 12)
            data = data[:i] + bytes([data[i] ^ 0x5A]) + data[i + 1 :]
        if self.chance(f.delay):
            self.counts['delayed'] += 1
            due = time.monotonic_ns() + round(f.delay_ms * 1e6)
            heapq.heappush(self.delayed, (due, self.counts['delayed'], data))
            return True
        self.send(data)
        if self.chance(f.duplicate):
            self.counts['duplicated'] += 1
            self.send(data)
        return True
