# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The reused wait set follows the node's entities by identity, over real DDS."""

from __future__ import annotations

import time

import pytest
from std_msgs.msg import Float64

from ehs_runtime.spinner import Spinner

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


def _relay(node, sub_topic: str, pub_topic: str | None, got: list[float]):
    pub = node.create_publisher(Float64, pub_topic, 10) if pub_topic else None

    def on_message(msg: Float64) -> None:
        got.append(msg.data)
        if pub is not None:
            pub.publish(msg)

    node.create_subscription(Float64, sub_topic, on_message, 10)


@pytest.mark.parametrize(('order', 'passes'), [((), 2), (('stage1', 'stage2', 'stage3'), 1)])
def test_the_drain_order_carries_a_chain_in_one_pass(make_node, order, passes) -> None:
    """source → stage1 → relay A → stage2 → relay B → stage3 → sink, the nodes listed
    sink first: the wake-up takes stage1; in node order the drain then needs a second pass
    for stage3 (its turn came before relay B published it); in the order the sample flows,
    one pass carries it (a pass that takes nothing is not counted)."""
    sink_node, b_node, a_node = (make_node(f'drain_{n}') for n in ('sink', 'b', 'a'))
    sunk: list[float] = []
    relayed: list[float] = []
    _relay(sink_node, 'stage3', None, sunk)
    _relay(b_node, 'stage2', 'stage3', relayed)
    _relay(a_node, 'stage1', 'stage2', [])
    source = a_node.create_publisher(Float64, 'stage1', 10)
    spinner = Spinner([sink_node, b_node, a_node], drain=True, drain_order=order)
    for topic in ('stage1', 'stage2', 'stage3'):
        _spin_until(spinner, lambda topic=topic: a_node.count_subscribers(topic) == 1)
    for k in range(5):
        before = spinner.passes
        source.publish(Float64(data=float(k)))
        _spin_until(spinner, lambda k=k: len(sunk) == k + 1)
        assert spinner.passes - before == passes
    assert sunk == relayed == [0.0, 1.0, 2.0, 3.0, 4.0]
    spinner.shutdown()


def test_a_polled_topic_does_not_wake_the_spinner(make_node) -> None:
    """A polled subscription is taken after every wait but never ends one: a message on it
    waits for the timeout (or another wake-up), then it is delivered."""
    node = make_node('spinner_polled')
    pub = node.create_publisher(Float64, 'polled_topic', 10)
    got: list[float] = []
    node.create_subscription(Float64, 'polled_topic', lambda m: got.append(m.data), 10)
    spinner = Spinner(node, polled=('polled_topic',), slow_period=10.0)
    _spin_until(spinner, lambda: pub.get_subscription_count() == 1)
    spinner.spin_once(0.0)
    pub.publish(Float64(data=1.0))
    time.sleep(0.05)  # delivered into the reader's history, not taken yet
    start = time.monotonic()
    spinner.spin_once(0.3)
    waited = time.monotonic() - start
    assert got == [1.0]
    assert waited >= 0.25, f'the polled message woke the wait after {waited:.3f} s'
    spinner.shutdown()


def test_services_and_clients_are_served_only_in_the_slow_waits(make_node) -> None:
    """A service and a client of the spun nodes: the request is answered and the response
    resolves the client's future, both within ``slow_period``; a timer keeps waking it."""
    from std_srvs.srv import Trigger

    server = make_node('spinner_server')
    caller = make_node('spinner_caller')
    calls: list[int] = []

    def on_trigger(_request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        calls.append(1)
        response.success = True
        response.message = 'served'
        return response

    server.create_service(Trigger, 'spinner_trigger', on_trigger)
    client = caller.create_client(Trigger, 'spinner_trigger')
    ticks: list[int] = []
    caller.create_timer(0.01, lambda: ticks.append(1))
    spinner = Spinner([server, caller], slow_period=0.2)
    _spin_until(spinner, lambda: client.service_is_ready())
    future = client.call_async(Trigger.Request())
    start = time.monotonic()
    _spin_until(spinner, future.done)
    assert time.monotonic() - start < 5.0
    assert calls == [1]
    assert future.result().message == 'served'
    assert len(ticks) > 1  # the timer is in every wait, the services only in the slow ones
    spinner.shutdown()
