# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The driver-side rig safety of a hardware actuator, ROS-free (docs/hardware.md §5, rows 2,
3, 7, 9, 16 and 18).

:class:`SafetySupervisor` holds the arm state and the latched fault; the node feeds it every
sensor sample, every valid command and a steady-clock tick, and asks it before arming:

- **arming** (:meth:`SafetySupervisor.arm_refusal`) only with no latched fault that is still
  present, E-stop clear, no board fault latched, sensors fresh, position and both pressures
  inside their limits, and the controller streaming (a valid command within
  ``watchdog_timeout``);
- **faults** (:meth:`sample_fault`, :meth:`tick_fault`, :meth:`trip`): while armed, any of
  E-stop, a board fault bit, a board reboot, the board disarming by itself, travel limit,
  overspeed, over-pressure, a stuck encoder, stale sensors, link loss, the command watchdog
  or a non-finite command disarms and *latches* the cause; only an explicit arm request
  after the cause has cleared re-arms.

A valid command is judged by its age against the sample it answers
(:func:`command_verdict`): on the sample clock, never by arrival.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from ehs_hardware.backend import SensorReading
from ehs_runtime.params import FieldError, Params, param

__all__ = ['CommandVerdict', 'SafetyLimits', 'SafetySupervisor', 'command_verdict', 'period_mean']


@dataclass(frozen=True)
class SafetyLimits(Params):
    """Limits of the rig the driver enforces (configure them for the rig, tight at first).

    Parameters
    ----------
    theta_min, theta_max : travel limits [rad].
    velocity_max : overspeed limit on |dθ/dt| between two samples [rad/s].
    pressure_min, pressure_max : limits of each chamber pressure [Pa].
    max_sensor_age : the newest sample older than this (host time) is stale [s].
    watchdog_timeout : no valid controller command for this long while armed → fault [s].
    max_command_age : a command older than this many periods against the newest sample is
        rejected [T].
    arm_confirm_timeout : the board must report ARMED this long after arming [s].
    stuck_encoder_volts, stuck_encoder_time : armed, the valve applying at least
        ``stuck_encoder_volts`` [V] in magnitude while the encoder reading stays exactly
        constant for ``stuck_encoder_time`` [s] of sample time → fault (docs/hardware.md §5).
    """

    what: ClassVar[str] = 'valve driver safety limits'

    theta_min: float = param(-math.pi, 'travel limit, low end', unit='rad', ge=-1.0e3, le=1.0e3)
    theta_max: float = param(math.pi, 'travel limit, high end', unit='rad', ge=-1.0e3, le=1.0e3)
    velocity_max: float = param(
        20.0, 'overspeed: |dtheta/dt| between two samples above this', unit='rad/s', gt=0.0
    )
    pressure_min: float = param(
        -1.0e6, 'each chamber pressure must stay above this', unit='Pa', ge=-1.0e8, le=1.0e9
    )
    pressure_max: float = param(
        2.6e7, 'each chamber pressure must stay below this', unit='Pa', ge=-1.0e8, le=1.0e9
    )
    max_sensor_age: float = param(
        0.02, 'newest sensor sample older than this -> stale', unit='s', gt=0.0, le=10.0
    )
    watchdog_timeout: float = param(
        0.02, 'armed: no valid valve/command for this long -> fault', unit='s', gt=0.0, le=10.0
    )
    max_command_age: float = param(
        1.5,
        'a command answering a sample older than this many periods before the newest is rejected',
        unit='T',
        gt=0.0,
        le=1000.0,
    )
    arm_confirm_timeout: float = param(
        0.1, 'the board must report ARMED this long after arming', unit='s', gt=0.0, le=10.0
    )
    stuck_encoder_volts: float = param(
        5.0,
        'stuck encoder: armed, |applied valve input| at least this while the encoder stays '
        'constant for stuck_encoder_time -> fault',
        unit='V',
        gt=0.0,
        le=1.0e3,
    )
    stuck_encoder_time: float = param(
        0.05,
        'stuck encoder: how long the driven encoder may read one constant value',
        unit='s',
        gt=0.0,
        le=60.0,
    )

    def validate(self) -> None:
        if not self.theta_min < self.theta_max:
            raise FieldError(
                'theta_max', f'must be > theta_min ({self.theta_min})', self.theta_max
            )
        if not self.pressure_min < self.pressure_max:
            raise FieldError(
                'pressure_max', f'must be > pressure_min ({self.pressure_min})', self.pressure_max
            )


