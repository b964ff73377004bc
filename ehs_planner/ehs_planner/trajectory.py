# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""A joint trajectory as a planner reference (trajectory_msgs/JointTrajectory in, docs/spec.md
§3.5): knots of position, optional velocity and acceleration, interpolated as the message says.

The points' ``time_from_start`` count from the trajectory's start ``t0`` (on the run's time
base: the reference time of the planner). The trajectory begins at the reference's value at
``t0`` (the knot at ``t0``, its velocity and acceleration too), so the planner sees no jump
that the message did not ask for, and it holds the last point's position after it. Between
knots, per segment of length ``h``:

- positions only: linear (``ṙ`` the segment's slope, ``r̈ = 0``);
- positions and velocities: the cubic Hermite polynomial through both ends' ``(r, ṙ)``;
- positions, velocities and accelerations: the quintic through both ends' ``(r, ṙ, r̈)``.

:func:`trajectory_reference` refuses, with the reason (:class:`TrajectoryError`), what must
never reach the valve: no points, a value that is not finite, velocities or accelerations for
some points only, times that do not increase, a position outside the travel, and a segment
whose velocity or acceleration leaves the planner's bounds (sampled at 64 points a segment).
Nothing is clipped.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

from ehs_planner.references import ReferencePoint

__all__ = ['TrajectoryError', 'TrajectoryPoint', 'TrajectoryReference', 'trajectory_reference']

#: Points per segment at which the bounds are checked (and the ends).
_CHECKS = 64


class TrajectoryError(ValueError):
    """Why a trajectory is refused (one line, for the log and the sender)."""


@dataclass(frozen=True, slots=True)
class TrajectoryPoint:
    """One point: ``time`` after the start [s], position [rad], optional ṙ [rad/s], r̈ [rad/s²]."""

    time: float
    position: float
    velocity: float | None = None
    acceleration: float | None = None


def _coefficients(h: float, a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, ...]:
    """Polynomial coefficients ``c0 … cn`` in ``τ ∈ [0, h]`` through both ends ``a``, ``b``
    (``(r,)``: linear; ``(r, ṙ)``: cubic Hermite; ``(r, ṙ, r̈)``: quintic Hermite)."""
    dp = b[0] - a[0]
    if len(a) == 1:
        return a[0], dp / h
    if len(a) == 2:
        v0, v1 = a[1], b[1]
        return a[0], v0, (3.0 * dp - (2.0 * v0 + v1) * h) / h**2, ((v0 + v1) * h - 2.0 * dp) / h**3
    v0, v1, a0, a1 = a[1], b[1], a[2], b[2]
    c3 = (20.0 * dp - (8.0 * v1 + 12.0 * v0) * h - (3.0 * a0 - a1) * h**2) / (2.0 * h**3)
    c4 = (-30.0 * dp + (14.0 * v1 + 16.0 * v0) * h + (3.0 * a0 - 2.0 * a1) * h**2) / (2.0 * h**4)
    c5 = (12.0 * dp - 6.0 * (v1 + v0) * h - (a0 - a1) * h**2) / (2.0 * h**5)
    return a[0], v0, 0.5 * a0, c3, c4, c5


def _evaluate(c: tuple[float, ...], tau: float) -> ReferencePoint:
    """``(r, ṙ, r̈)`` of the polynomial ``c`` at ``τ`` (Horner)."""
    r = dr = ddr = 0.0
    for i in range(len(c) - 1, -1, -1):
        ddr = ddr * tau + 2.0 * dr
        dr = dr * tau + r
        r = r * tau + c[i]
    return ReferencePoint(r, dr, ddr)


class TrajectoryReference:
    """The interpolated trajectory (module docstring): ``at(t)`` for the planner.

    Attributes
    ----------
    start, end : the reference times of the first and the last knot [s].
    order : 1 (linear), 3 (cubic) or 5 (quintic).

    From the last knot's time on it holds that knot's position (ṙ = r̈ = 0).
    """

    def __init__(self, times: Sequence[float], knots: Sequence[tuple[float, ...]]) -> None:
        self._times = list(times)
        self._knots = [tuple(k) for k in knots]
        self._segments = [
            _coefficients(t1 - t0, a, b)
            for t0, t1, a, b in zip(times, times[1:], knots, knots[1:], strict=False)
        ]
        self.start, self.end = self._times[0], self._times[-1]
        self.order = 2 * len(self._knots[0]) - 1

    @property
    def times(self) -> list[float]:
        """The knots' reference times [s] (the start's first)."""
        return list(self._times)

    def at(self, t: float) -> ReferencePoint:
        """``(r, ṙ, r̈)`` at ``t``: the first knot before the start, the last position after
        the end."""
        if t >= self.end:
            return ReferencePoint(self._knots[-1][0], 0.0, 0.0)
        if t < self.start:
            t = self.start
        i = bisect.bisect_right(self._times, t) - 1
        point = _evaluate(self._segments[i], t - self._times[i])
        return point if self.order > 1 else ReferencePoint(point.position, point.velocity, 0.0)

    def progress(self, t: float) -> float:
        """The share of the trajectory's time passed at ``t`` (0 before, 1 after)."""
        span = self.end - self.start
        return min(1.0, max(0.0, (t - self.start) / span)) if span > 0 else 1.0

    def __repr__(self) -> str:
        return (
            f'TrajectoryReference({len(self._times) - 1} points, order {self.order}, '
            f't = {self.start:g} … {self.end:g} s)'
        )


def _knot_values(points: Sequence[TrajectoryPoint]) -> int:
    """1, 2 or 3: the values every point has (position; velocity; acceleration)."""
    has_v = [p.velocity is not None for p in points]
    has_a = [p.acceleration is not None for p in points]
    if any(has_v) and not all(has_v):
        raise TrajectoryError('velocities are given for some points only')
    if any(has_a) and not all(has_a):
        raise TrajectoryError('accelerations are given for some points only')
    if all(has_a) and not all(has_v):
        raise TrajectoryError('accelerations need velocities')
    return 3 if all(has_a) else 2 if all(has_v) else 1


def _check_points(points: Sequence[TrajectoryPoint], travel: tuple[float, float]) -> None:
    previous = 0.0
    for i, p in enumerate(points):
        values = (p.time, p.position, p.velocity or 0.0, p.acceleration or 0.0)
        if not all(math.isfinite(v) for v in values):
            raise TrajectoryError(f'point {i}: a value is not finite: {p}')
        if p.time <= previous if i else p.time < 0.0:
            raise TrajectoryError(
                f'point {i}: time_from_start {p.time:g} s does not increase (previous '
                f'{previous:g} s)'
            )
        if not travel[0] <= p.position <= travel[1]:
            raise TrajectoryError(
                f'point {i}: position {p.position:g} rad outside the travel '
                f'[{travel[0]:g}, {travel[1]:g}] rad'
            )
        previous = p.time


def _check_bounds(
    ref: TrajectoryReference,
    first: int,
    travel: tuple[float, float],
    velocity: tuple[float, float],
    acceleration: tuple[float, float],
) -> None:
    """Refuse a segment that leaves the travel or the planner's bounds between its knots
    (the segment ``i`` ends at point ``first + i``)."""
    times = ref.times
    for i, (t0, t1) in enumerate(itertools.pairwise(times)):
        for j in range(_CHECKS + 1):
            r, dr, ddr = ref.at(t0 + (t1 - t0) * j / _CHECKS if j < _CHECKS else t1 - 1e-12)
            where = f'the segment to point {first + i} (t = {t1 - times[0]:g} s)'
            if not travel[0] <= r <= travel[1]:
                raise TrajectoryError(f'{where} reaches {r:.4g} rad, outside the travel')
            if not velocity[0] <= dr <= velocity[1]:
                raise TrajectoryError(
                    f"{where} needs {dr:.4g} rad/s, beyond the planner's bounds "
                    f'[{velocity[0]:g}, {velocity[1]:g}] rad/s'
                )
            if ref.order > 1 and not acceleration[0] <= ddr <= acceleration[1]:
                raise TrajectoryError(
                    f"{where} needs {ddr:.4g} rad/s², beyond the planner's bounds "
                    f'[{acceleration[0]:g}, {acceleration[1]:g}] rad/s²'
                )


def trajectory_reference(
    points: Sequence[TrajectoryPoint],
    start: float,
    initial: ReferencePoint,
    *,
    travel: tuple[float, float],
    velocity: tuple[float, float],
    acceleration: tuple[float, float],
) -> TrajectoryReference:
    """The reference of ``points`` starting at reference time ``start`` from ``initial`` (the
    reference's value there), checked against ``travel`` [rad] and the planner's
    ``velocity`` [rad/s] and ``acceleration`` [rad/s²] bounds (``(min, max)`` each).

    Raises
    ------
    TrajectoryError
        With the reason (module docstring).
    """
    if not points:
        raise TrajectoryError('no points')
    n = _knot_values(points)
    _check_points(points, travel)
    first = [(initial.position, initial.velocity, initial.acceleration)[:n]]
    knots = first + [(p.position, p.velocity or 0.0, p.acceleration or 0.0)[:n] for p in points]
    times = [start] + [start + p.time for p in points]
    if points[0].time == 0.0:  # the first point is the start: it replaces the current value
        knots, times = knots[1:], times[1:]  # (a jump, which the planner smooths)
    ref = TrajectoryReference(times, knots)
    _check_bounds(ref, 1 if points[0].time == 0.0 else 0, travel, velocity, acceleration)
    return ref
