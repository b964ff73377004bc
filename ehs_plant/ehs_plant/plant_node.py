# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The simulated actuator as a ROS node: its side of the node-graph contract (docs/spec.md §6).

Node ``plant``, run in the ``/ehs`` namespace (``--ros-args -r __ns:=/ehs``); every topic name
is relative and comes from :mod:`ehs_plant.runtime.contract`. The physics is
:class:`~ehs_plant.simulator.PlantSimulator`; this module only owns the clock and the
messages (docs/topic_contract.md is the reference a valve driver implements).

Lockstep (default): the plant is the time master. ``sim/start`` (std_srvs/Trigger), or
``autostart``, publishes sample 0; for each sample k it publishes valve/applied (stamp
t_(k-1), not at k = 0), then encoder, pressure/a, pressure/b, sim/truth and /clock at t_k,
and waits for the valve/command stamped t_k, which it integrates over [t_k, t_k + T].
Commands with another stamp are counted and ignored. With ``duration`` > 0 the run is
``duration / period`` samples; after the last command it publishes the final diagnostics
status (and waits up to 1 s for every reader to hold it), the last valve/applied, waits for
every reader's acknowledgement, logs completion and exits 0.

Realtime: a steady-clock timer at 1/period; at each tick the plant integrates the period
that just elapsed with the command it held, publishes valve/applied for it and the sensors at
the new sample, and holds the latest fresh command for the next period (NaN/inf → 0 V and
counted; saturated at ``valve_limit``; no fresh command for ``watchdog_timeout`` → 0 V and
diagnostics ERROR). Stamps are ``k·T`` from the start of the steady clock, so latency is
``now − command stamp`` on that same time base.

Messages are written and valve/command is read as serialized CDR with :mod:`ehs_plant.runtime.wire`
(rclpy's message conversion would be most of the plant node's cost per sample). A
valve/command that is not a valid JointState is counted (``malformed_commands``) and ignored.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import ClassVar

from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState
from std_srvs.srv import Trigger

from ehs_plant.config import load_plant_defaults
from ehs_plant.errors import ParameterError
from ehs_plant.model import ModelParams
from ehs_plant.params import FieldError, Params, mode_param, param, period_param
from ehs_plant.runtime import contract, wire
from ehs_plant.runtime.diagnostics import (
    Diagnostics,
    RateMeter,
    Report,
    StatusRule,
)
from ehs_plant.runtime.node_runtime import (
    HelpRow,
    help_row,
    help_rows,
    model_file_row,
    run_node,
    steady_clock,
)
from ehs_plant.runtime.ros_params import (
    RuntimeParameters,
    declare_overrides,
    from_parameters,
    model_from_parameters,
    override_specs,
    unused_overrides,
)
from ehs_plant.runtime.throttled_log import ThrottledLog
from ehs_plant.simulator import Disturbance, PlantConfig, PlantSimulator
from ehs_plant.timebase import NS_PER_S, SampledRun

__all__ = ['PlantNode', 'PlantNodeSettings', 'main']

_HARDWARE_ID = 'ehs_sim'
#: Wall time the plant waits at the end of a lockstep run for every reader to acknowledge [s].
FINAL_ACK_TIMEOUT = 10.0
_STATUS_ACK_TIMEOUT = 1.0  # [s] for the final status, before the last valve/applied
_VALVE = contract.VALVE_NAME.encode()


