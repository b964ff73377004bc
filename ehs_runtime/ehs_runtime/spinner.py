# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The spin loop of every ehs_ppc process: one reused rcl wait set (:class:`Spinner`).

Why not the stock executor: in these rclpy wheels a ``SingleThreadedExecutor`` rebuilds its
wait set in Python on every ``spin_once`` and runs one callback per wait, far dearer than a
reused wait set per hop between two processes (``bench/bench_plant_lockstep.py``; figures
in docs/performance.md). :class:`Spinner` keeps one rcl wait set for the node's whole
life and, on each wake-up, takes *every* message that is ready on every ready subscription
before waiting again. The experimental ``EventsExecutor`` driven by ``spin_once`` costs the
same within the noise (``EHS_SPIN=events`` selects it, ``EHS_SPIN=stock`` the stock
executor: :func:`make_spinner`); the wait set is the default because it needs nothing
experimental and its behaviour is all here (and in :mod:`~ehs_runtime.wait_set`).

The design follows two costs of rmw_fastrtps:

- a blocking wait that is woken by a message is cheap, but a wait with timeout 0 that finds
  nothing ready is not: :class:`Spinner` never polls with a zero timeout;
- the entities that are rarely ready (services, clients, QoS event handlers, the
  parameter services) are added to the wait set only every ``slow_period`` (50 ms), so
  the per-wake-up cost does not grow with them; subscriptions, timers and guard conditions
  are in every wait.

One :class:`Spinner` can serve several nodes of one context (``Spinner([plant, estimator,
...])``: the composed container), on one wait set. With ``drain=True`` it also *drains* after
each wake-up that ran something: it takes the messages of every subscription, in the nodes'
order, pass after pass, until a pass finds nothing (or ``drain_budget`` has elapsed, or the
context is shut down). A message published by a callback to a subscription in the same
process is ready at once, so in a composed lockstep graph one pass is one whole sample and
no wait is needed between the nodes (an empty ``take`` is far cheaper than a wait that finds
nothing).

Callbacks must be plain functions (no ``await``): that is what every ehs_ppc node uses.
Nodes that need futures of service clients can still use them, since responses are
delivered to the futures; waiting on one is ``spin(until=future.done)``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.guard_condition import GuardCondition
from rclpy.node import Node
from rclpy.signals import SignalHandlerGuardCondition

from ehs_runtime.errors import ParameterError
from ehs_runtime.intra_process import IntraProcessBus
from ehs_runtime.record_feed import RecordFeed
from ehs_runtime.wait_set import WaitPlan, run_to_completion, serve_slow

#: Spin methods :func:`make_spinner` knows; ``EHS_SPIN`` in the environment picks one.
SPIN_METHODS = ('waitset', 'events', 'stock')

_MAX_TAKES_PER_WAKE = 1000  # per subscription and wake-up: a flood cannot starve the rest


def steady_clock() -> Clock:
    """A steady (monotonic wall) clock for timers that must never run on sim time."""
    return Clock(clock_type=ClockType.STEADY_TIME)


class _SpinUntil:
    """``spin(until)`` of both spinners: ``spin_once()`` until ``until()`` is true."""

    __slots__ = ()

    def spin_once(self, timeout_sec: float | None = None) -> int:
        raise NotImplementedError

    def spin(self, until: Callable[[], bool] | None = None) -> None:
        """Spin until ``until()`` is true; raises ``ExternalShutdownException`` on shutdown."""
        done = until if until is not None else (lambda: False)
        while not done():
            self.spin_once()


