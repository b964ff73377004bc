# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The simulated actuator as a ROS node: its side of the node-graph contract (docs/spec.md §6).

Node ``plant``, run in the ``/ehs`` namespace (``--ros-args -r __ns:=/ehs``); every topic name
is relative and comes from :mod:`ehs_runtime.contract`. The physics is
:class:`~ehs_plant.simulator.PlantSimulator`; this module only owns the clock and the
messages (docs/topic_contract.md is the reference a valve driver implements).

Lockstep (default): the plant is the time master. ``sim/start`` (std_srvs/Trigger), or
``autostart``, publishes sample 0; for each sample k it publishes valve/applied (stamp
t_(k-1), not at k = 0), then encoder, pressure/a, pressure/b, sim/truth and /clock at t_k,
and waits for the valve/command stamped t_k, which it integrates over [t_k, t_k + T].
Commands with another stamp are counted and ignored. With ``duration`` > 0 the run is
``duration / period`` samples; after the last command it publishes the final diagnostics
status (and waits up to 1 s for every reader to hold it), the last valve/applied, logs
completion and exits 0 once every reader has acknowledged what the process published
(``run_nodes``).

The lockstep plant is armed from the start (``valve/arm`` false makes it apply 0 V until
``valve/arm`` true), so a study runs as it always has.

Realtime: the one actuator implementation of the contract,
:class:`~ehs_hardware.actuator.Actuator` (arming, latched faults, command age,
watchdog, applied-voltage reporting under ``dac_update``: docs/hardware.md §5), over the
simulated plant paced on the steady wall clock
(:class:`~ehs_plant.sim_backend.SimulatedBackend` with ``paced=True``); this node
adds ``sim/truth`` at each sample and the run-time ``disturbance.*``. With ``auto_arm`` (the
default) it arms itself once the controller streams (its standby commands), as a rig operator
would; after a fault re-arming is an explicit ``valve/arm`` true.

Messages are written and valve/command is read as serialized CDR with :mod:`ehs_runtime.wire`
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
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState
from std_srvs.srv import SetBool, Trigger

from ehs_hardware.actuator import Actuator
from ehs_hardware.backend import SensorReading
from ehs_hardware.board.settings import DacUpdate
from ehs_hardware.safety import SafetyLimits
from ehs_plant.defaults import load_plant_defaults
from ehs_plant.sim_backend import SimulatedBackend
from ehs_plant.simulator import Disturbance, PlantConfig, PlantSimulator
from ehs_runtime import contract, wire
from ehs_runtime.config import config_path, load_yaml, section
from ehs_runtime.diagnostics import (
    Diagnostics,
    RateMeter,
    Report,
    StatusRule,
)
from ehs_runtime.errors import ParameterError
from ehs_runtime.intra_process import raw_publication
from ehs_runtime.lifecycle import run_nodes
from ehs_runtime.model import ModelParams
from ehs_runtime.node_help import HelpRow, help_row, help_rows, model_file_row
from ehs_runtime.params import FieldError, Params, mode_param, param, period_param
from ehs_runtime.ros_params import (
    RuntimeParameters,
    declare_overrides,
    from_parameters,
    model_from_parameters,
    override_specs,
    unused_overrides,
)
from ehs_runtime.spinner import steady_clock
from ehs_runtime.throttled_log import ThrottledLog
from ehs_runtime.timebase import NS_PER_S, SampledRun

__all__ = ['PlantNode', 'PlantNodeSettings', 'main']

