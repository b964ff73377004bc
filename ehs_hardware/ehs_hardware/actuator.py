# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""One actuator implementation of the node-graph contract (docs/topic_contract.md) over an
:class:`~ehs_hardware.backend.ActuatorBackend`, with the rig safety of
docs/hardware.md §5: what ``valve_driver_node`` runs over the I/O board and ``plant_node``
in ``mode: realtime`` runs over the paced simulated plant.

:class:`Actuator` lives on a host node (it creates the node's contract topics, service,
timers and diagnostics). A reader thread blocks on :meth:`ActuatorBackend.read` and hands
each new sensor sample to the spin thread (a guard condition); the spin thread publishes
``valve/applied`` (of the period that just ended, exactly as the backend reports it), then
``encoder``, ``pressure/a``, ``pressure/b`` on the sample grid (stamp ``k·T``, ``k`` counted
from the first sample and continued across a board reboot), and answers the sample. When
the spin thread finds several samples waiting (it fell behind), it answers only the newest:
the older ones are checked for faults, their periods' ``valve/applied`` published as the
backend reported them, their sensors not, and counted (``superseded_samples``), so a late
loop catches up at once instead of answering a backlog:

- **disarmed** (at start, after ``valve/arm`` false, after any fault): a standby command
  (0 V, ARM clear) answering every sample, so a board's watchdog is fed and its BOOT latch
  cleared before arming;
- **armed**: the controller's ``valve/command`` for a sample, if valid: judged by its stamp
  against the sample it answers (:func:`~ehs_hardware.safety.command_verdict`): not
  older than ``max_command_age`` periods before the newest sample, newer than the last valid
  one, stamped on a published sample, a finite ``servo_valve`` effort. Only a valid command
  feeds the watchdog; the subscription keeps only the newest samples (``COMMAND_QOS``).

Arming is ``valve/arm`` (std_srvs/SetBool) when every condition of
:meth:`~ehs_hardware.safety.SafetySupervisor.arm_refusal` holds; with ``auto_arm`` (the
simulated plant) the actuator arms itself the first time they hold (the controller
streaming), never after an operator disarm or a fault. Every fault
(:class:`~ehs_hardware.safety.SafetySupervisor`) disarms, sends 0 V disarmed at once,
logs an error and holds diagnostics ERROR *latched* until an explicit ``valve/arm`` true after
the cause has cleared. :meth:`Actuator.safe_state` (every exit path of ``run_nodes``) stops
the reader and closes the backend (0 V, amplifier disabled).

