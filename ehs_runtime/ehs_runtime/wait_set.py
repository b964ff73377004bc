# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""What a :class:`~ehs_runtime.spinner.Spinner` waits on, and its rarely ready entities.

- :class:`WaitPlan`: the entities of the spun nodes, as the spin loop takes them
  (subscriptions in wait order, in drain order and polled; timers, guard conditions,
  services, clients, waitables), and one rcl wait set sized for them all; built again only
  when :func:`entity_signature` shows the nodes' entities are not the very same ones;
- :func:`serve_slow`: run what is ready among the services, clients and waitables that the
  wait set holds only every ``slow_period`` (requests answered, responses resolved on
  their futures).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from rclpy.guard_condition import GuardCondition
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.subscription import Subscription

__all__ = ['WaitPlan', 'entity_signature', 'run_to_completion', 'serve_slow']


def run_to_completion(result: Any) -> None:
    """Run a coroutine returned by a callback; it must not really wait on anything."""
    if hasattr(result, 'send'):
        try:
            result.send(None)
        except StopIteration:
            return
        result.close()
        raise RuntimeError('Spinner callbacks must not await (use plain functions)')


def _entities(nodes: Sequence[Node]) -> tuple[tuple[Any, ...], ...]:
    """The nodes' subscriptions, timers, guards, services, clients and waitables."""
    groups: tuple[list, ...] = ([], [], [], [], [], [])
    for n in nodes:
        groups[0].extend(n.subscriptions)
        groups[1].extend(n.timers)
        groups[2].extend(n.guards)
        groups[3].extend(n.services)
        groups[4].extend(n.clients)
        groups[5].extend(n.waitables)
    return tuple(tuple(group) for group in groups)


def _flatten(groups: tuple[tuple[Any, ...], ...]) -> tuple[Any, ...]:
    """Every entity of ``groups`` in order, each group closed by a ``None`` separator."""
    out: list[Any] = []
    for group in groups:
        out.extend(group)
        out.append(None)
    return tuple(out)


def entity_signature(nodes: Sequence[Node]) -> tuple[Any, ...]:
    """The nodes' entities themselves, in order (compared by identity with a plan's)."""
    return _flatten(_entities(nodes))


class WaitPlan:
    """The entities of ``nodes`` as the spin loop takes them, and their wait set.

    ``drain_order`` and ``polled`` are topic names as :class:`~ehs_runtime.spinner.Spinner`
    takes them; ``own_guards`` are the spinner's guard conditions (always in the wait).
    A subscription entry is ``(pointer, handle, msg_type, raw, callback, with_info)``; a
    timer, service or client entry ``(pointer, handle, entity)``.
    """

    __slots__ = (
        'clients',
        'drain_subs',
        'guard_handles',
        'guards',
        'polled_subs',
        'services',
        'signature',
        'sub_handles',
        'subs',
        'timer_handles',
        'timers',
        'wait_set',
        'waitables',
    )

    def __init__(
        self,
        nodes: Sequence[Node],
        context: Any,
        *,
        drain_order: Sequence[str],
        polled: Sequence[str],
        own_guards: Sequence[GuardCondition],
    ) -> None:
        groups = _entities(nodes)
        subs, timers, guards, services, clients, waitables = groups
        self.signature = _flatten(groups)
        self.subs = [
            (
                s.handle.pointer,
                s.handle,
                s.msg_type,
                s.raw,
                s.callback,
                s._callback_type is Subscription.CallbackType.WithMessageInfo,
            )
            for s in subs
        ]
        self.drain_subs = [self.subs[i] for i in _drain_ranks(nodes, subs, drain_order)]
        polled_names = {n.resolve_topic_name(t) for n in nodes for t in polled}
        self.polled_subs = [
            e for e, s in zip(self.subs, subs, strict=True) if s.topic_name in polled_names
        ]
        self.sub_handles = [s.handle for s in subs if s.topic_name not in polled_names]
        self.timers = [(t.handle.pointer, t.handle, t) for t in timers]
        self.timer_handles = [t.handle for t in timers]
        self.guards = {g.handle.pointer: g for g in guards}
        self.guard_handles = [g.handle for g in own_guards]
        self.guard_handles += [g.handle for g in guards]
        self.services = [(s.handle.pointer, s.handle, s) for s in services]
        self.clients = [(c.handle.pointer, c.handle, c) for c in clients]
        self.waitables = list(waitables)
        self.wait_set = self._wait_set(context)

    def _wait_set(self, context: Any) -> Any:
        """One rcl wait set with room for every entity (the waitables' own included)."""
        counts = [0, 0, 0, 0, 0, 0]  # subs, guards, timers, clients, services, events
        for w in self.waitables:
            e = w.get_num_entities()
            counts[0] += e.num_subscriptions
            counts[1] += e.num_guard_conditions
            counts[2] += e.num_timers
            counts[3] += e.num_clients
            counts[4] += e.num_services
            counts[5] += e.num_events
        return _rclpy.WaitSet(
            len(self.subs) + counts[0],
            len(self.guard_handles) + counts[1],
            len(self.timers) + counts[2],
            len(self.clients) + counts[3],
            len(self.services) + counts[4],
            counts[5],
            context.handle,
        )

    def is_current(self, nodes: Sequence[Node]) -> bool:
        """Whether the nodes' entities are the very ones the plan was built on.

        Compared by identity, not by count: an entity destroyed and another created between
        two checks leaves the count unchanged but the old handle stale. The signature holds
        the entity objects themselves, so none of them can be freed and its id reused.
        """
        signature = entity_signature(nodes)
        return len(signature) == len(self.signature) and all(
            new is old for new, old in zip(signature, self.signature, strict=True)
        )


