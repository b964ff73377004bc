# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Engagement: a node refuses an engagement stamp it has already passed, so that the planner
and the controller engage at the same sample or not at all (docs/realtime.md)."""

from __future__ import annotations

from ehs_runtime.engagement import ENGAGED, STANDBY, Engagement, EngagementSettings

T = 1_000_000  # 1 ms [ns]


def test_a_stamp_already_passed_is_refused_a_later_one_engages_there() -> None:
    e = Engagement(EngagementSettings())
    for k in range(100):
        assert e.state(k * T) == STANDBY
    passed = EngagementSettings(engage_stamp=50 * T)
    reason = e.refusal(passed)
    assert reason is not None
    assert 'has passed' in reason
    assert str(99 * T) in reason  # names the newest sample seen
    assert e.refusal(EngagementSettings(engage_stamp=99 * T)) is not None  # seen: too late
    ahead = EngagementSettings(engage_stamp=300 * T)
    assert e.refusal(ahead) is None
    e.set(ahead)
    assert e.state(299 * T) == STANDBY
    assert e.engaging(300 * T)
    assert e.origin == 300 * T
    assert e.state(301 * T) == ENGAGED


def test_standby_and_the_current_stamp_are_never_refused() -> None:
    e = Engagement(EngagementSettings(engage_stamp=10 * T))
    assert e.refusal(EngagementSettings(engage_stamp=5 * T)) is None  # nothing seen yet
    e.state(20 * T)
    assert e.refusal(EngagementSettings(engage_stamp=-1)) is None  # back to standby
    assert e.refusal(EngagementSettings(engage_stamp=10 * T)) is None  # unchanged
