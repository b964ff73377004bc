# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The plant node's lockstep loop: the simulated plant as the time master (docs/spec.md §6).

``sim/start`` (std_srvs/Trigger), or ``autostart``, publishes sample 0; for each sample k the
loop publishes valve/applied (stamp t_(k-1), not at k = 0), then encoder, pressure/a,
pressure/b, sim/truth and /clock at t_k, and waits for the valve/command stamped t_k, which it
integrates over [t_k, t_k + T]. Commands with another stamp are counted and ignored. A run of
``samples`` samples ends after the last command: the final diagnostics status (acknowledged
by every reader, up to 1 s), then the last valve/applied, then the host's ``on_complete``.

The loop is armed from the start (``valve/arm`` false makes it apply 0 V until ``valve/arm``
true). Messages are written and valve/command is read as serialized CDR with
:mod:`ehs_runtime.wire`; a valve/command that is not a valid JointState is counted
(``malformed_commands``) and ignored.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState
from std_srvs.srv import SetBool, Trigger

from ehs_plant.simulator import PlantSimulator
from ehs_runtime import contract, wire
from ehs_runtime.diagnostics import Diagnostics, RateMeter, Report, StatusRule
from ehs_runtime.intra_process import raw_publication
from ehs_runtime.ros_params import RuntimeParameters
from ehs_runtime.spinner import steady_clock
from ehs_runtime.throttled_log import ThrottledLog
from ehs_runtime.timebase import NS_PER_S, period_ns

__all__ = ['LockstepLoop']

_HARDWARE_ID = 'ehs_sim'
_STATUS_ACK_TIMEOUT = 1.0  # [s] for the final status, before the last valve/applied
_VALVE = contract.VALVE_NAME.encode()