class CommandVerdict:
    """Why a command was not taken (the names are the diagnostics counters)."""

    VALID = 'valid'
    EARLY = 'early_commands'  # no sample yet
    FUTURE = 'future_commands'  # stamped after the newest sample
    STALE = 'stale_commands'  # not newer than the last valid one (duplicate, out of order)
    OLD = 'old_commands'  # older than max_command_age against the newest sample
    OFF_GRID = 'off_grid_commands'  # no sample has this stamp


def command_verdict(
    stamp: int, newest: int | None, last_valid: int | None, max_age_ns: int, known: bool
) -> str:
    """The verdict on a command stamped ``stamp`` [ns] (see :class:`CommandVerdict`).

    ``newest`` : stamp of the newest sample; ``last_valid`` : stamp of the last valid command;
    ``known`` : a sample with this stamp was published (and is still remembered).
    """
    if newest is None:
        return CommandVerdict.EARLY
    if stamp > newest:
        return CommandVerdict.FUTURE
    if last_valid is not None and stamp <= last_valid:
        return CommandVerdict.STALE
    if newest - stamp > max_age_ns:
        return CommandVerdict.OLD
    if not known:
        return CommandVerdict.OFF_GRID
    return CommandVerdict.VALID


def period_mean(before: float, after: float, fraction: float) -> float:
    """Mean valve input over a period that switches from ``before`` to ``after`` at
    ``fraction`` ∈ [0, 1] of it: what an estimator holding one input per period integrates.
    ``fraction`` 0 (switched at the period's start) returns ``after`` exactly."""
    if fraction <= 0.0:
        return after
    if fraction >= 1.0:
        return before
    return before * fraction + after * (1.0 - fraction)