class Spinner(_SpinUntil):
    """Spin nodes on one reused rcl wait set, taking all ready messages per wake-up.

    Parameters
    ----------
    nodes : the node, or a sequence of nodes of one context, to spin (their subscriptions,
        timers, guard conditions, services, clients and waitables are served, subscriptions
        in this order; entities created later are picked up within ``slow_period``).
    drain : after each wake-up that ran a callback, take every subscription's messages
        until none is left (see the module doc); for nodes that publish to each other in
        one process.
    slow_period : how often [s] the rarely ready entities (services, clients, QoS event
        handlers) are added to the wait set.
    drain_budget : the longest time [s] one drain goes on before the next wait (timers,
        services and guard conditions are served only by the wait).
    drain_order : topic names (relative ones resolved in each node's namespace): the drain
        takes the subscriptions to these topics first, in this order, then the others in
        node order. In the order one sample flows, one pass carries a whole sample and
        the pass that finds nothing (one empty ``take`` per subscription) comes once.
    polled : topic names whose subscriptions are not waited on: their messages are taken
        after every wait, whatever woke it (a keep-last-1 reader of a fast topic that only
        needs its newest message now and then, without a wake-up per message).
    bus : with ``drain``, an :class:`~ehs_runtime.intra_process.IntraProcessBus` over
        the nodes: its topics go from node to node in the process, each drain pass delivers
        its queue, and the DDS publications held while the callbacks ran go out at the end
        of each :meth:`spin_once`.
    feed : a :class:`~ehs_runtime.record_feed.RecordFeed` of the nodes' loop
        publications: it publishes its batch when due at the end of each :meth:`spin_once`
        (after the bus's held publications).

    Attributes
    ----------
    nodes : the nodes spun.
    node : the first of them.
    drain : whether :meth:`spin_once` drains (may be changed between calls).
    wakeups : number of waits that returned with work.
    callbacks : number of callbacks run.
    passes : drain passes that took at least one message.
    """

    def __init__(
        self,
        nodes: Node | Sequence[Node],
        *,
        drain: bool = False,
        slow_period: float = 0.05,
        drain_budget: float = 0.005,
        drain_order: Sequence[str] = (),
        polled: Sequence[str] = (),
        bus: IntraProcessBus | None = None,
        feed: RecordFeed | None = None,
    ) -> None:
        self.nodes: tuple[Node, ...] = (nodes,) if isinstance(nodes, Node) else tuple(nodes)
        if not self.nodes:
            raise ValueError('Spinner needs at least one node')
        if bus is not None and not drain:
            raise ValueError('an intra-process bus needs a draining Spinner')
        self.bus = bus
        self.feed = feed
        self.node = self.nodes[0]
        self.context = self.node.context
        if any(n.context is not self.context for n in self.nodes):
            raise ValueError('the nodes of one Spinner must share one context')
        self.drain = drain
        self.wakeups = 0
        self.callbacks = 0
        self.passes = 0
        self._drain_order = tuple(drain_order)
        self._polled = tuple(polled)
        self._drain_ns = int(drain_budget * 1e9)
        self._slow_period_ns = int(slow_period * 1e9)
        self._next_slow_ns = 0
        handle = self.context.handle
        if handle is None:
            raise ValueError("the nodes' context is not initialised")
        self._context_handle = handle
        self._sigint_gc = SignalHandlerGuardCondition(self.context)
        self._wake_gc = GuardCondition(None, None, context=self.context)
        self.context.on_shutdown(self._on_shutdown)
        self._destroyed = False
        self._build()

    # -- construction -----------------------------------------------------------------

    def _build(self) -> None:
        self._plan = WaitPlan(
            self.nodes,
            self.context,
            drain_order=self._drain_order,
            polled=self._polled,
            own_guards=(self._sigint_gc, self._wake_gc),
        )

    def refresh(self) -> None:
        """Rebuild the wait set if the nodes' entities are not the very ones it was built on
        (:meth:`~ehs_runtime.wait_set.WaitPlan.is_current`)."""
        if not self._plan.is_current(self.nodes):
            self._build()

    def _on_shutdown(self) -> None:
        if not self._destroyed:
            self._wake_gc.trigger()

    def wake(self) -> None:
        """Make a blocked :meth:`spin_once` return (thread-safe)."""
        self._wake_gc.trigger()

    # -- spinning ---------------------------------------------------------------------

    def spin_once(self, timeout_sec: float | None = None) -> int:
        """Wait up to ``timeout_sec`` (``None``: until work), run what is ready, then drain
        when :attr:`drain` is set and something ran (see :meth:`take_all`).

        Returns the number of callbacks run. Raises ``ExternalShutdownException`` once the
        context is shut down (Ctrl-C and SIGTERM shut it down in rclpy).
        """
        now = time.monotonic_ns()
        slow = now >= self._next_slow_ns
        if slow:
            if not self._context_handle.ok():
                raise ExternalShutdownException()
            self.refresh()
            self._next_slow_ns = now + self._slow_period_ns
        plan = self._plan
        ws = plan.wait_set
        ws.clear_entities()
        for h in plan.sub_handles:
            ws.add_subscription(h)
        for h in plan.guard_handles:
            ws.add_guard_condition(h)
        for h in plan.timer_handles:
            ws.add_timer(h)
        if slow:
            for _, h, _ in plan.services:
                ws.add_service(h)
            for _, h, _ in plan.clients:
                ws.add_client(h)
            for w in plan.waitables:
                w.add_to_wait_set(ws)
        limit = self._next_slow_ns - now
        if timeout_sec is not None and timeout_sec >= 0.0:
            limit = min(limit, int(timeout_sec * 1e9))
        ws.wait(max(limit, 1))
        bus = self.bus
        if bus is None:
            ran = self._run_ready(ws, slow)
        else:
            bus.holding = True
            try:
                ran = self._run_ready(ws, slow)
            finally:
                bus.flush()
                bus.holding = False
            if bus.pending:  # the drain's budget ran out: come straight back
                self._wake_gc.trigger()
        if self.feed is not None:
            self.feed.tick()
        return ran

    def _run_ready(self, ws: Any, slow: bool) -> int:
        """Run what the wait found ready (and drain); the number of callbacks run."""
        ready = ws.get_ready_entities('guard_condition')
        # Shutdown (Ctrl-C, SIGTERM, rclpy.shutdown) always triggers one of our guard
        # conditions, so the context is checked only then (Context.ok() is not free).
        if ready and not self._context_handle.ok():
            raise ExternalShutdownException()
        guards_ready = ready
        plan = self._plan
        ran = 0
        for _ptr, handle, msg_type, raw, callback, with_info in plan.polled_subs:
            ran += self._take_messages(handle, msg_type, raw, callback, with_info)
        ready = ws.get_ready_entities('subscription')
        if ready:
            take = self._take_messages
            for ptr, handle, msg_type, raw, callback, with_info in plan.subs:
                if ptr in ready:
                    ran += take(handle, msg_type, raw, callback, with_info)
        ready = ws.get_ready_entities('timer')
        if ready:
            for ptr, handle, timer in plan.timers:
                if ptr in ready and handle.is_timer_ready():
                    handle.call_timer()
                    run_to_completion(timer.callback())
                    ran += 1
        if guards_ready:
            for ptr in guards_ready:
                guard = plan.guards.get(ptr)
                if guard is not None and guard.callback is not None:
                    run_to_completion(guard.callback())
                    ran += 1
        if slow:
            ran += serve_slow(ws, plan)
        if ran or (self.bus is not None and self.bus.pending):
            self.wakeups += 1
            if self.drain:
                ran += self._take_all()
            self.callbacks += ran
        return ran

    def take_all(self) -> int:
        """Take every subscription's messages, pass after pass, until a pass finds none.

        Bounded: at most ``drain_budget`` of passes (then the next wait serves timers,
        services and the guard conditions), at most 1000 messages per subscription and pass,
        and it stops once the context is shut down. Returns the callbacks run.
        """
        bus = self.bus
        if bus is not None:
            bus.holding = True
        try:
            ran = self._take_all()
        finally:
            if bus is not None:
                bus.flush()
                bus.holding = False
        if self.feed is not None:
            self.feed.tick()
        self.callbacks += ran
        return ran

    def _take_all(self) -> int:
        subs = self._plan.drain_subs
        ok = self._context_handle.ok
        deadline = time.monotonic_ns() + self._drain_ns
        take = self._take_messages
        deliver = self.bus.deliver if self.bus is not None else None
        total = 0
        while True:
            took = 0
            if deliver is not None:
                took += deliver(deadline)
            for _ptr, handle, msg_type, raw, callback, with_info in subs:
                took += take(handle, msg_type, raw, callback, with_info)
            if not took:
                break
            total += took
            self.passes += 1
            if time.monotonic_ns() >= deadline or not ok():
                break
        return total

    @staticmethod
    def _take_messages(
        handle: Any, msg_type: Any, raw: bool, callback: Callable[..., Any], with_info: bool
    ) -> int:
        """Take and deliver one subscription's waiting messages (at most
        ``_MAX_TAKES_PER_WAKE``); how many. One call per subscription and pass, not per
        message."""
        n = 0
        for _ in range(_MAX_TAKES_PER_WAKE):
            taken = handle.take_message(msg_type, raw)
            if taken is None:
                break
            result = callback(*taken) if with_info else callback(taken[0])
            if result is not None:
                run_to_completion(result)
            n += 1
        return n

    def shutdown(self) -> None:
        """Release the guard conditions (the node itself is left alone)."""
        if self._destroyed:
            return
        self._destroyed = True
        self._sigint_gc.destroy()
        self._wake_gc.destroy()