class LockstepLoop:
    """The lockstep topics, services and loop state on ``node``, stepping ``sim``.

    Parameters
    ----------
    node : the host node (``plant``).
    sim : the simulated plant.
    live_params : the host's run-time parameters (applied before each integrated period).
    period : control period T [s]; ``samples``: the run's samples (0 = unbounded).
    autostart, resend_timeout, lockstep_timeout : the plant node's settings of these names.
    noise_variance : the ``FluidPressure.variance`` published [Pa²].
    on_complete : called once the run is complete (after the last valve/applied).
    """

    def __init__(
        self,
        node: Node,
        sim: PlantSimulator,
        live_params: RuntimeParameters,
        *,
        period: float,
        samples: int,
        autostart: bool,
        resend_timeout: float,
        lockstep_timeout: float,
        noise_variance: float,
        on_complete: Callable[[], None],
    ) -> None:
        self.node = node
        self.sim = sim
        self.live_params = live_params
        self._T = period_ns(period)
        self._dt = self._T / NS_PER_S
        self._samples = samples
        self._autostart = autostart
        self._resend_timeout = resend_timeout
        self._lockstep_timeout = lockstep_timeout
        self._on_complete = on_complete
        self._log = node.get_logger()
        # Per-sample messages: throttled before the logger.
        self._log_command = ThrottledLog(self._log)
        self.armed = True  # armed from the start (valve/arm false: 0 V applied)
        self.k = 0  # index of the sample whose command is awaited
        self._create_topics(noise_variance)

        # Loop state and counters (reported on /diagnostics).
        self.started = False
        self.finished = False
        self.steps = 0
        self.stale_commands = 0  # stamp older than awaited
        self.future_commands = 0  # stamp beyond the current sample
        self.early_commands = 0  # before the start or after the end
        self.rejected_commands = 0  # NaN/inf (or no valve effort): 0 V applied
        self.malformed_commands = 0  # not a serialized JointState: ignored
        self.stalls = 0  # lockstep_timeout expiries
        self._stalled = False
        self._published_at = 0  # steady ns when the awaited sample went out
        self.resends = 0  # awaited samples published once more (resend_timeout)
        self._resent_at = 0  # steady ns of the last resend of the awaited sample
        self._last_sample: tuple[bytes, bytes, bytes, bytes, bytes] = (b'',) * 5
        self._rate = RateMeter()
        self._status = StatusRule()
        self.diagnostics = Diagnostics(
            node, self._report, task='plant loop', hardware_id=_HARDWARE_ID
        )
        self._supervisor = node.create_timer(0.05, self._supervise, clock=steady_clock())
        self._log.info(
            f'lockstep plant ready: T = {period} s, '
            f'{samples or "unbounded"} samples; waiting for '
            f'{"a valve/command publisher" if autostart else contract.SERVICE_SIM_START}'
        )

    def _create_topics(self, noise_variance: float) -> None:
        """The contract's topics and ``valve/arm``, with the payloads' CDR templates."""
        node, qos = self.node, contract.LOOP_QOS
        self._pub_applied = node.create_publisher(JointState, contract.TOPIC_VALVE_APPLIED, qos)
        self._pub_encoder = node.create_publisher(JointState, contract.TOPIC_ENCODER, qos)
        self._pub_pa = node.create_publisher(FluidPressure, contract.TOPIC_PRESSURE_A, qos)
        self._pub_pb = node.create_publisher(FluidPressure, contract.TOPIC_PRESSURE_B, qos)
        self._pub_truth = node.create_publisher(JointState, contract.TOPIC_SIM_TRUTH, qos)
        self._pub_clock = node.create_publisher(Clock, contract.TOPIC_CLOCK, qos)
        self._sub_command = contract.subscribe_valve_command(node, self._on_command)
        self._srv_arm = node.create_service(SetBool, contract.SERVICE_VALVE_ARM, self._on_arm)

        self._encode_applied = wire.JointStateEncoder([contract.VALVE_NAME], 'effort').encode
        self._encode_encoder = wire.JointStateEncoder([contract.JOINT_NAME], 'position').encode
        self._encode_pa = wire.FluidPressureEncoder(
            contract.CHAMBER_A_FRAME, noise_variance
        ).encode
        self._encode_pb = wire.FluidPressureEncoder(
            contract.CHAMBER_B_FRAME, noise_variance
        ).encode
        self._encode_truth = wire.JointStateEncoder(contract.TRUTH_NAMES, 'position').encode
        self._encode_clock = wire.ClockEncoder().encode
        self._send_applied = raw_publication(node, self._pub_applied)
        self._send_encoder = raw_publication(node, self._pub_encoder)
        self._send_pa = raw_publication(node, self._pub_pa)
        self._send_pb = raw_publication(node, self._pub_pb)
        self._send_truth = raw_publication(node, self._pub_truth)
        self._send_clock = raw_publication(node, self._pub_clock)

    # -- publishing ---------------------------------------------------------------------

    def _publish_applied(self, t_ns: int, u: float) -> None:
        self._send_applied(self._encode_applied(t_ns, u))

    def _publish_sample(self, k: int) -> None:
        """Sensors, truth and /clock at t_k, in the contract's order."""
        t_ns = k * self._T
        y = self.sim.measure()
        x1, x2, x3, d1, d2 = self.sim.truth()
        encoder = self._encode_encoder(t_ns, y.theta)
        pa = self._encode_pa(t_ns, y.p_a)
        pb = self._encode_pb(t_ns, y.p_b)
        truth = self._encode_truth(t_ns, x1, x2, x3, d1, d2)
        clock = self._encode_clock(t_ns)
        self._last_sample = (encoder, pa, pb, truth, clock)
        self._resend_sample()

    def _resend_sample(self) -> None:
        """The awaited sample (once more: the very bytes, same stamp, same values)."""
        encoder, pa, pb, truth, clock = self._last_sample
        self._send_encoder(encoder)
        self._send_pa(pa)
        self._send_pb(pb)
        self._send_truth(truth)
        self._send_clock(clock)

    # -- the loop -----------------------------------------------------------------------

    def on_start(self, response: Trigger.Response) -> Trigger.Response:
        """``sim/start``: start the run unless it has started."""
        if self.started:
            response.success = False
            response.message = f'already started (awaiting sample {self.k})'
            return response
        self._start()
        response.success = True
        response.message = f'started: {self._samples or "unbounded"} samples of {self._dt} s'
        return response

    def _start(self) -> None:
        self.started = True
        self.k = 0
        self._published_at = time.monotonic_ns()
        self._publish_sample(0)
        self._log.info('lockstep run started (sample 0 published)')

    def _on_command(self, buf: bytes) -> None:
        try:
            t_ns, names, _position, _velocity, effort = wire.read_joint_state(buf)
        except wire.MalformedMessageError as exc:
            self.malformed_commands += 1
            self._log_command.warning(f'ignored a malformed valve/command: {exc}')
            return
        u = wire.labelled(names, effort, _VALVE)  # NaN without a servo_valve effort: rejected
        self._lockstep_command(t_ns, u)

    def _on_arm(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        """Armed from the start; false applies 0 V until true again."""
        self.armed = bool(request.data)
        response.success = True
        response.message = 'armed' if self.armed else 'disarmed: 0 V applied'
        self._log.info(f'valve/arm: {response.message}')
        return response

    def _lockstep_command(self, t_ns: int, u: float) -> None:
        if not self.started or self.finished:
            self.early_commands += 1
            return
        awaited = self.k * self._T
        if t_ns != awaited:
            if t_ns < awaited:
                self.stale_commands += 1
            else:
                self.future_commands += 1
            return
        if not math.isfinite(u):
            self.rejected_commands += 1
            self._log_command.warning(
                f'rejected non-finite command {u!r} at t = {t_ns} ns: 0 V applied'
            )
        if self.live_params.pending:
            self.live_params.apply_pending()
        u_applied = self.sim.step(u if self.armed else 0.0, self._dt)
        self.steps += 1
        if self._stalled:
            self._stalled = False
            self._log.info(f'command for sample {self.k} arrived: loop resumed')
        self.k += 1
        if self._samples and self.k >= self._samples:
            self._finish(awaited, u_applied)
            return
        self._publish_applied(awaited, u_applied)
        self._published_at = time.monotonic_ns()
        self._publish_sample(self.k)

    def _finish(self, t_last: int, u_last: float) -> None:
        """End of a run: the final status (acknowledged), then the last valve/applied."""
        self.finished = True
        # The final status goes first and is acknowledged (held by every reader) before the
        # last valve/applied is sent, so whoever has seen the last sample has the status too.
        self.diagnostics.publish()
        self.diagnostics.publisher.wait_for_all_acked(
            Duration(nanoseconds=int(_STATUS_ACK_TIMEOUT * 1e9))
        )
        # Every reader (the recorder too, possibly lagging under load) acknowledges the
        # process's publications before its nodes go (run_nodes: wait_for_readers); composed,
        # the last samples' are still held by the in-process bus here.
        self._publish_applied(t_last, u_last)
        self._log.info(
            f'lockstep run complete: {self.k} samples ({self.k * self._dt:g} s), '
            f'{self.rejected_commands} rejected, {self.stale_commands} stale commands'
        )
        self._on_complete()

    def _supervise(self) -> None:
        """Steady-clock check: autostart, the resend and the command timeout."""
        if not self.started:
            if (
                self._autostart
                and self.node.count_publishers(contract.TOPIC_VALVE_COMMAND) > 0
                and self._send_encoder.subscription_count() > 0  # in-process readers too
            ):
                self._start()
            return
        if self.finished:
            return
        now = time.monotonic_ns()
        since = (now - max(self._published_at, self._resent_at)) * 1e-9
        if since > self._resend_timeout:
            # a sample lost on the way (seen at t = 0 under load) would stall the graph:
            # receivers judge by stamp, so a sample they already have is stale to them
            self._resent_at = now
            self.resends += 1
            self._resend_sample()
            self._log_command.warning(
                f'no valve/command for sample {self.k} after {since:.2f} s: published it '
                'once more (same stamp, same values)'
            )
        if self._stalled:
            return
        waited = (now - self._published_at) * 1e-9
        if waited > self._lockstep_timeout:
            self._stalled = True
            self.stalls += 1
            self._log.error(
                f'no valve/command stamped t = {self.k * self._T} ns (sample {self.k}) '
                f'for {waited:.2f} s: nothing applied, waiting'
            )
            self.diagnostics.publish()

    def _report(self) -> Report:
        sim = self.sim
        values: dict[str, object] = {
            'mode': 'lockstep',
            'armed': self.armed,
            'sample': self.k,
            'rate_hz': self._rate.rate(self.steps),
            'steps': self.steps,
            'stale_commands': self.stale_commands,
            'future_commands': self.future_commands,
            'early_commands': self.early_commands,
            'rejected_commands': self.rejected_commands,
            'malformed_commands': self.malformed_commands,
            'valve_saturations': sim.saturation_count,
            'sqrt_clamps': sim.clamp_count,
            'stalls': self.stalls,
            'resends': self.resends,
        }
        state, fault = 'running', ''
        if not self.started:
            state = 'waiting for sim/start'
        elif self.finished:
            state = 'run complete'
        if self._stalled:
            fault = f'no valve/command for sample {self.k}'
        return self._status.report(
            values,
            state,
            fault=fault,
            anomalies=(
                (self.rejected_commands, 'rejected commands'),
                (self.stale_commands + self.future_commands, 'off-sample commands'),
                (self.malformed_commands, 'malformed commands'),
            ),
        )