_HARDWARE_ID = 'ehs_sim'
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
    dac_update : realtime: when a command reaches the valve ('immediate' on arrival,
        'next_tick' at the next sample).
    auto_arm : realtime: arm once by itself when the controller streams.
    resend_timeout : lockstep: the awaited sample is published once more after this [s].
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
    dac_update: str = param(
        'next_tick',
        "realtime: 'immediate' (the valve switches on the command's arrival) or 'next_tick' "
        '(at the next sample)',
        choices=tuple(m.value for m in DacUpdate),
    )
    auto_arm: bool = param(
        True,
        'realtime: arm by itself once the controller streams valid commands (once: after a '
        'fault or a disarm, arming is an explicit valve/arm call)',
    )
    resend_timeout: float = param(
        0.5,
        'lockstep: no command for the awaited sample for this long -> that sample is '
        'published once more (same stamp, same values), and again after each such wait',
        unit='s',
        ge=1.0e-3,
        le=3600.0,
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


def safety_defaults() -> dict[str, object]:
    """The simulated actuator's safety limits (section ``safety`` of plant.yaml)."""
    path = config_path('ehs_plant', 'plant.yaml')
    return section(load_yaml(path), 'safety', path)


class PlantNode(Node):
    """Simulated plant: publishes sensors and ground truth, applies valve commands."""

    @staticmethod
    def parameter_help() -> list[HelpRow]:
        """What ``__init__`` declares, for ``--help`` (no node is created; lockstep defaults)."""
        defaults = load_plant_defaults()
        return [
            *help_rows(PlantNodeSettings, defaults=defaults['node']),
            *help_rows(SafetyLimits, defaults=safety_defaults()),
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
        self.limits = from_parameters(self, SafetyLimits, defaults=safety_defaults())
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
        self._samples = s.samples
        self._noise_variance = config.pressure_noise_std**2
        self.armed = True  # lockstep: armed from the start (valve/arm false: 0 V applied)
        self.actuator: Actuator | None = None
        self.k = 0  # index of the sample whose command is awaited (lockstep) / last published
        qos = contract.LOOP_QOS
        self._srv_start = self.create_service(Trigger, contract.SERVICE_SIM_START, self._on_start)
        if not self._lockstep:
            self._start_realtime(config, qos)
            return

        self._pub_applied = self.create_publisher(JointState, contract.TOPIC_VALVE_APPLIED, qos)
        self._pub_encoder = self.create_publisher(JointState, contract.TOPIC_ENCODER, qos)
        self._pub_pa = self.create_publisher(FluidPressure, contract.TOPIC_PRESSURE_A, qos)
        self._pub_pb = self.create_publisher(FluidPressure, contract.TOPIC_PRESSURE_B, qos)
        self._pub_truth = self.create_publisher(JointState, contract.TOPIC_SIM_TRUTH, qos)
        self._pub_clock = (
            self.create_publisher(Clock, contract.TOPIC_CLOCK, qos) if self._lockstep else None
        )
        self._sub_command = contract.subscribe_valve_command(self, self._on_command)
        self._srv_arm = self.create_service(SetBool, contract.SERVICE_VALVE_ARM, self._on_arm)

        # The payloads' CDR templates (ehs_runtime.wire) and the raw publish functions.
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
        self._send_applied = raw_publication(self, self._pub_applied)
        self._send_encoder = raw_publication(self, self._pub_encoder)
        self._send_pa = raw_publication(self, self._pub_pa)
        self._send_pb = raw_publication(self, self._pub_pb)
        self._send_truth = raw_publication(self, self._pub_truth)
        self._send_clock = (
            raw_publication(self, self._pub_clock) if self._pub_clock is not None else None
        )

        # Loop state and counters (reported on /diagnostics).
        self.started = False
        self.finished = False
        self.steps = 0
        self.stale_commands = 0  # stamp older than awaited (lockstep) / than the last taken
        self.future_commands = 0  # stamp beyond the current sample
        self.early_commands = 0  # before the start or after the end
        self.rejected_commands = 0  # NaN/inf (or no valve effort): 0 V applied
        self.malformed_commands = 0  # not a serialized JointState: ignored
        self.stalls = 0  # lockstep_timeout expiries
        self._stalled = False
        self._published_at = 0  # steady ns when the awaited sample went out
        self.resends = 0  # awaited samples published once more (resend_timeout)
        self._resent_at = 0  # steady ns of the last resend of the awaited sample
        self._last_sample: tuple[bytes, bytes, bytes, bytes, bytes | None] = (
            b'',
            b'',
            b'',
            b'',
            None,
        )
        self._rate = RateMeter()
        self._status = StatusRule()
        self.diagnostics = Diagnostics(
            self, self._report, task='plant loop', hardware_id=_HARDWARE_ID
        )

        self._supervisor = self.create_timer(0.05, self._supervise, clock=steady_clock())
        self.get_logger().info(
            f'lockstep plant ready: T = {s.period} s, '
            f'{self._samples or "unbounded"} samples; waiting for '
            f'{"a valve/command publisher" if s.autostart else contract.SERVICE_SIM_START}'
        )

    def _start_realtime(self, config: PlantConfig, qos: QoSProfile) -> None:
        """The real-time plant: the generic actuator over the paced simulated plant."""
        s = self.settings
        self.backend = SimulatedBackend(
            self.sim,
            s.period,
            DacUpdate(s.dac_update),
            valve_limit=config.valve_limit,
            paced=True,
            max_command_age=math.ceil(self.limits.max_command_age),
        )
        self._pub_truth = self.create_publisher(JointState, contract.TOPIC_SIM_TRUTH, qos)
        self._encode_truth = wire.JointStateEncoder(contract.TRUTH_NAMES, 'position').encode
        self.actuator = Actuator(
            self,
            self.backend,
            self.limits,
            task='plant loop',
            auto_arm=s.auto_arm,
            on_sample=self._on_realtime_sample,
            pressure_variance=self._noise_variance,
            polled=True,
            extra_values=lambda: {'mode': 'realtime', 'sample': self.k},
        )
        self.actuator.start()
        arming = 'arms itself once the controller streams' if s.auto_arm else 'valve/arm arms'
        rate, limit, watchdog = 1.0 / s.period, config.valve_limit, self.limits.watchdog_timeout
        self.get_logger().info(
            f'realtime plant running at {rate:g} Hz, valve limit {limit} V, dac_update '
            f'{s.dac_update}, watchdog {watchdog} s; disarmed, {arming}'
        )

    def _on_realtime_sample(self, stamp: int, r: SensorReading) -> None:
        """After each published sample: sim/truth, run-time parameters, the run's end."""
        self.k = stamp // self._T
        truth = self.backend.truth_of(r.seq)
        if truth is not None:
            self._pub_truth.handle.publish_raw(self._encode_truth(stamp, *truth))
        if self.live_params.pending:
            with self.backend.lock:  # applied before the next integrated period
                self.live_params.apply_pending()
        if self._samples and self.k >= self._samples and self.exit_code is None:
            self.get_logger().info(f'realtime run complete: {self.k} samples')
            self.exit_code = 0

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
        self._last_sample = (encoder, pa, pb, truth, clock)
        self._send_encoder(encoder)
        self._send_pa(pa)
        self._send_pb(pb)
        self._send_truth(truth)
        if send_clock is not None and clock is not None:
            send_clock(clock)

    def _resend_sample(self) -> None:
        """The awaited sample once more: the very bytes (same stamp, same values)."""
        encoder, pa, pb, truth, clock = self._last_sample
        self._send_encoder(encoder)
        self._send_pa(pa)
        self._send_pb(pb)
        self._send_truth(truth)
        if self._send_clock is not None and clock is not None:
            self._send_clock(clock)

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
        self._lockstep_command(t_ns, u)

    def _on_arm(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        """Lockstep: armed from the start; false applies 0 V until true again."""
        self.armed = bool(request.data)
        response.success = True
        response.message = 'armed' if self.armed else 'disarmed: 0 V applied'
        self.get_logger().info(f'valve/arm: {response.message}')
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
            self.get_logger().info(f'command for sample {self.k} arrived: loop resumed')
        self.k += 1
        if self._samples and self.k >= self._samples:
            self._finish(awaited, u_applied)
            return
        self._publish_applied(awaited, u_applied)
        self._published_at = time.monotonic_ns()
        self._publish_sample(self.k)

    def _finish(self, t_last: int, u_last: float) -> None:
        """End of a lockstep run: the final status (acknowledged), then the last valve/applied."""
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
                and self.count_publishers(contract.TOPIC_VALVE_COMMAND) > 0
                and self._send_encoder.subscription_count() > 0  # in-process readers too
            ):
                self._start()
            return
        if self.finished:
            return
        now = time.monotonic_ns()
        since = (now - max(self._published_at, self._resent_at)) * 1e-9
        if since > s.resend_timeout:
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
        if waited > s.lockstep_timeout:
            self._stalled = True
            self.stalls += 1
            self.get_logger().error(
                f'no valve/command stamped t = {self.k * self._T} ns (sample {self.k}) '
                f'for {waited:.2f} s: nothing applied, waiting'
            )
            self.diagnostics.publish()

    def _set_disturbance(self, disturbance: Disturbance) -> None:
        """A run-time change of ``disturbance.*`` (at a sample boundary). In real time the
        launcher switches the load on at the engagement: its clock then starts from 0, so
        d(t) of eq 60 has the phase it has in the scenario, whose time runs from there."""
        if not self._lockstep and disturbance.enabled and not self.sim.disturbance.enabled:
            self.sim.t = 0.0
        self.sim.disturbance = disturbance

    # -- safety and diagnostics ---------------------------------------------------------

    def safe_state(self) -> None:
        """Valve to 0 V (called on every exit): real time, the actuator's safe state."""
        self.armed = False
        if self.actuator is not None:
            self.actuator.safe_state()

    def _report(self) -> Report:
        """Lockstep status (in real time the actuator reports)."""
        sim = self.sim
        values: dict[str, object] = {
            'mode': self.settings.mode,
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


def main(args: list[str] | None = None) -> int:
    """Entry point ``plant_node``: run the plant until stopped or the run is complete.

    The plant takes SIGINT/SIGTERM itself (they only stop the spin), so its ``safe_state()``
    runs with the context up: in real time it publishes the ``valve/applied`` of the safe
    state (0 V) before it exits."""
    return run_nodes([('plant', PlantNode)], args, label='plant', own_signals=True)


if __name__ == '__main__':
    raise SystemExit(main())