class SafetySupervisor:
    """Arm state, latched fault and the checks of docs/hardware.md §5 (ROS-free)."""

    def __init__(self, limits: SafetyLimits, period: float) -> None:
        self.limits = limits
        self.period = period
        self.armed = False
        self.latched = ''  # cause of the latched fault ('' none)
        self.trips = 0
        self.board_confirmed = False  # the board reported ARMED since we armed
        self._armed_ns = 0
        self.last_valid_command_ns: int | None = None
        self._still_since: int | None = None  # sample time [ns] the driven encoder froze at
        self._still_theta = math.nan

    # -- checks ---------------------------------------------------------------------------
    def sensor_fault(self, r: SensorReading, prev: SensorReading | None) -> str:
        """What is wrong with sample ``r`` (after ``prev``) for an armed valve; '' if nothing."""
        lim = self.limits
        if r.estop:
            return 'E-stop pressed'
        if r.rebooted:
            return 'board reboot'
        faults = [f for f in r.faults if f != 'BOOT']
        if faults:
            return f'board fault latched: {",".join(faults)}'
        if not (math.isfinite(r.theta) and lim.theta_min <= r.theta <= lim.theta_max):
            return (
                f'travel limit: theta {r.theta:.6g} rad outside '
                f'[{lim.theta_min:g}, {lim.theta_max:g}]'
            )
        for name, p in (('p_a', r.p_a), ('p_b', r.p_b)):
            if not (math.isfinite(p) and lim.pressure_min <= p <= lim.pressure_max):
                return (
                    f'pressure limit: {name} {p:.6g} Pa outside '
                    f'[{lim.pressure_min:g}, {lim.pressure_max:g}]'
                )
        if prev is not None and prev.boot_id == r.boot_id and r.time_ns > prev.time_ns:
            speed = abs(r.theta - prev.theta) / ((r.time_ns - prev.time_ns) * 1e-9)
            if speed > lim.velocity_max:
                return f'overspeed: {speed:.6g} rad/s above {lim.velocity_max:g}'
        return ''

    def sample_fault(self, r: SensorReading, prev: SensorReading | None) -> str:
        """:meth:`sensor_fault`, plus the board's own arm state while armed."""
        cause = self.sensor_fault(r, prev)
        if cause or not self.armed:
            return cause
        if r.armed:
            self.board_confirmed = True
        elif self.board_confirmed:
            return 'board disarmed by itself (its watchdog or a fault)'
        return self._stuck_encoder(r)

    def _stuck_encoder(self, r: SensorReading) -> str:
        """Armed: the encoder constant while the valve is driven (the reading, exactly)."""
        lim = self.limits
        if abs(r.applied.u) < lim.stuck_encoder_volts or r.theta != self._still_theta:
            self._still_since = r.time_ns if abs(r.applied.u) >= lim.stuck_encoder_volts else None
            self._still_theta = r.theta
            return ''
        if self._still_since is None:
            self._still_since = r.time_ns
            return ''
        still = (r.time_ns - self._still_since) * 1e-9
        if still >= lim.stuck_encoder_time:
            return (
                f'stuck encoder: theta {r.theta:.6g} rad constant for {still:.3g} s with '
                f'{r.applied.u:.3g} V applied (>= {lim.stuck_encoder_volts:g} V)'
            )
        return ''

    def tick_fault(self, now_ns: int, newest: SensorReading | None, link_silent: bool) -> str:
        """Steady-clock checks while armed: stale sensors, link loss, watchdog, arm confirm."""
        if not self.armed:
            return ''
        lim = self.limits
        if link_silent:
            return 'link loss: board silent'
        if newest is None or (now_ns - newest.received_ns) * 1e-9 > lim.max_sensor_age:
            return f'stale sensors: no sample for {lim.max_sensor_age:g} s'
        last = self.last_valid_command_ns
        if last is None or (now_ns - last) * 1e-9 > lim.watchdog_timeout:
            return f'watchdog: no valid valve/command for {lim.watchdog_timeout:g} s'
        if not self.board_confirmed and (now_ns - self._armed_ns) * 1e-9 > lim.arm_confirm_timeout:
            return f'board did not report ARMED within {lim.arm_confirm_timeout:g} s'
        return ''

    def arm_refusal(
        self,
        now_ns: int,
        newest: SensorReading | None,
        prev: SensorReading | None,
        link_silent: bool,
    ) -> str:
        """Why arming is refused now; '' when every condition holds."""
        lim = self.limits
        if newest is None or link_silent:
            return 'no sensor frames from the board'
        if (now_ns - newest.received_ns) * 1e-9 > lim.max_sensor_age:
            return f'sensors stale (older than {lim.max_sensor_age:g} s)'
        if newest.faults and not newest.rebooted:
            return f'board fault latched: {",".join(newest.faults)} (standby clears BOOT)'
        cause = self.sensor_fault(newest, prev)
        if cause:
            return cause
        last = self.last_valid_command_ns
        if last is None or (now_ns - last) * 1e-9 > lim.watchdog_timeout:
            return 'the controller is not streaming valid valve/command'
        return ''

    # -- transitions ----------------------------------------------------------------------
    def command_valid(self, now_ns: int) -> None:
        """A valid command came: feeds the watchdog (only a valid one does)."""
        self.last_valid_command_ns = now_ns

    def arm(self, now_ns: int) -> None:
        """Arm (the caller checked :meth:`arm_refusal`): clears the latched fault."""
        self.armed = True
        self.latched = ''
        self.board_confirmed = False
        self._armed_ns = now_ns
        self._still_since = None
        self._still_theta = math.nan

    def disarm(self) -> None:
        """An operator disarm (not a fault: nothing latched)."""
        self.armed = False
        self.board_confirmed = False

    def trip(self, cause: str) -> bool:
        """Latch ``cause`` and disarm; True if this disarmed an armed valve or is a new kind
        of cause (the text before its first ':'), which then replaces the latched one."""
        new = self.armed or cause.split(':')[0] != self.latched.split(':')[0]
        self.armed = False
        self.board_confirmed = False
        if new:
            self.latched = cause
            self.trips += 1
        return new
