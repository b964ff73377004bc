# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The live view served from another node's process: the recorder's, from what it records.

A live view with readers of its own (:mod:`ehs_bringup.live_view_node` as a process) is one
more DDS reader of every topic a client subscribes: every sample is pushed to it and
received by its DDS thread, which costs the loop CPU (docs/visualisation.md, *Cost*). The
recorder already takes every sample of every topic as raw CDR. :class:`LiveViewHost` runs the
same view (:class:`~ehs_bringup.live_view_core.LiveView` on a node ``live_view``: its
parameters, server, control and diagnostics unchanged) inside the host's process with no
reader at all: the host hands it each batch it has taken
(:meth:`LiveViewHost.offer`), and the view sends the newest message of each subscribed topic
at most ``max_rate`` times per second. The graph gains no subscription, no DDS reader and no
wake-up per message.

Threads: the view's node is constructed and spun on a thread of its own (``live_view``),
which first leaves the host's scheduling class (a real-time recorder's SCHED_FIFO) and takes
the view's niceness, so that the WebSocket server's threads, started there, inherit both;
the host's threads keep theirs. That thread serves the view's parameter services, its
diagnostics timer and the control jobs. :meth:`LiveViewHost.offer` runs on the host's thread:
with no client subscribed it is one attribute test, else a pass over the batch and a few
``Channel.log`` calls (which copy the bytes into each client's queue and never block: the SDK
drops a full queue's oldest message).

A bad parameter of the view, a port in use or a namesake node raise at start, in the host's
constructor (the host exits 2 as for its own parameters); a failure later stops the view,
with an error logged, and never the host.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import Any

from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from ehs_bringup.live_view_core import LiveView
from ehs_bringup.live_view_forwarding import HostFeed
from ehs_runtime.spinner import Spinner

__all__ = ['LiveViewHost']

#: [s] the longest wait for the view to start (the SDK binds its port, the node declares its
#: parameters and checks its name on the graph).
START_TIMEOUT = 30.0
#: [s] the longest wait for the view's thread to end on close.
STOP_TIMEOUT = 5.0


class LiveViewHost:
    """The live view (its node ``live_view``) in ``host``'s process, fed by ``host``.

    Parameters
    ----------
    host : the hosting node (its context and namespace are the view's).
    assignments : the view's parameters as ``name:=value`` words (``ehs_launch`` passes them,
        :func:`ehs_bringup.live_view.hosted_command`); the host's own ROS arguments do not
        apply to the view.

    Raises what the view's constructor raises (``ParameterError`` for a bad parameter or a
    port that cannot be served; ``DuplicateNodeError``) and ``TimeoutError``.
    """

    def __init__(self, host: Node, assignments: Sequence[str]) -> None:
        self._host = host
        self._arguments = ['--ros-args'] + [w for a in assignments for w in ('-p', a)]
        self._ready = threading.Event()
        self._stopping = False
        self._error: BaseException | None = None
        self._feed: HostFeed | None = None  # while the view is served
        self._spinner: Spinner | None = None
        self._thread = threading.Thread(target=self._run, name='live_view', daemon=True)
        self._thread.start()
        if not self._ready.wait(START_TIMEOUT):
            self.close()
            raise TimeoutError(f'live view: not started after {START_TIMEOUT:g} s')
        if self._error is not None:
            self._thread.join(STOP_TIMEOUT)
            raise self._error

    # -- on the host's thread -------------------------------------------------------------

    def bind(self, key: int, topic: str) -> None:
        """The host's messages under ``key`` are those of ``topic`` (absolute name)."""
        feed = self._feed
        if feed is not None:
            feed.bind(key, topic)

    def offer(
        self, batch: Sequence[tuple[int, int, bytes]], unstamped: Sequence[tuple[int, bytes]] = ()
    ) -> None:
        """Hand the host's batch to the view (:meth:`HostFeed.offer`); never raises."""
        feed = self._feed
        if feed is None:
            return
        try:
            feed.offer(batch, unstamped)
        except Exception as exc:  # noqa: BLE001 - the view must never stop its host
            self._host.get_logger().error(f'live view stopped: forwarding failed: {exc!r}')
            self.close()

    def close(self) -> None:
        """Stop the view: its clients are disconnected, its node destroyed (idempotent)."""
        self._stopping = True
        self._feed = None  # no more offers
        spinner = self._spinner
        if spinner is not None:
            try:
                spinner.wake()
            except Exception:  # noqa: BLE001 - already shut down: it is ending anyway
                pass
        if self._thread is not threading.current_thread():
            self._thread.join(STOP_TIMEOUT)

    # -- the view's thread ----------------------------------------------------------------

    def _start(self) -> tuple[Node, LiveView]:
        """The view's node (node ``live_view`` in the host's context and namespace, with the
        view's own arguments) and the view on it; raises what they raise."""
        host = self._host
        node = Node(
            'live_view',
            context=host.context,
            namespace=host.get_namespace(),
            cli_args=self._arguments,
            use_global_arguments=False,
        )
        try:
            return node, LiveView(node, fed_by=host.get_name())
        except BaseException:
            node.destroy_node()
            raise

    def _run(self) -> None:
        from ehs_runtime.graph_guard import guard

        try:
            node, view = self._start()
        except BaseException as exc:  # noqa: BLE001 - raised again on the host's thread
            self._error = exc
            self._ready.set()
            return
        spinner = Spinner(node)
        try:
            held: list[Any] = guard([node])  # the name lock, for the view's life
        except BaseException as exc:  # noqa: BLE001 - raised again on the host's thread
            self._error = exc
            self._end(node, view, spinner)
            self._ready.set()
            return
        self._spinner = spinner
        self._feed = view.feed
        self._ready.set()
        try:
            view.spin_loop(spinner, lambda: self._stopping)
        except ExternalShutdownException:
            pass
        except Exception as exc:  # noqa: BLE001 - e.g. a namesake appeared: the view stops
            self._host.get_logger().error(f'live view stopped: {exc}')
        finally:
            self._feed = None
            del held
            self._end(node, view, spinner)

    @staticmethod
    def _end(node: Node, view: LiveView, spinner: Spinner) -> None:
        try:
            view.safe_state()
        finally:
            spinner.shutdown()
            node.destroy_node()
