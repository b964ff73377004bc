# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Control from the live view's clients: the spin-thread jobs and the setpoints they send.

The SDK calls the view on its own threads; what touches ROS is posted to the view node's
spin loop (:class:`SpinJobs`: a job queue and :meth:`Spinner.wake`). A setpoint a client
publishes on ``/ehs/setpoint`` (std_msgs/Float64, ``cdr`` or ``json``) is checked against
``[setpoint_min, setpoint_max]`` and published from the spin thread, or refused with a
reason (:class:`SetpointInput`).
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from typing import Any

from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import Float64

from ehs_bringup.live_view import check_setpoint, decode_setpoint
from ehs_bringup.live_view_server import SETPOINT
from ehs_runtime import contract, wire

__all__ = ['SetpointInput', 'SpinJobs']


class SpinJobs:
    """Jobs run on the view node's spin thread, posted from any thread.

    ``service_timeout`` [s] bounds :meth:`call`; ``timeouts`` counts the calls that ran out.
    """

    def __init__(self, node: Node, service_timeout: float) -> None:
        self._node = node
        self._timeout = service_timeout
        self._jobs: queue.SimpleQueue[Callable[[], None]] = queue.SimpleQueue()
        self._spinner: Any = None
        self.timeouts = 0

    def post(self, job: Callable[[], None]) -> None:
        """Run ``job`` on the node's spin thread (thread-safe)."""
        self._jobs.put(job)
        if self._spinner is not None:
            self._spinner.wake()

    def _run_jobs(self) -> None:
        while True:
            try:
                job = self._jobs.get_nowait()
            except queue.Empty:
                return
            try:
                job()
            except Exception as exc:  # noqa: BLE001 - a client's request must not stop the node
                self._node.get_logger().error(f'live view job failed: {exc!r}')

    def spin_loop(self, spinner: Any, stopped: Callable[[], bool]) -> None:
        """Spin and run the posted jobs until ``stopped()``.

        The spin loop's wait set holds the diagnostics timer, the guard conditions and
        (every 50 ms) the services and clients, but no reader: it wakes for those and when
        :meth:`post` wakes it, never per message.
        """
        self._spinner = spinner
        while not stopped():
            spinner.spin_once()
            self._run_jobs()

    def call(self, start: Callable[[], list[Future]]) -> list[Any] | None:
        """From an SDK thread: ``start()`` on the spin thread, wait for its futures' results.

        ``None`` if they are not all done within ``service_timeout``.
        """
        box: list[list[Future]] = []
        started = threading.Event()

        def job() -> None:
            try:
                box.append(start())
            finally:
                started.set()

        self.post(job)
        deadline = time.monotonic() + self._timeout
        if not started.wait(self._timeout) or not box:
            self.timeouts += 1
            return None
        futures = box[0]
        while not all(f.done() for f in futures):
            if time.monotonic() >= deadline:
                self.timeouts += 1
                return None
            time.sleep(0.002)
        return [f.result() for f in futures]


class SetpointInput:
    """The setpoints clients publish: checked, then published on the spin thread.

    ``publish``: create the ``setpoint`` publisher (control on). ``refuse`` tells the clients
    and the log why a message was refused. ``accepted`` and ``rejected`` count them.
    """

    def __init__(
        self,
        node: Node,
        jobs: SpinJobs,
        refuse: Callable[[str], None],
        limits: tuple[float, float],
        publish: bool,
    ) -> None:
        self._node = node
        self._jobs = jobs
        self._refuse = refuse
        self._low, self._high = limits
        self._publisher: Any = None
        if publish:
            self._publisher = node.create_publisher(
                Float64, contract.TOPIC_SETPOINT, contract.LOOP_QOS
            )
        self._encode = wire.Float64Encoder().encode
        self.accepted = 0
        self.rejected = 0

    def client_message(self, topic: str, encoding: str, data: bytes) -> None:
        """A message a client published: only ``/ehs/setpoint`` is taken."""
        if topic != SETPOINT:
            self.rejected += 1
            self._refuse(
                f'refused a client message on {topic or "an unknown channel"}: clients '
                f'may publish only {SETPOINT}'
            )
            return
        try:
            value = decode_setpoint(data, encoding)
        except ValueError as exc:
            self.rejected += 1
            self._refuse(f'refused a setpoint: {exc}')
            return
        reason = check_setpoint(value, self._low, self._high)
        if reason:
            self.rejected += 1
            self._refuse(f'refused a setpoint: {reason}')
            return
        payload = self._encode(value)

        def publish() -> None:
            self._publisher.publish(payload)
            self.accepted += 1
            self._node.get_logger().info(f'setpoint {value:g} rad from a Foxglove client')

        self._jobs.post(publish)
