# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Which of the board's sensor frames are new (ROS-free): the bookkeeping of
:class:`~ehs_hardware.board.link.BoardLink` over the frames that decoded.

A frame is new when it is of the current boot and newer than the newest one taken; every
other case is counted in the link's :class:`~ehs_hardware.board.link.LinkCounters`
(duplicates, reordered, lost, reboots, stale boots), and the board's own counters in the
frames are summed over boots (commands rejected; version 2: claims refused, unauthenticated
datagrams, with the latest intruder's address).
"""

from __future__ import annotations

import time
from collections import OrderedDict, deque
from typing import TYPE_CHECKING

from ehs_hardware.board.protocol import COUNTER_MODULUS, SensorFrame, seq_add, seq_diff

if TYPE_CHECKING:
    from ehs_hardware.board.link import LinkCounters

__all__ = ['FrameTracker']


class FrameTracker:
    """The newest frame taken and what came around it.

    Parameters
    ----------
    counters : the link's counters (incremented here).
    reorder_window : a sequence this far behind the newest is a reboot, not a late frame.
    """

    def __init__(self, counters: LinkCounters, reorder_window: int) -> None:
        self.counters = counters
        self.reorder_window = reorder_window
        self.last: SensorFrame | None = None
        self.last_received_ns: int | None = None  # host monotonic time of the last new frame
        #: ``'HOST:PORT'`` of the latest intruder the board reported (None: none).
        self.intruder: str | None = None
        self._missing: OrderedDict[int, None] = OrderedDict()
        self._retired: deque[int] = deque(maxlen=8)  # boot ids left behind

    def accept(self, f: SensorFrame) -> bool:
        """Whether ``f`` is new (then it is the newest taken); counts it either way."""
        c = self.counters
        last = self.last
        if last is not None and f.boot_id == last.boot_id:
            d = seq_diff(f.seq, last.seq)
            if d == 0:
                c.duplicates += 1
                return False
            if -self.reorder_window <= d < 0:
                c.reordered += 1
                if self._missing.pop(f.seq, 'absent') is None:
                    c.lost -= 1
                return False
            if d > 0 and f.board_time_us > last.board_time_us:
                self._note_gap(last.seq, d)
                self._note_board_counters(f, last)
                return self._take(f)
        if last is not None:
            if f.boot_id != last.boot_id and f.boot_id in self._retired:
                c.stale_boot += 1
                return False
            c.reboots += 1  # new boot id, sequence reset or board time gone back
            if f.boot_id != last.boot_id:
                self._retired.append(last.boot_id)
            self._missing.clear()
        self._note_board_counters(f, None)
        return self._take(f)

    def _take(self, f: SensorFrame) -> bool:
        self.last = f
        self.last_received_ns = time.monotonic_ns()
        self.counters.frames += 1
        return True

    def _note_gap(self, last_seq: int, d: int) -> None:
        if d <= 1:
            return
        self.counters.lost += d - 1
        for i in range(1, min(d, self.reorder_window + 1)):
            self._missing[seq_add(last_seq, i)] = None
        while len(self._missing) > self.reorder_window:
            self._missing.popitem(last=False)

    def _note_board_counters(self, f: SensorFrame, last: SensorFrame | None) -> None:
        c = self.counters
        if last is not None:
            c.board_commands_rejected += (
                f.commands_rejected - last.commands_rejected
            ) % COUNTER_MODULUS
            c.board_claims_refused += (f.claims_refused - last.claims_refused) % COUNTER_MODULUS
            c.board_unauthenticated += (f.unauthenticated - last.unauthenticated) % COUNTER_MODULUS
        else:
            c.board_commands_rejected += f.commands_rejected
            c.board_claims_refused += f.claims_refused
            c.board_unauthenticated += f.unauthenticated
        if f.intruder_port:
            self.intruder = f.intruder
