# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The exact-stamp join of the loop nodes: the parts of one sample, matched by t_k.

Every message of the loop carries the stamp t_k of the sample it belongs to (integer ns,
docs/topic_contract.md), so a node that needs several inputs for one sample (the estimator:
encoder, both pressures and the command applied from t_(k-1); the controller: estimate and
reference) collects them per stamp and steps once they are all there. No interpolation, no
"latest value": a sample is used whole or not at all.

ROS-free and allocation-light: it runs once per message at the loop rate.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

__all__ = ['StampJoin']

_NAN = math.nan

#: Called with (stamp, record) for each incomplete sample given up; ``record[-1]`` is the
#: bit mask of the parts it had.
DropHandler = Callable[[int, list[Any]], None]


class StampJoin:
    """Collect ``parts`` values per stamp; hand a sample over when it has the parts it needs.

    Parameters
    ----------
    parts : number of parts of a sample (part ``i`` is bit ``1 << i`` of the mask).
    capacity : pending samples beyond which the older half is given up (an input stream
        stopped); make it larger than any burst the middleware can deliver.
    on_drop : told of every incomplete sample given up (``None``: only counted).

    A record is ``[value_0, …, value_(parts-1), mask]``; missing values are NaN.

    Attributes
    ----------
    last : stamp of the last sample the node used (set by the node with :meth:`used`);
        a part for it or an earlier stamp is stale.
    stale : parts refused as stale.
    duplicates : parts that arrived twice for one stamp (the later value is kept).
    dropped : incomplete samples given up.
    """

    __slots__ = (
        '_on_drop',
        'capacity',
        'dropped',
        'duplicates',
        'last',
        'parts',
        'pending',
        'stale',
    )

    def __init__(self, parts: int, capacity: int, on_drop: DropHandler | None = None) -> None:
        if parts < 1 or capacity < 1:
            raise ValueError('a join needs at least one part and a capacity of at least 1')
        self.parts = parts
        self.capacity = capacity
        self.pending: dict[int, list[Any]] = {}
        self.last: int | None = None
        self.stale = 0
        self.duplicates = 0
        self.dropped = 0
        self._on_drop = on_drop

    def put(self, t: int, index: int, value: Any) -> list[Any] | None:
        """Store part ``index`` of sample ``t``; its record, or ``None`` when ``t`` is stale."""
        last = self.last
        if last is not None and t <= last:
            self.stale += 1
            return None
        pending = self.pending
        rec = pending.get(t)
        bit = 1 << index
        if rec is None:
            rec = [_NAN] * self.parts
            rec.append(0)
            pending[t] = rec
            if len(pending) > self.capacity:
                self.drop_older(sorted(pending)[len(pending) // 2])
        elif rec[-1] & bit:
            self.duplicates += 1
        rec[index] = value
        rec[-1] |= bit
        return rec

    def has(self, t: int, need: int) -> bool:
        """Whether sample ``t`` holds every part of the mask ``need``."""
        rec = self.pending.get(t)
        return rec is not None and rec[-1] & need == need

    def take(self, t: int) -> list[Any]:
        """Remove and return the record of ``t``, and give up the incomplete ones before it."""
        rec = self.pending.pop(t)
        if self.pending:
            self.drop_older(t)
        return rec

    def used(self, t: int) -> None:
        """The node used sample ``t``: parts for it or earlier stamps are stale from now on."""
        self.last = t

    def drop_older(self, t: int) -> None:
        """Give up the samples before ``t`` (they can never be complete any more)."""
        pending = self.pending
        for s in sorted(s for s in pending if s < t):
            rec = pending.pop(s)
            self.dropped += 1
            if self._on_drop is not None:
                self._on_drop(s, rec)