class ExecutorSpinner(_SpinUntil):
    """The same interface over an rclpy executor ('stock' or the experimental 'events').

    The EventsExecutor of these wheels runs no callbacks in ``spin()``, so it is driven by
    ``spin_once`` like the stock one. Kept for comparison benchmarks (``EHS_SPIN``).
    """

    def __init__(self, node: Node, method: str) -> None:
        self._events = method == 'events'
        if self._events:
            from rclpy.experimental import EventsExecutor

            self.executor = EventsExecutor(context=node.context)
        else:
            self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)
        self.node = node
        self.context = node.context

    def spin_once(self, timeout_sec: float | None = None) -> int:
        if timeout_sec is None and self._events:
            timeout_sec = 0.05  # the EventsExecutor of these wheels hangs in spin_once(None)
        self.executor.spin_once(timeout_sec=timeout_sec)  # stock: None as in rclpy.spin()
        if not self.context.ok():
            raise ExternalShutdownException()
        return 0

    def wake(self) -> None:
        self.executor.wake()

    def shutdown(self) -> None:
        self.executor.shutdown(timeout_sec=0.0)


def make_spinner(node: Node, method: str | None = None) -> Spinner | ExecutorSpinner:
    """The spin loop for ``node``: ``method`` or ``$EHS_SPIN`` or 'waitset' (the default)."""
    chosen = method or os.environ.get('EHS_SPIN', '') or 'waitset'
    if chosen not in SPIN_METHODS:
        raise ParameterError(f'EHS_SPIN must be one of {", ".join(SPIN_METHODS)}, got {chosen!r}')
    if chosen == 'waitset':
        return Spinner(node)
    return ExecutorSpinner(node, chosen)
