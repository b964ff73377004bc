# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Sample time as integer nanoseconds: the one helper every stamp comes from (docs/spec.md §6).

Sample ``k`` is at ``t_k = k·T``. Times are never accumulated in floats: the offline
simulator and every node compute ``t_k`` from ``k`` with the same two functions, so their
numbers agree bit for bit. A recorded run is aligned the same way: :func:`aligned_stamps`
keeps the samples every signal holds (joined by header stamp), :func:`stamp_time` gives
their times, equal to the offline simulator's ``t_k`` bit for bit.
"""

from __future__ import annotations

from collections.abc import Collection

__all__ = [
    'NS_PER_S',
    'SampledRun',
    'aligned_stamps',
    'period_ns',
    'sample_index',
    'sample_ns',
    'sample_time',
    'stamp_time',
]

NS_PER_S = 1_000_000_000


def period_ns(period_s: float) -> int:
    """A control period [s] as integer nanoseconds (must be a whole number of ns)."""
    ns = round(period_s * NS_PER_S)
    if ns <= 0 or abs(ns - period_s * NS_PER_S) > 1e-3:
        raise ValueError(f'period {period_s!r} s is not a positive whole number of nanoseconds')
    return ns


def sample_ns(k: int, period: int) -> int:
    """``t_k`` [ns] of sample ``k`` for a period of ``period`` ns."""
    return k * period


def sample_time(k: int, period: int) -> float:
    """``t_k`` [s] of sample ``k`` for a period of ``period`` ns."""
    return stamp_time(k * period)


def stamp_time(t_ns: int) -> float:
    """The time [s] of a stamp [ns] (for ``t_ns = k·T``: what :func:`sample_time` gives)."""
    return t_ns / NS_PER_S


def aligned_stamps(*series: Collection[int]) -> list[int]:
    """The stamps [ns] present in every one of ``series``, ascending.

    The samples of a recorded run that hold every signal: messages of one sample are joined
    by their header stamp (docs/spec.md §6), never by arrival order.
    """
    if not series:
        return []
    common = set(series[0]).intersection(*series[1:])
    return sorted(common)


def sample_index(t_ns: int, period: int) -> int:
    """The sample index of a stamp [ns] (which must lie on the sample grid)."""
    k, rest = divmod(t_ns, period)
    if rest:
        raise ValueError(f'stamp {t_ns} ns is not on the {period} ns sample grid')
    return k


class SampledRun:
    """Mixin of the settings that have a ``period`` [s] and a ``duration`` [s] (a run)."""

    period: float
    duration: float

    @property
    def period_ns(self) -> int:
        """The control period T [ns]."""
        return period_ns(self.period)

    @property
    def samples(self) -> int:
        """Samples k = 0 … samples − 1 of the run (0 for an unbounded one)."""
        return round(self.duration / self.period)
