# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Trajectories as references (ehs_planner.trajectory) against closed forms: the quintic
through rest-to-rest knots is the minimum-jerk profile (mid-point velocity 15/8·Δp/h, no
acceleration there), the cubic Hermite's mid-point velocity is 3/2·Δp/h, linear segments
move at Δp/h; knots are met exactly; and every refusal names its reason."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from ehs_planner.references import ReferencePoint
from ehs_planner.trajectory import TrajectoryError, TrajectoryPoint, trajectory_reference
from ehs_planner.trajectory_message import points_of

BOUNDS = {'travel': (-math.pi, math.pi), 'velocity': (-2.0, 2.0), 'acceleration': (-40.0, 40.0)}
REST = ReferencePoint(0.1, 0.0, 0.0)


def _ref(points, start=5.0, initial=REST, **bounds):
    return trajectory_reference(points, start, initial, **{**BOUNDS, **bounds})


def test_quintic_rest_to_rest_is_the_minimum_jerk_profile() -> None:
    ref = _ref([TrajectoryPoint(2.0, 0.5, 0.0, 0.0)])
    assert ref.order == 5
    mid = ref.at(6.0)
    assert mid.position == pytest.approx(0.3, abs=1e-12)
    assert mid.velocity == pytest.approx(15.0 / 8.0 * 0.4 / 2.0, rel=1e-12)
    assert mid.acceleration == pytest.approx(0.0, abs=1e-12)
    assert ref.at(5.0) == pytest.approx((0.1, 0.0, 0.0), abs=1e-12)
    assert ref.at(7.0) == (0.5, 0.0, 0.0)  # held from the last knot on
    assert ref.at(4.0) == pytest.approx((0.1, 0.0, 0.0))  # before the start: its first knot


def test_quintic_meets_every_knot_with_its_velocity_and_acceleration() -> None:
    points = [TrajectoryPoint(1.0, 0.3, 0.2, -0.5), TrajectoryPoint(2.5, -0.2, -0.1, 0.4),
              TrajectoryPoint(4.0, 0.0, 0.0, 0.0)]  # fmt: skip
    ref = _ref(points)
    for p in points[:-1]:
        got = ref.at(5.0 + p.time)
        assert got == pytest.approx((p.position, p.velocity, p.acceleration), abs=1e-9)
    eps = 1e-6  # the derivatives are the position's
    for t in (5.3, 6.7, 8.1):
        assert ref.at(t).velocity == pytest.approx(
            (ref.at(t + eps).position - ref.at(t - eps).position) / (2 * eps), rel=1e-6
        )


def test_cubic_and_linear_segments() -> None:
    cubic = _ref([TrajectoryPoint(2.0, 0.5, 0.0)])
    assert cubic.order == 3
    assert cubic.at(6.0).velocity == pytest.approx(1.5 * 0.4 / 2.0, rel=1e-12)
    linear = _ref([TrajectoryPoint(2.0, 0.5), TrajectoryPoint(3.0, 0.3)])
    assert linear.order == 1
    assert linear.at(6.0) == pytest.approx((0.3, 0.2, 0.0))
    assert linear.at(7.5) == pytest.approx((0.4, -0.2, 0.0))
    assert linear.progress(6.5) == pytest.approx(0.5)


def test_a_point_at_the_start_replaces_the_current_value() -> None:
    ref = _ref([TrajectoryPoint(0.0, 0.4), TrajectoryPoint(1.0, 0.6)])
    assert ref.at(5.0).position == pytest.approx(0.4)  # a jump the planner smooths
    assert ref.at(5.5).position == pytest.approx(0.5)


@pytest.mark.parametrize(
    ('points', 'bounds', 'reason'),
    [
        ([], {}, 'no points'),
        ([TrajectoryPoint(1.0, math.nan)], {}, 'not finite'),
        ([TrajectoryPoint(1.0, 0.2), TrajectoryPoint(1.0, 0.3)], {}, 'does not increase'),
        ([TrajectoryPoint(-1.0, 0.2)], {}, 'does not increase'),
        ([TrajectoryPoint(1.0, 0.2, 0.0), TrajectoryPoint(2.0, 0.3)], {}, 'some points only'),
        ([TrajectoryPoint(1.0, 0.2, None, 1.0)], {}, 'accelerations need velocities'),
        ([TrajectoryPoint(1.0, 4.0)], {}, 'outside the travel'),
        ([TrajectoryPoint(0.1, 1.0)], {}, "beyond the planner's bounds"),
        ([TrajectoryPoint(0.5, 0.5, 0.0, 0.0)], {'acceleration': (-1.0, 1.0)}, 'rad/s²'),
        # knots inside the travel, a quintic between them that leaves it
        ([TrajectoryPoint(1.0, 3.0, 0.0, 50.0), TrajectoryPoint(2.0, 3.0, 0.0, 50.0)],
         {'velocity': (-9.0, 9.0), 'acceleration': (-200.0, 200.0)}, 'outside the travel'),
    ],
)  # fmt: skip
def test_what_is_refused_says_why(points, bounds, reason) -> None:
    with pytest.raises(TrajectoryError, match=reason):
        _ref(points, **bounds)


def _message(names, points, stamp_ns=0):
    def point(t, pos, vel=(), acc=()):
        sec, nanosec = divmod(round(t * 1e9), 1_000_000_000)
        return SimpleNamespace(
            positions=pos, velocities=vel, accelerations=acc,
            time_from_start=SimpleNamespace(sec=sec, nanosec=nanosec),
        )  # fmt: skip

    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    header = SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nanosec))
    return SimpleNamespace(joint_names=names, points=[point(*p) for p in points], header=header)


def test_the_message_names_the_joint_and_one_value_a_field() -> None:
    message = _message(['hra_joint'], [(0.5, [0.2], [0.1])], 3_000_000_000)
    stamp, points = points_of(message, 'hra_joint')
    assert stamp == 3_000_000_000
    assert points == [TrajectoryPoint(0.5, 0.2, 0.1, None)]
    with pytest.raises(TrajectoryError, match='joint_names'):
        points_of(_message(['other_joint'], [(0.5, [0.2])]), 'hra_joint')
    with pytest.raises(TrajectoryError, match='positions must hold one value'):
        points_of(_message(['hra_joint'], [(0.5, [0.2, 0.3])]), 'hra_joint')
