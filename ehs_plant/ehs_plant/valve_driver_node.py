# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The hardware actuator as a ROS node: the contract of docs/topic_contract.md over
:class:`~ehs_plant.actuator.board_backend.BoardBackend`, with the rig safety of
docs/hardware.md §5.

Node ``valve_driver`` in ``/ehs``. A reader thread blocks on the board link and hands each new
sensor sample to the spin thread (a guard condition); the spin thread publishes
``valve/applied`` (of the period that just ended, exactly as the board reports it), then
``encoder``, ``pressure/a``, ``pressure/b`` on the sample grid (stamp ``k·T``, ``k`` counted
from the first sample and continued across a board reboot), and answers the sample:

- **disarmed** (at start, after ``valve/arm`` false, after any fault): a standby command
  (0 V, ARM clear) answering every sample, so the board's watchdog is fed and its BOOT latch
  cleared before arming;
- **armed**: the controller's ``valve/command`` for a sample, if valid: judged by its stamp
  against the sample it answers (:func:`~ehs_plant.actuator.safety.command_verdict`): not
  older than ``max_command_age`` periods before the newest sample, newer than the last valid
  one, stamped on a published sample, a finite ``servo_valve`` effort. Only a valid command
  feeds the watchdog; the subscription keeps only the newest samples (``COMMAND_QOS``).

Every fault (:class:`~ehs_plant.actuator.safety.SafetySupervisor`) disarms, sends 0 V
disarmed at once, logs an error and holds diagnostics ERROR *latched* until an explicit
``valve/arm`` true after the cause has cleared. ``safe_state()`` (every exit path of
``run_nodes``) stops the reader and closes the backend: a disarmed 0 V command three times;
the board's watchdog covers SIGKILL. ``dry_run: true`` prints the SI readings, link quality
and calibration at 1 Hz and refuses to arm.
"""

from __future__ import annotations

import collections
import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState
from std_srvs.srv import SetBool

from ehs_plant.actuator.backend import ERROR, SensorReading
from ehs_plant.actuator.board_backend import BoardBackend
from ehs_plant.actuator.safety import (
    CommandVerdict,
    SafetyLimits,
    SafetySupervisor,
    command_verdict,
    period_mean,
)
from ehs_plant.board.calibration import load_calibration
from ehs_plant.board.protocol import seq_diff
from ehs_plant.board.settings import BoardSettings, load_board_settings
from ehs_plant.config import config_path
from ehs_plant.errors import ParameterError
from ehs_plant.params import FieldError, Params, param, period_param
from ehs_plant.runtime import contract, wire
from ehs_plant.runtime.diagnostics import Diagnostics, RateMeter, Report, StatusRule
from ehs_plant.runtime.node_runtime import run_node, steady_clock
from ehs_plant.runtime.ros_params import from_parameters
from ehs_plant.timebase import NS_PER_S

__all__ = ['ValveDriverNode', 'ValveDriverSettings', 'main', 'parse_board_address']

_VALVE = contract.VALVE_NAME.encode()
_REMEMBERED_SAMPLES = 64  # stamp -> sample, for judging commands
_READ_TIMEOUT = 0.05  # [s] the reader thread's wait, so it sees a stop within this
_SUPERVISE_PERIOD = 0.005  # [s] steady-clock checks: watchdog, stale sensors, link loss
_NAN = math.nan


def parse_board_address(value: str) -> tuple[str, int]:
    """``udp://HOST:PORT`` → (host, port); a ParameterError naming ``board`` otherwise."""
    rest = value.removeprefix('udp://')
    host, sep, port = rest.rpartition(':')
    if not value.startswith('udp://') or not sep or not host or not port.isdigit():
        raise ParameterError(f"parameter 'board' must be 'udp://HOST:PORT', got {value!r}")
    number = int(port)
    if not 0 < number <= 65535:
        raise ParameterError(f"parameter 'board': port must be in [1, 65535], got {number}")
    return host, number