The actuator keeps the sample grid, the engagement and the faults; its parts are the
:class:`~ehs_hardware.sample_reader.SampleReader` (reader thread or polling), the
:class:`~ehs_hardware.command_judge.CommandJudge` (which command answers which sample), the
:class:`~ehs_hardware.sensor_publisher.SensorPublisher` (sensor topics, ``valve/applied``) and
the :class:`~ehs_hardware.actuator_status.ActuatorStatus` (``/diagnostics``).
"""

from __future__ import annotations

import collections
import math
import time
from collections.abc import Callable

from rclpy.node import Node
from std_srvs.srv import SetBool

from ehs_hardware.actuator_status import ActuatorStatus
from ehs_hardware.backend import ActuatorBackend, SensorReading
from ehs_hardware.board.protocol import seq_diff
from ehs_hardware.command_judge import CommandJudge
from ehs_hardware.safety import CommandVerdict, SafetyLimits, SafetySupervisor
from ehs_hardware.sample_reader import READ_TIMEOUT, SampleReader
from ehs_hardware.sensor_publisher import SensorPublisher
from ehs_runtime import contract, wire
from ehs_runtime.diagnostics import Diagnostics, Report
from ehs_runtime.spinner import steady_clock
from ehs_runtime.timebase import NS_PER_S

__all__ = ['Actuator']

_SUPERVISE_PERIOD = 0.005  # [s] steady-clock checks: watchdog, stale sensors, link loss

#: The counters of /diagnostics (the command verdicts by their names).
COUNTERS = (
    'samples',
    'superseded_samples',
    'valid_commands',
    'armed_commands',
    'standby_commands',
    CommandVerdict.EARLY,
    CommandVerdict.FUTURE,
    CommandVerdict.STALE,
    CommandVerdict.OLD,
    CommandVerdict.OFF_GRID,
    'nonfinite_commands',
    'wrong_joint_commands',
    'empty_commands',
    'malformed_commands',
    'valve_saturations',
    'arm_refusals',
    'faults',
)


class Actuator:
    """The contract side of one actuator, on ``node``, driving ``backend``.

    Parameters
    ----------
    node : the host node (``valve_driver``, ``plant``).
    backend : what is driven (opened by :meth:`start`, closed by :meth:`safe_state`).
    limits : the rig's safety limits.
    task : the diagnostics task name.
    arm_blocker : a reason arming is always refused ('' none; the dry run).
    auto_arm : arm once, by itself, when arming is first allowed.
    health_prefix : prefix of the backend's health values in /diagnostics.
    on_sample : called in the spin thread after each published sample, ``(stamp, reading)``.
    extra_values : more /diagnostics values (the host's), called at each report.
    pressure_variance : the ``FluidPressure.variance`` published [Pa²] (0 = unknown).
    polled : read the backend from a steady timer at its period in the spin thread instead
        of a reader thread (a backend whose read does not block on I/O, the paced simulated
        plant: one thread, no wake-up waiting for the GIL).
    driven : no reader of its own: the process's loop calls :meth:`read_direct` (the
        composed real-time loop, :class:`~ehs_runtime.direct_loop.DirectLoop`, through an
        :class:`~ehs_hardware.direct_source.ActuatorSource`).
    """

    def __init__(
        self,
        node: Node,
        backend: ActuatorBackend,
        limits: SafetyLimits,
        *,
        task: str,
        arm_blocker: str = '',
        auto_arm: bool = False,
        health_prefix: str = '',
        on_sample: Callable[[int, SensorReading], None] | None = None,
        extra_values: Callable[[], dict[str, object]] | None = None,
        pressure_variance: float = 0.0,
        polled: bool = False,
        driven: bool = False,
    ) -> None:
        self.node = node
        self.backend = backend
        self.limits = limits
        self.supervisor = SafetySupervisor(limits, backend.period)
        self.arm_blocker = arm_blocker
        self.auto_arm = auto_arm and not arm_blocker
        self._on_sample_hook = on_sample
        self._T = round(backend.period * NS_PER_S)
        self._log = node.get_logger()
        self.counters: dict[str, int] = dict.fromkeys(COUNTERS, 0)
        self._judge = CommandJudge(self._T, limits.max_command_age, self.counters)
        self._publisher = SensorPublisher(node, self._T, pressure_variance)
        on_command = wire.decoded(wire.read_joint_state, self._on_command, self._judge.malformed)
        self._sub_command = contract.subscribe_valve_command(node, on_command)
        self._srv_arm = node.create_service(SetBool, contract.SERVICE_VALVE_ARM, self._on_arm)

        # The newest sample and the grid's anchor.
        self.newest: SensorReading | None = None
        self.newest_stamp: int | None = None
        self._anchor: tuple[int, int, int] | None = None  # (boot_id, seq, stamp)
        self._status = ActuatorStatus(
            backend,
            self.counters,
            arm_blocker=arm_blocker,
            health_prefix=health_prefix,
            extra_values=extra_values,
        )
        self.diagnostics = Diagnostics(
            node, self._report, task=task, hardware_id=backend.hardware_id
        )
        mode = 'driven' if driven else 'polled' if polled else 'thread'
        self._reader = SampleReader(node, backend, self._on_samples, self._on_sample, mode)
        self._inbox = self._reader.inbox  # samples read, not yet taken
        self._supervise_timer = node.create_timer(
            _SUPERVISE_PERIOD, self._supervise, clock=steady_clock()
        )
        self._closed = False

    def start(self) -> None:
        """Open the backend and start reading samples."""
        self.backend.open()
        self._reader.start()

    def read_direct(self, timeout: float) -> bool:
        """``driven``: wait up to ``timeout`` [s] for new samples and answer them in this
        thread (:class:`~ehs_hardware.direct_source.ActuatorSource`); whether any came."""
        return self._reader.read_driven(timeout)

    def attach_timing(self, timing: Callable[[], dict[str, object]]) -> None:
        """Report a direct loop's ``timing()`` on /diagnostics."""
        self._status.timing = timing

    # -- samples (spin thread) -------------------------------------------------------------
    def _stamp_of(self, r: SensorReading) -> int:
        """Sample-grid stamp of ``r``: k·T from the first sample, continued across reboots."""
        anchor = self._anchor
        if anchor is None or anchor[0] != r.boot_id:
            stamp = 0 if self.newest_stamp is None else self.newest_stamp + self._T
            self._anchor = (r.boot_id, r.seq, stamp)
            return stamp
        return anchor[2] + seq_diff(r.seq, anchor[1]) * self._T

    def _on_samples(self) -> None:
        inbox = self._inbox
        ok = self.node.context.ok
        while inbox and ok():  # a stop (SIGTERM) shuts the context down: publish no more
            r = inbox.popleft()
            if inbox:
                self._supersede(r)
            else:
                self._on_sample(r)

    def _supersede(self, r: SensorReading) -> None:
        """A newer sample is already waiting behind ``r``: check ``r`` for faults (a reboot
        or an E-stop in it is not lost) and publish the ``valve/applied`` of the period it
        ends, as the backend reported it, but neither its sensors nor an answer. A loop
        that fell behind answers the newest sample, never a backlog of old ones (their
        commands would be late, refused as old by a board, and keep the loop behind); the
        sensor samples are missing from the record (counted as ``superseded_samples``)."""
        prev, prev_stamp = self.newest, self.newest_stamp
        stamp = self._stamp_of(r)
        if prev_stamp is not None and stamp <= prev_stamp:
            return
        self.counters['superseded_samples'] += 1
        self.newest, self.newest_stamp = r, stamp
        if prev is not None and prev_stamp is not None and prev.boot_id == r.boot_id:
            self._publisher.applied(prev, prev_stamp, r, stamp)
        cause = self.supervisor.sample_fault(r, prev)
        if cause:
            self._fault(cause)

    def _on_sample(self, r: SensorReading) -> None:
        prev, prev_stamp = self.newest, self.newest_stamp
        stamp = self._stamp_of(r)
        if prev_stamp is not None and stamp <= prev_stamp:
            return  # the link hands out only newer frames; a guard against a bad anchor
        self.newest, self.newest_stamp = r, stamp
        self._judge.remember(stamp, r)
        self.counters['samples'] += 1
        if prev is not None and prev_stamp is not None and prev.boot_id == r.boot_id:
            self._publisher.applied(prev, prev_stamp, r, stamp)
        self._publisher.sensors(stamp, r)
        if self._on_sample_hook is not None:
            self._on_sample_hook(stamp, r)
        sup = self.supervisor
        if prev is not None:  # disarmed too: the operator sees a fault whenever it happens
            cause = sup.sample_fault(r, prev)
            if cause:
                self._fault(cause)
        if not sup.armed:
            self.backend.write(0.0, arm=False, answers=r)
            self.counters['standby_commands'] += 1

    # -- commands --------------------------------------------------------------------------
    def _on_command(self, fields: wire.JointStateFields) -> None:
        judged = self._judge.judge(fields, self.newest_stamp)
        if judged is None:
            return
        t_ns, u = judged
        c = self.counters
        if not math.isfinite(u):
            c['nonfinite_commands'] += 1
            self._fault(f'non-finite valve/command {u!r} at t = {t_ns} ns')
            return
        now = time.monotonic_ns()
        answered = self._judge.accept(t_ns, now)
        self.supervisor.command_valid(now)
        c['valid_commands'] += 1
        if not self.supervisor.armed:
            return  # standby: the actuator answers every sample itself
        report = self.backend.write(u, arm=True, answers=answered)
        c['armed_commands'] += 1
        if report.saturated:
            c['valve_saturations'] += 1
        self._publisher.command_sent(report.seq, t_ns)

    # -- safety ----------------------------------------------------------------------------
    def _fault(self, cause: str) -> None:
        """Disarm, 0 V disarmed now, ERROR latched with the cause."""
        was_armed = self.supervisor.armed
        if self.supervisor.trip(cause):
            self.counters['faults'] += 1
            self._log.error(
                f'FAULT ({"armed" if was_armed else "disarmed"}): {cause}: valve 0 V, '
                'amplifier disabled; latched until valve/arm after the cause has cleared'
            )
            self.diagnostics.publish()
        if self.newest is not None:
            self.backend.write(0.0, arm=False, answers=self.newest)

    def _supervise(self) -> None:
        now = time.monotonic_ns()
        sup = self.supervisor
        cause = sup.tick_fault(now, self.newest, self.backend.silent())
        if cause:
            self._fault(cause)
        elif self.auto_arm and not sup.armed and not sup.latched and not self.refusal(now):
            self.auto_arm = False  # once: after a disarm or a fault, arming is explicit
            sup.arm(now)
            self._log.info('armed by itself (auto_arm): the controller streams')
            self.diagnostics.publish()

    def refusal(self, now_ns: int) -> str:
        """Why arming would be refused now ('' when it would not)."""
        if self.arm_blocker:
            return self.arm_blocker
        prev = self._judge.samples.get((self.newest_stamp or 0) - self._T)
        return self.supervisor.arm_refusal(now_ns, self.newest, prev, self.backend.silent())

    def _on_arm(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        sup = self.supervisor
        if not request.data:
            sup.disarm()
            self.auto_arm = False
            if self.newest is not None:
                self.backend.write(0.0, arm=False, answers=self.newest)
            response.success, response.message = True, 'disarmed'
            self._log.info('disarmed by valve/arm false')
            return response
        if sup.armed:
            response.success, response.message = True, 'already armed'
            return response
        now = time.monotonic_ns()
        reason = self.refusal(now)
        if reason:
            self.counters['arm_refusals'] += 1
            response.success, response.message = False, f'refused: {reason}'
            self._log.warning(f'arm refused: {reason}')
            return response
        cleared = sup.latched
        sup.arm(now)
        self.auto_arm = False
        response.success = True
        response.message = 'armed' + (f' (cleared latched fault: {cleared})' if cleared else '')
        self._log.info(response.message)
        self.diagnostics.publish()
        return response

    def safe_state(self) -> None:
        """0 V and amplifier disabled (every exit path): stop reading, put the backend in
        its safe state, publish the ``valve/applied`` that shows it and close the backend.
        The host process then waits for every reader to have it all (``run_nodes``:
        ``wait_for_readers``, while the context is up: the host takes SIGINT/SIGTERM
        itself)."""
        first, self._closed = not self._closed, True
        if first:  # once, whichever exit path comes first
            self.supervisor.disarm()
            self._reader.stop()
            try:
                self.backend.safe()
                self._publish_safe_state()
            finally:
                self.backend.close()

    # -- reporting -------------------------------------------------------------------------
    def _report(self) -> Report:
        latency = self._judge.take_latency()
        return self._status.report(self.supervisor, self.auto_arm, self.newest, latency)

    def _publish_safe_state(self, timeout: float = 1.0) -> None:
        """After the safe command, the record's end: ``valve/applied`` of every period from
        the newest published sample on, until a period ends with the amplifier disabled as
        the backend reports it (the board's frame, the simulated valve). Bounded by
        ``timeout`` [s] of reading (a board silent that long: the record ends at its last
        report, logged); nothing when the context is down, no sample was published, or the
        reader thread did not stop (two readers of one backend)."""
        prev, prev_stamp = self.newest, self.newest_stamp
        if prev is None or prev_stamp is None or self._reader.alive:
            return
        if not self.node.context.ok():
            return
        pending = collections.deque(self._inbox)  # read before the stop, not yet published
        self._inbox.clear()
        deadline = time.monotonic() + timeout
        while True:
            after_safe = not pending
            if pending:
                r: SensorReading | None = pending.popleft()
            else:
                left = deadline - time.monotonic()
                if left <= 0.0:
                    self._log.warning(
                        f'no sample reported the safe state within {timeout:g} s: the '
                        f'record ends at the last report ({prev.applied.u:g} V applied)'
                    )
                    break  # nothing more is claimed
                try:
                    r = self.backend.read(min(left, READ_TIMEOUT))
                except (OSError, RuntimeError):
                    break
            if r is None:
                continue
            if r.boot_id != prev.boot_id:
                break  # a reboot: its first sample has no period to report
            stamp = self._stamp_of(r)
            if stamp <= prev_stamp:
                continue
            self._publisher.applied(prev, prev_stamp, r, stamp)
            prev, prev_stamp = r, stamp
            applied = r.applied
            if after_safe and not applied.amplifier_enabled and applied.switch_time_ns < r.time_ns:
                break  # the periods published end in the safe state (a switch at r's own
                # instant shows only in the period after it: one more sample)
