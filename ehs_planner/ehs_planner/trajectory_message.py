# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""trajectory_msgs/JointTrajectory → :class:`~ehs_planner.trajectory.TrajectoryPoint`: what the
planner node takes on ``joint_trajectory`` (docs/topic_contract.md, *Trajectories in*).

The message must name exactly the one joint (the contract's ``hra_joint``); each point has one
position and at most one velocity and one acceleration; ``time_from_start`` is the point's
time after the start; the header stamp is the start on the run's time base (the actuator's
sample stamps), 0 meaning the next sample. Anything else is a
:class:`~ehs_planner.trajectory.TrajectoryError` with the reason.
"""

from __future__ import annotations

from typing import Any

from ehs_planner.trajectory import TrajectoryError, TrajectoryPoint
from ehs_runtime.timebase import NS_PER_S

__all__ = ['points_of']


def _value(values: Any, what: str, i: int) -> float:
    if len(values) != 1:
        raise TrajectoryError(
            f'point {i}: {what} must hold one value (the joint), got {len(values)}'
        )
    return float(values[0])


def _optional(values: Any, what: str, i: int) -> float | None:
    return None if len(values) == 0 else _value(values, what, i)


def points_of(msg: Any, joint: str) -> tuple[int, list[TrajectoryPoint]]:
    """``(start stamp [ns], 0 = the next sample; the points)`` of a JointTrajectory for the
    one joint named ``joint`` (the contract's)."""
    names = list(msg.joint_names)
    if names != [joint]:
        raise TrajectoryError(f'joint_names must be [{joint!r}], got {names}')
    points = []
    for i, p in enumerate(msg.points):
        duration = p.time_from_start
        points.append(
            TrajectoryPoint(
                time=duration.sec + duration.nanosec / NS_PER_S,
                position=_value(p.positions, 'positions', i),
                velocity=_optional(p.velocities, 'velocities', i),
                acceleration=_optional(p.accelerations, 'accelerations', i),
            )
        )
    stamp = msg.header.stamp
    return stamp.sec * NS_PER_S + stamp.nanosec, points
