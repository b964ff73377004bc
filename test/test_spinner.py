# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The reused wait set follows the node's entities by identity, over real DDS."""

from __future__ import annotations

import time

import pytest
from std_msgs.msg import Float64

from ehs_plant.runtime.node_runtime import Spinner

pytestmark = pytest.mark.ros


def _spin_until(spinner: Spinner, done, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not done():
        assert time.monotonic() < deadline, 'timed out'
        spinner.spin_once(0.05)


def test_a_subscription_replaced_between_checks_is_served(make_node) -> None:
    """Destroy one subscription and create another: same counts, new handle, still served."""
    node = make_node('spinner_identity')
    pub = node.create_publisher(Float64, 'identity_topic', 10)
    old_got: list[float] = []
    old = node.create_subscription(Float64, 'identity_topic', lambda m: old_got.append(m.data), 10)
    spinner = Spinner(node, slow_period=0.0)
    _spin_until(spinner, lambda: pub.get_subscription_count() == 1)
    pub.publish(Float64(data=1.0))
    _spin_until(spinner, lambda: old_got == [1.0])

    node.destroy_subscription(old)
    new_got: list[float] = []
    node.create_subscription(Float64, 'identity_topic', lambda m: new_got.append(m.data), 10)
    # The counts are what they were: only identity tells the wait set is stale.
    _spin_until(spinner, lambda: pub.get_subscription_count() == 1)
    for value in (2.0, 3.0):
        pub.publish(Float64(data=value))
    _spin_until(spinner, lambda: new_got == [2.0, 3.0])
    assert old_got == [1.0]
    spinner.shutdown()