@dataclass(frozen=True)
class PlantNodeSettings(Params, SampledRun):
    """Clock and safety settings of the plant node (the physics is in the other dataclasses).

    Parameters
    ----------
    mode : 'lockstep' or 'realtime'.
    period : control period T [s], a whole number of nanoseconds.
    duration : run length [s], a whole number of periods; 0 = until stopped.
    autostart : lockstep: start without ``sim/start`` once valve/command has a publisher and
        encoder a subscriber.
    watchdog_timeout : realtime: no fresh command for this long [s] → valve 0, ERROR.
    lockstep_timeout : lockstep: no command for the current sample for this long [s] → ERROR.
    """

    what: ClassVar[str] = 'plant node'

    mode: str = mode_param(
        "'lockstep' (the plant is the time master) or 'realtime' (steady clock at 1/period)"
    )
    period: float = period_param('control period T')
    duration: float = param(
        0.0,
        'run length; 0 = until stopped (lockstep: exit 0 after the last sample)',
        unit='s',
        ge=0.0,
        le=1.0e6,
        constraints='a whole number of periods',
    )
    autostart: bool = param(
        False,
        'lockstep: start without sim/start once valve/command has a publisher and encoder a '
        'subscriber',
    )
    watchdog_timeout: float = param(
        0.1,
        'realtime: no fresh command for this long -> valve 0, diagnostics ERROR',
        unit='s',
        ge=1.0e-6,
        le=3600.0,
    )
    max_command_age: float = param(
        1.5,
        'realtime: a command stamped more than this many periods before the current sample '
        'is rejected (only a valid command feeds the watchdog)',
        unit='T',
        gt=0.0,
        le=1000.0,
    )
    lockstep_timeout: float = param(
        2.0,
        'lockstep: no command for the current sample for this long -> error logged, '
        'diagnostics ERROR (nothing is applied meanwhile)',
        unit='s',
        ge=1.0e-3,
        le=3600.0,
    )

    def validate(self) -> None:
        n = round(self.duration / self.period)
        if abs(n * self.period - self.duration) > 1e-9 * max(1.0, self.duration):
            raise FieldError(
                'duration', f'must be a whole number of periods ({self.period} s)', self.duration
            )


#: How the ``true_*`` deviations describe themselves.
_TRUE_WHAT = 'true-plant value of the '