def _drain_ranks(nodes: Sequence[Node], subs: Sequence[Any], order: Sequence[str]) -> list[int]:
    """The subscriptions' indices in drain order: those of ``order``'s topics first, in that
    order, then the others in node order."""
    rank: dict[tuple[int, str], int] = {}
    for n in nodes:
        for i, topic in enumerate(order):
            rank[(id(n), n.resolve_topic_name(topic))] = i
    owner = {id(s): id(n) for n in nodes for s in n.subscriptions}
    last = len(order)
    return sorted(
        range(len(subs)),
        key=lambda i: rank.get((owner.get(id(subs[i]), 0), subs[i].topic_name), last),
    )


def serve_slow(ws: Any, plan: WaitPlan) -> int:
    """Answer the ready services, resolve the ready clients' responses and run the ready
    waitables of ``plan`` after a wait on ``ws``; the number of callbacks run."""
    ran = 0
    kinds: tuple[tuple[str, list, Callable, Callable], ...] = (
        ('service', plan.services, _take_request, _answer_request),
        ('client', plan.clients, _take_response, _resolve_response),
    )
    for kind, entries, take, deliver in kinds:
        ready = ws.get_ready_entities(kind)
        if not ready:
            continue
        for ptr, handle, entity in entries:
            if ptr not in ready:
                continue
            while True:
                header, msg = take(handle, entity)
                if header is None:
                    break
                ran += deliver(entity, header, msg)
    for w in plan.waitables:
        if w.is_ready(ws):
            run_to_completion(w.execute(w.take_data()))
            ran += 1
    return ran


def _take_request(handle: Any, srv: Any) -> tuple[Any, Any]:
    """``(header, request)`` waiting at a service (``header`` None: nothing waits)."""
    request, header = handle.service_take_request(srv.srv_type.Request)
    return header, request


def _take_response(handle: Any, client: Any) -> tuple[Any, Any]:
    """``(header, response)`` waiting at a client (``header`` None: nothing waits)."""
    return handle.take_response(client.srv_type.Response)


def _answer_request(srv: Any, header: Any, request: Any) -> int:
    srv.send_response(srv.callback(request, srv.srv_type.Response()), header)
    return 1


def _resolve_response(client: Any, header: Any, response: Any) -> int:
    try:
        future = client.get_pending_request(header.request_id.sequence_number)
    except KeyError:  # the request was cancelled
        return 0
    future.set_result(response)
    return 1
