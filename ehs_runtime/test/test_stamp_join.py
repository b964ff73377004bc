# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The exact-stamp join: whole samples or nothing, stale and duplicate parts counted."""

from __future__ import annotations

import math

from ehs_runtime.stamp_join import StampJoin

T = 1_000_000  # 1 ms in ns


def test_a_sample_is_handed_over_only_with_all_its_parts_in_any_order() -> None:
    join = StampJoin(3, capacity=100)
    assert join.put(5 * T, 2, 0.5)[-1] == 0b100
    assert not join.has(5 * T, 0b111)
    join.put(5 * T, 0, 0.1)
    rec = join.put(5 * T, 1, 0.2)
    assert join.has(5 * T, 0b111)
    assert rec[:3] == [0.1, 0.2, 0.5]
    assert join.take(5 * T) is rec
    assert join.pending == {}


def test_missing_parts_are_nan_and_a_partial_mask_can_be_enough() -> None:
    join = StampJoin(4, capacity=100)
    rec = join.put(0, 0, 1.0)
    join.put(0, 1, 2.0)
    join.put(0, 2, 3.0)
    assert join.has(0, 0b0111)
    assert not join.has(0, 0b1111)
    assert math.isnan(rec[3])


def test_parts_for_used_or_older_samples_are_stale() -> None:
    join = StampJoin(2, capacity=100)
    join.put(3 * T, 0, 1.0)
    join.put(3 * T, 1, 1.0)
    join.take(3 * T)
    join.used(3 * T)
    assert join.put(3 * T, 0, 9.0) is None
    assert join.put(2 * T, 1, 9.0) is None
    assert join.stale == 2
    assert join.pending == {}
    assert join.put(4 * T, 0, 1.0) is not None


def test_a_duplicate_part_is_counted_and_the_later_value_kept() -> None:
    join = StampJoin(2, capacity=100)
    join.put(T, 0, 1.0)
    rec = join.put(T, 0, 2.0)
    assert join.duplicates == 1
    assert rec[0] == 2.0


def test_taking_a_sample_gives_up_the_incomplete_earlier_ones() -> None:
    dropped: list[tuple[int, int]] = []
    join = StampJoin(2, capacity=100, on_drop=lambda s, rec: dropped.append((s, rec[-1])))
    join.put(1 * T, 0, 1.0)  # never completed
    join.put(2 * T, 1, 1.0)  # never completed
    join.put(4 * T, 0, 1.0)  # later than the one taken: kept
    join.put(3 * T, 0, 1.0)
    join.put(3 * T, 1, 1.0)
    join.take(3 * T)
    assert dropped == [(1 * T, 0b01), (2 * T, 0b10)]
    assert join.dropped == 2
    assert list(join.pending) == [4 * T]


def test_a_stopped_input_stream_cannot_grow_the_buffer_beyond_its_capacity() -> None:
    join = StampJoin(2, capacity=10)
    for k in range(1000):
        join.put(k * T, 0, float(k))  # part 1 never arrives
        assert len(join.pending) <= 10
    assert join.dropped + len(join.pending) == 1000
    assert max(join.pending) == 999 * T  # the newest are kept