class PlantNode(Node):
    """Simulated plant: publishes sensors and ground truth, applies valve commands."""

    @staticmethod
    def parameter_help() -> list[HelpRow]:
        """What ``__init__`` declares, for ``--help`` (no node is created; lockstep defaults)."""
        defaults = load_plant_defaults()
        return [
            *help_rows(PlantNodeSettings, defaults=defaults['node']),
            *help_rows(PlantConfig, defaults=defaults['plant']),
            *help_rows(
                Disturbance, prefix='disturbance.', defaults=defaults['disturbance'], writable=True
            ),
            model_file_row(),
            *(
                help_row(f'true_{name}', float, 0.0, spec)
                for name, spec in override_specs(ModelParams, _TRUE_WHAT)
            ),
        ]

    def __init__(self) -> None:
        super().__init__('plant')
        # Per-sample messages: throttled before the logger (rclpy's throttle costs ~2 ms).
        self._log_command = ThrottledLog(self.get_logger())
        # disturbance.* may change at run time (applied before the next integrated period).
        self.live_params = RuntimeParameters(self)
        self.settings = from_parameters(
            self, PlantNodeSettings, defaults=load_plant_defaults()['node']
        )
        defaults = load_plant_defaults(self.settings.mode)  # valve_limit depends on the mode
        config = from_parameters(self, PlantConfig, defaults=defaults['plant'])
        disturbance = self.live_params.declare(
            Disturbance,
            prefix='disturbance.',
            defaults=defaults['disturbance'],
            on_change=self._set_disturbance,
        )
        self.nominal = model_from_parameters(self)
        overrides = declare_overrides(self, ModelParams, prefix='true_', what=_TRUE_WHAT)
        try:
            self.true_params = self.nominal.with_overrides(overrides)
        except ValueError as exc:
            names = ', '.join(f'true_{n}' for n in sorted(overrides))
            raise ParameterError(f'parameters {names}: {exc}') from None
        for name in unused_overrides(self):
            self.get_logger().warning(f'parameter {name!r} is not a parameter of the plant')

        self.sim = PlantSimulator(self.true_params, disturbance, config)
        self.exit_code: int | None = None
        s = self.settings
        self._lockstep = s.mode == 'lockstep'
        self._T = s.period_ns
        self._dt = self._T / NS_PER_S
        self._max_age_ns = round(s.max_command_age * self._T)
        self._samples = s.samples
        self._noise_variance = config.pressure_noise_std**2

        qos = contract.LOOP_QOS
        self._pub_applied = self.create_publisher(JointState, contract.TOPIC_VALVE_APPLIED, qos)
        self._pub_encoder = self.create_publisher(JointState, contract.TOPIC_ENCODER, qos)
        self._pub_pa = self.create_publisher(FluidPressure, contract.TOPIC_PRESSURE_A, qos)
        self._pub_pb = self.create_publisher(FluidPressure, contract.TOPIC_PRESSURE_B, qos)
        self._pub_truth = self.create_publisher(JointState, contract.TOPIC_SIM_TRUTH, qos)
        self._pub_clock = (
            self.create_publisher(Clock, contract.TOPIC_CLOCK, qos) if self._lockstep else None
        )
        self._sub_command = contract.subscribe_valve_command(self, self._on_command)
        self._srv_start = self.create_service(Trigger, contract.SERVICE_SIM_START, self._on_start)

        # The payloads' CDR templates (ehs_plant.runtime.wire) and the raw publish functions.
        self._encode_applied = wire.JointStateEncoder([contract.VALVE_NAME], 'effort').encode
        self._encode_encoder = wire.JointStateEncoder([contract.JOINT_NAME], 'position').encode
        self._encode_pa = wire.FluidPressureEncoder(
            contract.CHAMBER_A_FRAME, self._noise_variance
        ).encode
        self._encode_pb = wire.FluidPressureEncoder(
            contract.CHAMBER_B_FRAME, self._noise_variance
        ).encode
        self._encode_truth = wire.JointStateEncoder(contract.TRUTH_NAMES, 'position').encode
        self._encode_clock = wire.ClockEncoder().encode
        self._send_applied = self._pub_applied.handle.publish_raw
        self._send_encoder = self._pub_encoder.handle.publish_raw
        self._send_pa = self._pub_pa.handle.publish_raw
        self._send_pb = self._pub_pb.handle.publish_raw
        self._send_truth = self._pub_truth.handle.publish_raw
        self._send_clock = (
            self._pub_clock.handle.publish_raw if self._pub_clock is not None else None
        )

        # Loop state and counters (reported on /diagnostics).
        self.k = 0  # index of the sample whose command is awaited (lockstep) / last published
        self.started = False
        self.finished = False
        self.steps = 0
        self.stale_commands = 0  # stamp older than awaited (lockstep) / than the last taken
        self.future_commands = 0  # stamp beyond the current sample
        self.early_commands = 0  # before the start or after the end
        self.old_commands = 0  # realtime: older than max_command_age against the sample
        self.rejected_commands = 0  # NaN/inf (or no valve effort): 0 V applied
        self.malformed_commands = 0  # not a serialized JointState: ignored
        self.stalls = 0  # lockstep_timeout expiries
        self.watchdog_trips = 0
        self.overruns = 0  # realtime: ticks missed
        self._stalled = False
        self._published_at = 0  # steady ns when the awaited sample went out
        self._u_hold = 0.0  # realtime: command applied over the running period
        self._u_latest = 0.0
        self._cmd_stamp = -1
        self._cmd_rx_ns: int | None = None
        self._watchdog_tripped = True
        self._t0 = 0
        self._lat_max = 0.0
        self._lat_sum = 0.0
        self._lat_n = 0
        self._jit_max = 0.0
        self._jit_sum = 0.0
        self._jit_n = 0
        self._rate = RateMeter()
        self._status = StatusRule()
        self.diagnostics = Diagnostics(
            self, self._report, task='plant loop', hardware_id=_HARDWARE_ID
        )

        steady = steady_clock()
        if self._lockstep:
            self._supervisor = self.create_timer(0.05, self._supervise, clock=steady)
            self.get_logger().info(
                f'lockstep plant ready: T = {s.period} s, '
                f'{self._samples or "unbounded"} samples; waiting for '
                f'{"a valve/command publisher" if s.autostart else contract.SERVICE_SIM_START}'
            )
        else:
            # Time 0 is the first tick, so that start-up does not count as overruns.
            self._tick_timer = self.create_timer(s.period, self._tick, clock=steady)
            self.get_logger().info(
                f'realtime plant running at {1.0 / s.period:g} Hz, valve limit '
                f'{config.valve_limit} V, watchdog {s.watchdog_timeout} s'
            )

    # -- publishing ---------------------------------------------------------------------

    def _publish_applied(self, t_ns: int, u: float) -> None:
        self._send_applied(self._encode_applied(t_ns, u))

    def _publish_sample(self, k: int) -> None:
        """Sensors, truth and (lockstep) /clock at t_k, in the contract's order."""
        t_ns = k * self._T
        y = self.sim.measure()
        x1, x2, x3, d1, d2 = self.sim.truth()
        encoder = self._encode_encoder(t_ns, y.theta)
        pa = self._encode_pa(t_ns, y.p_a)
        pb = self._encode_pb(t_ns, y.p_b)
        truth = self._encode_truth(t_ns, x1, x2, x3, d1, d2)
        send_clock = self._send_clock
        clock = self._encode_clock(t_ns) if send_clock is not None else None
        self._send_encoder(encoder)
        self._send_pa(pa)
        self._send_pb(pb)
        self._send_truth(truth)
        if send_clock is not None and clock is not None:
            send_clock(clock)

    # -- lockstep -----------------------------------------------------------------------

    def _on_start(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if not self._lockstep:
            response.success = True
            response.message = 'realtime plant: already running'
            return response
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
        self.get_logger().info('lockstep run started (sample 0 published)')

    def _on_command(self, buf: bytes) -> None:
        try:
            t_ns, names, _position, _velocity, effort = wire.read_joint_state(buf)
        except wire.MalformedMessageError as exc:
            self.malformed_commands += 1
            self._log_command.warning(f'ignored a malformed valve/command: {exc}')
            return
        u = wire.labelled(names, effort, _VALVE)  # NaN without a servo_valve effort: rejected
        if self._lockstep:
            self._lockstep_command(t_ns, u)
        else:
            self._realtime_command(t_ns, u)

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
        u_applied = self.sim.step(u, self._dt)
        self.steps += 1
        if self._stalled:
            self._stalled = False
            self.get_logger().info(f'command for sample {self.k} arrived: loop resumed')
        self.k += 1
        if self._samples and self.k >= self._samples:
            self._finish(awaited, u_applied)
            return
        self._publish_applied(awaited, u_applied)
        self._published_at = time.monotonic_ns()
        self._publish_sample(self.k)

    def _finish(self, t_last: int, u_last: float) -> None:
        """End of a lockstep run: the final status, the last valve/applied, every ack."""
        self.finished = True
        deadline = time.monotonic() + FINAL_ACK_TIMEOUT
        # The final status goes first and is acknowledged (held by every reader) before the
        # last valve/applied is sent, so whoever has seen the last sample has the status too.
        self.diagnostics.publish()
        self.diagnostics.publisher.wait_for_all_acked(
            Duration(nanoseconds=int(_STATUS_ACK_TIMEOUT * 1e9))
        )
        self._publish_applied(t_last, u_last)
        # Let every reader (the recorder too, possibly lagging under load) acknowledge.
        for pub in (
            self._pub_applied,
            self._pub_encoder,
            self._pub_pa,
            self._pub_pb,
            self._pub_truth,
            self._pub_clock,
            self.diagnostics.publisher,
        ):
            left = deadline - time.monotonic()
            if pub is not None and left > 0.0:
                pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
        self.get_logger().info(
            f'lockstep run complete: {self.k} samples ({self.k * self._dt:g} s), '
            f'{self.rejected_commands} rejected, {self.stale_commands} stale commands'
        )
        self.exit_code = 0

    def _supervise(self) -> None:
        """Steady-clock check: autostart, and the lockstep command timeout."""
        s = self.settings
        if not self.started:
            if (
                s.autostart
                and self._sub_command.get_publisher_count() > 0
                and self._pub_encoder.get_subscription_count() > 0
            ):
                self._start()
            return
        if self.finished or self._stalled:
            return
        waited = (time.monotonic_ns() - self._published_at) * 1e-9
        if waited > s.lockstep_timeout:
            self._stalled = True
            self.stalls += 1
            self.get_logger().error(
                f'no valve/command stamped t = {self.k * self._T} ns (sample {self.k}) '
                f'for {waited:.2f} s: nothing applied, waiting'
            )
            self.diagnostics.publish()

    # -- realtime -----------------------------------------------------------------------

    def _realtime_command(self, t_ns: int, u: float) -> None:
        now = time.monotonic_ns()
        if not self.started:
            self.early_commands += 1
            return
        if t_ns <= self._cmd_stamp:
            self.stale_commands += 1
            return
        newest = self.k * self._T
        if t_ns > newest:
            self.future_commands += 1
            return
        if newest - t_ns > self._max_age_ns:
            self.old_commands += 1
            return
        self._cmd_stamp = t_ns
        latency = (now - self._t0 - t_ns) * 1e-9
        self._lat_max = max(self._lat_max, latency)
        self._lat_sum += latency
        self._lat_n += 1
        if not math.isfinite(u):
            self.rejected_commands += 1
            self._log_command.warning(f'rejected non-finite command {u!r}: 0 V')
            self._u_latest = 0.0  # and it does not feed the watchdog
            return
        self._cmd_rx_ns = now  # only a valid command feeds the watchdog
        self._u_latest = u

    def _tick(self) -> None:
        now = time.monotonic_ns()
        if not self.started:
            self.started = True
            self._t0 = now
            self._publish_sample(0)
            return
        due = self._t0 + (self.k + 1) * self._T
        if now < due:
            return
        k_new = (now - self._t0) // self._T
        jitter = (now - due) * 1e-9  # lateness of this tick; a period or more = overruns
        self._jit_max = max(self._jit_max, jitter)
        self._jit_sum += jitter
        self._jit_n += 1
        missed = k_new - self.k - 1
        if missed > 0:
            self.overruns += missed
        if missed > 1000:  # suspended for over a second: do not replay it all
            self.k = k_new - 1
        u = self._u_hold
        if self.live_params.pending:
            self.live_params.apply_pending()
        while self.k < k_new:
            u_applied = self.sim.step(u, self._dt)
            self.steps += 1
            self._publish_applied(self.k * self._T, u_applied)
            self.k += 1
        self._publish_sample(self.k)
        self._u_hold = self._select_command(now)
        if self._samples and self.k >= self._samples:
            self.get_logger().info(f'realtime run complete: {self.k} samples')
            self._u_hold = 0.0
            self.exit_code = 0

    def _select_command(self, now: int) -> float:
        """The command to hold over the next period: the latest fresh one, else 0 V."""
        fresh = (
            self._cmd_rx_ns is not None
            and (now - self._cmd_rx_ns) * 1e-9 <= self.settings.watchdog_timeout
        )
        if fresh:
            if self._watchdog_tripped:
                self._watchdog_tripped = False
                if self.watchdog_trips:
                    self.get_logger().info('fresh valve/command again: watchdog cleared')
            return self._u_latest
        if not self._watchdog_tripped:
            self._watchdog_tripped = True
            self.watchdog_trips += 1
            self.get_logger().error(
                f'no fresh valve/command for {self.settings.watchdog_timeout} s: valve 0 V'
            )
        return 0.0

    def _set_disturbance(self, disturbance: Disturbance) -> None:
        """A run-time change of ``disturbance.*`` (at a sample boundary)."""
        self.sim.disturbance = disturbance

    # -- safety and diagnostics ---------------------------------------------------------

    def safe_state(self) -> None:
        """Valve to 0 V (called on every exit); a valve driver writes 0 V to the hardware."""
        self._u_hold = 0.0
        self._u_latest = 0.0

    def _report(self) -> Report:
        sim = self.sim
        values: dict[str, object] = {
            'mode': self.settings.mode,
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
        }
        state, fault = 'running', ''
        if self._lockstep:
            values['stalls'] = self.stalls
            if not self.started:
                state = 'waiting for sim/start'
            elif self.finished:
                state = 'run complete'
            if self._stalled:
                fault = f'no valve/command for sample {self.k}'
        else:
            values['overruns'] = self.overruns
            values['old_commands'] = self.old_commands
            values['watchdog'] = 'tripped' if self._watchdog_tripped else 'ok'
            values['watchdog_trips'] = self.watchdog_trips
            values['valve_applied'] = self._u_hold
            if self._lat_n:
                values['latency_mean_s'] = self._lat_sum / self._lat_n
                values['latency_max_s'] = self._lat_max
            if self._jit_n:
                values['jitter_mean_s'] = self._jit_sum / self._jit_n
                values['jitter_max_s'] = self._jit_max
            self._lat_max = self._lat_sum = 0.0
            self._lat_n = 0
            self._jit_max = self._jit_sum = 0.0
            self._jit_n = 0
            if self._watchdog_tripped:
                fault = (
                    'watchdog: no valve/command yet, valve 0 V'
                    if self._cmd_rx_ns is None
                    else 'watchdog: no fresh valve/command, valve 0 V'
                )
        return self._status.report(
            values,
            state,
            fault=fault,
            anomalies=(
                (self.rejected_commands, 'rejected commands'),
                (self.overruns, 'overruns'),
                (self.stale_commands + self.future_commands, 'off-sample commands'),
                (self.old_commands, 'old commands'),
                (self.malformed_commands, 'malformed commands'),
            ),
        )


def main(args: list[str] | None = None) -> int:
    """Entry point ``plant_node``: run the plant until stopped or the run is complete."""
    return run_node(PlantNode, args, name='plant')


if __name__ == '__main__':
    raise SystemExit(main())