@dataclass(frozen=True)
class ValveDriverSettings(Params):
    """What the valve driver needs besides the safety limits (docs/hardware.md §5)."""

    what: ClassVar[str] = 'valve driver'

    board: str = param(
        '', "board address 'udp://HOST:PORT'; '' = board.host and board.port of board_config"
    )
    board_config: str = param(
        '', "board.yaml (address, dac_update, calibration); '' = the installed one"
    )
    period: float = period_param("control period T (the board's sample period)")
    valve_limit: float = param(
        math.inf,
        'saturation of the valve command; mandatory and finite with hardware',
        unit='V',
        gt=0.0,
        le=math.inf,
    )
    dry_run: bool = param(
        False, 'connect, print SI readings, link quality and calibration at 1 Hz, never arm'
    )

    def validate(self) -> None:
        if not math.isfinite(self.valve_limit):
            raise FieldError(
                'valve_limit',
                'must be set to a finite value in (0, inf) V with hardware '
                '(e.g. -p valve_limit:=1.0)',
                self.valve_limit,
            )


class ValveDriverNode(Node):
    """Drive the I/O board's valve from ``valve/command``; publish its sensors."""

    def __init__(self) -> None:
        super().__init__('valve_driver')
        s = from_parameters(self, ValveDriverSettings)
        self.settings = s
        self.limits = from_parameters(self, SafetyLimits)
        cfg = Path(s.board_config) if s.board_config else config_path('ehs_plant', 'board.yaml')
        board = load_board_settings(cfg)
        if s.board:
            host, port = parse_board_address(s.board)
            board = BoardSettings(
                host, port, board.dac_update, board.watchdog_ms, board.max_command_age
            )
        self.board_settings = board
        self.calibration = load_calibration(cfg)
        self.backend = BoardBackend(
            board,
            self.calibration,
            valve_limit=s.valve_limit,
            period=s.period,
            silence_timeout=self.limits.max_sensor_age,  # link loss: no frame for this long
        )
        self.supervisor = SafetySupervisor(self.limits, s.period)
        self.exit_code: int | None = None
        self._T = round(s.period * NS_PER_S)
        self._max_age_ns = round(self.limits.max_command_age * self._T)

        qos = contract.LOOP_QOS
        pub = self.create_publisher
        self._pub_applied = pub(JointState, contract.TOPIC_VALVE_APPLIED, qos)
        self._pub_encoder = pub(JointState, contract.TOPIC_ENCODER, qos)
        self._pub_pa = pub(FluidPressure, contract.TOPIC_PRESSURE_A, qos)
        self._pub_pb = pub(FluidPressure, contract.TOPIC_PRESSURE_B, qos)
        self._encode_applied = wire.JointStateEncoder(
            contract.APPLIED_DETAIL_NAMES, 'effort'
        ).encode
        self._encode_encoder = wire.JointStateEncoder([contract.JOINT_NAME], 'position').encode
        self._encode_pa = wire.FluidPressureEncoder(contract.CHAMBER_A_FRAME, 0.0).encode
        self._encode_pb = wire.FluidPressureEncoder(contract.CHAMBER_B_FRAME, 0.0).encode
        self._sub_command = contract.subscribe_valve_command(self, self._on_command)
        self._srv_arm = self.create_service(SetBool, contract.SERVICE_VALVE_ARM, self._on_arm)

        # Samples: newest, the one before, stamps, and the sent commands' stamps.
        self._inbox: collections.deque[SensorReading] = collections.deque()
        self._newest: SensorReading | None = None
        self._newest_stamp: int | None = None
        self._samples: collections.OrderedDict[int, SensorReading] = collections.OrderedDict()
        self._anchor: tuple[int, int, int] | None = None  # (boot_id, seq, stamp)
        self._sent_stamps: collections.OrderedDict[int, int] = collections.OrderedDict()
        self._last_valid_stamp: int | None = None
        self.counters: dict[str, int] = dict.fromkeys(
            (
                'samples',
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
            ),
            0,
        )
        self._rate = RateMeter()
        self._status = StatusRule()
        self.diagnostics = Diagnostics(
            self, self._report, task='valve driver', hardware_id=BoardBackend.hardware_id
        )
        self._wake = self.create_guard_condition(self._on_samples)
        steady = steady_clock()
        self._supervise_timer = self.create_timer(_SUPERVISE_PERIOD, self._supervise, clock=steady)
        if s.dry_run:
            self._dry_timer = self.create_timer(1.0, self._print_dry_run, clock=steady)

        self._stop = threading.Event()
        self._closed = False
        self.backend.open()
        self._reader = threading.Thread(target=self._read_loop, name='board-reader', daemon=True)
        self._reader.start()
        c = self.calibration
        self.get_logger().info(
            f'valve driver on udp {board.host}:{board.port}: T = {s.period} s, dac_update '
            f'{board.dac_update.value}, valve limit {s.valve_limit} V, watchdog '
            f'{self.limits.watchdog_timeout} s (board {board.watchdog_ms} ms), null offset '
            f'{c.valve.null_offset} V; {"DRY RUN (never arms)" if s.dry_run else "disarmed"}'
        )
        if s.dry_run:
            print(f'valve_driver: dry run, calibration {c}', flush=True)

    # -- the board side (reader thread → spin thread) -------------------------------------
    def _read_loop(self) -> None:
        backend, inbox, stop, wake = self.backend, self._inbox, self._stop, self._wake
        while not stop.is_set():
            try:
                reading = backend.read(_READ_TIMEOUT)
            except (OSError, RuntimeError):
                if stop.is_set():
                    return
                raise
            if reading is not None:
                inbox.append(reading)
                wake.trigger()

    def _stamp_of(self, r: SensorReading) -> int:
        """Sample-grid stamp of ``r``: k·T from the first sample, continued across reboots."""
        anchor = self._anchor
        if anchor is None or anchor[0] != r.boot_id:
            stamp = 0 if self._newest_stamp is None else self._newest_stamp + self._T
            self._anchor = (r.boot_id, r.seq, stamp)
            return stamp
        return anchor[2] + seq_diff(r.seq, anchor[1]) * self._T

    def _on_samples(self) -> None:
        inbox = self._inbox
        ok = self.context.ok
        while inbox and ok():  # a stop (SIGTERM) shuts the context down: publish no more
            self._on_sample(inbox.popleft())

    def _on_sample(self, r: SensorReading) -> None:
        prev, prev_stamp = self._newest, self._newest_stamp
        stamp = self._stamp_of(r)
        if prev_stamp is not None and stamp <= prev_stamp:
            return  # the link hands out only newer frames; a guard against a bad anchor
        self._newest, self._newest_stamp = r, stamp
        samples = self._samples
        samples[stamp] = r
        while len(samples) > _REMEMBERED_SAMPLES:
            samples.popitem(last=False)
        self.counters['samples'] += 1
        if prev is not None and prev_stamp is not None and prev.boot_id == r.boot_id:
            self._publish_applied(prev, prev_stamp, r, stamp)
        self._pub_encoder.handle.publish_raw(self._encode_encoder(stamp, r.theta))
        self._pub_pa.handle.publish_raw(self._encode_pa(stamp, r.p_a))
        self._pub_pb.handle.publish_raw(self._encode_pb(stamp, r.p_b))
        sup = self.supervisor
        if prev is not None:  # disarmed too: the operator sees a fault whenever it happens
            cause = sup.sample_fault(r, prev)
            if cause:
                self._fault(cause)
        if not sup.armed:
            self.backend.write(0.0, arm=False, answers=r)
            self.counters['standby_commands'] += 1

    def _publish_applied(
        self, prev: SensorReading, prev_stamp: int, r: SensorReading, stamp: int
    ) -> None:
        """``valve/applied`` of each period in [prev, r] (one, or more when frames were
        skipped): what the board reported, with a switch inside a period where it lies."""
        before, after = prev.applied.u, r.applied.u
        switch, span = r.applied.switch_time_ns, r.time_ns - prev.time_ns
        if span > 0 and prev.time_ns < switch < r.time_ns:
            at = prev_stamp + (switch - prev.time_ns) * (stamp - prev_stamp) // span
        elif switch <= prev.time_ns:
            at = prev_stamp  # switched before the span: constant at the value after
        else:
            at = stamp  # switches at r's own instant (next_tick): constant before it
        sent = self._sent_stamps
        seq_after, seq_before = r.applied.command_seq, prev.applied.command_seq
        origin_after = sent.get(seq_after, -1) if seq_after is not None else -1
        origin_before = sent.get(seq_before, -1) if seq_before is not None else -1
        T = self._T
        encode, publish = self._encode_applied, self._pub_applied.handle.publish_raw
        for start in range(prev_stamp, stamp, T):
            if at <= start:
                u, origin, offset, b = after, origin_after, _NAN, after
            elif at >= start + T:
                u, origin, offset, b = before, origin_before, _NAN, before
            else:
                fraction = (at - start) / T
                u = period_mean(before, after, fraction)
                origin, offset, b = origin_after, (at - start) / NS_PER_S, before
            a = after if at < start + T else before
            publish(encode(start, u, b, a, offset, float(origin) if origin >= 0 else _NAN))

    # -- commands --------------------------------------------------------------------------
    def _on_command(self, buf: bytes) -> None:
        c = self.counters
        try:
            t_ns, names, _position, _velocity, effort = wire.read_joint_state(buf)
        except wire.MalformedMessageError:
            c['malformed_commands'] += 1
            return
        if names and _VALVE not in names:
            c['wrong_joint_commands'] += 1
            return
        u = wire.labelled(names, effort, _VALVE)
        if not effort or (names and len(effort) <= names.index(_VALVE)):
            c['empty_commands'] += 1
            return
        verdict = command_verdict(
            t_ns,
            self._newest_stamp,
            self._last_valid_stamp,
            self._max_age_ns,
            t_ns in self._samples,
        )
        if verdict != CommandVerdict.VALID:
            c[verdict] += 1
            return
        if not math.isfinite(u):
            c['nonfinite_commands'] += 1
            self._fault(f'non-finite valve/command {u!r} at t = {t_ns} ns')
            return
        now = time.monotonic_ns()
        self._last_valid_stamp = t_ns
        self.supervisor.command_valid(now)
        c['valid_commands'] += 1
        if not self.supervisor.armed:
            return  # standby: the driver answers every sample itself
        report = self.backend.write(u, arm=True, answers=self._samples[t_ns])
        c['armed_commands'] += 1
        if report.saturated:
            c['valve_saturations'] += 1
        sent = self._sent_stamps
        sent[report.seq] = t_ns
        while len(sent) > _REMEMBERED_SAMPLES:
            sent.popitem(last=False)

    # -- safety ----------------------------------------------------------------------------
    def _fault(self, cause: str) -> None:
        """Disarm, 0 V disarmed now, ERROR latched with the cause."""
        was_armed = self.supervisor.armed
        if self.supervisor.trip(cause):
            self.counters['faults'] += 1
            self.get_logger().error(
                f'FAULT ({"armed" if was_armed else "disarmed"}): {cause}: valve 0 V, '
                'amplifier disabled; latched until valve/arm after the cause has cleared'
            )
            self.diagnostics.publish()
        if self._newest is not None:
            self.backend.write(0.0, arm=False, answers=self._newest)

    def _supervise(self) -> None:
        cause = self.supervisor.tick_fault(
            time.monotonic_ns(), self._newest, self.backend.link.silent
        )
        if cause:
            self._fault(cause)

    def _on_arm(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        sup = self.supervisor
        if not request.data:
            sup.disarm()
            if self._newest is not None:
                self.backend.write(0.0, arm=False, answers=self._newest)
            response.success, response.message = True, 'disarmed'
            self.get_logger().info('disarmed by valve/arm false')
            return response
        if sup.armed:
            response.success, response.message = True, 'already armed'
            return response
        if self.settings.dry_run:
            reason = 'dry run: never arms'
        else:
            prev = self._samples.get((self._newest_stamp or 0) - self._T)
            reason = sup.arm_refusal(
                time.monotonic_ns(), self._newest, prev, self.backend.link.silent
            )
        if reason:
            self.counters['arm_refusals'] += 1
            response.success, response.message = False, f'refused: {reason}'
            self.get_logger().warning(f'arm refused: {reason}')
            return response
        cleared = sup.latched
        sup.arm(time.monotonic_ns())
        response.success = True
        response.message = 'armed' + (f' (cleared latched fault: {cleared})' if cleared else '')
        self.get_logger().info(response.message)
        self.diagnostics.publish()
        return response

    def safe_state(self) -> None:
        """0 V and amplifier disabled (every exit path): stop reading, close the backend."""
        if self._closed:
            return
        self._closed = True
        self.supervisor.disarm()
        self._stop.set()
        self._reader.join(timeout=2.0 * _READ_TIMEOUT + 1.0)
        self.backend.close()

    # -- reporting -------------------------------------------------------------------------
    def _print_dry_run(self) -> None:
        r = self._newest
        health = self.backend.health()
        link = ', '.join(
            f'{k} {health.values[k]}'
            for k in ('frames', 'lost', 'duplicates', 'reordered', 'rejected_crc', 'reboots')
            if k in health.values
        )
        if r is None:
            print(f'valve_driver: dry run: no sensor frame yet; link: {link}', flush=True)
            return
        a = r.applied
        print(
            f'valve_driver: dry run: seq {r.seq} t {r.time_ns / NS_PER_S:.6f} s '
            f'theta {r.theta:.6f} rad p_a {r.p_a:.1f} Pa p_b {r.p_b:.1f} Pa '
            f'u_applied {a.u:.4f} V amp {"on" if a.amplifier_enabled else "off"} '
            f'estop {"PRESSED" if r.estop else "clear"} faults {",".join(r.faults) or "none"}; '
            f'link: {link}, {health.message}; calibration: {self.calibration}',
            flush=True,
        )

    def _report(self) -> Report:
        sup = self.supervisor
        health = self.backend.health()
        c = self.counters
        values: dict[str, object] = {
            'armed': sup.armed,
            'dry_run': self.settings.dry_run,
            'dac_update': self.board_settings.dac_update.value,
            'latched_fault': sup.latched or 'none',
            'rate_hz': self._rate.rate(c['samples']),
            **c,
            **{f'board_{k}': v for k, v in health.values.items()},
        }
        if self._newest is not None:
            values['valve_applied'] = self._newest.applied.u
        fault = f'latched: {sup.latched}' if sup.latched else ''
        if not fault and health.level == ERROR:
            fault = health.message
        state = 'dry run' if self.settings.dry_run else ('armed' if sup.armed else 'disarmed')
        return self._status.report(
            values,
            state,
            fault=fault,
            anomalies=(
                (c['nonfinite_commands'], 'non-finite commands'),
                (c[CommandVerdict.OLD], 'old commands'),
                (c[CommandVerdict.STALE] + c[CommandVerdict.FUTURE], 'off-sample commands'),
                (
                    c['malformed_commands'] + c['wrong_joint_commands'] + c['empty_commands'],
                    'malformed commands',
                ),
            ),
        )


def main(args: list[str] | None = None) -> int:
    """Entry point ``valve_driver_node``: drive the I/O board until stopped."""
    return run_node(ValveDriverNode, args, name='valve_driver')


if __name__ == '__main__':
    raise SystemExit(main())
