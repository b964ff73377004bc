# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The backend interface an actuator node drives, ROS-free (as ros2_control's hardware
interface separates the hardware from the controllers).

One sample at a time: :meth:`ActuatorBackend.read` hands out the next sensor sample in SI
units with its board stamp and the report of what the valve actually had applied at that
instant (value, the command it came from, when it switched); :meth:`ActuatorBackend.write`
sends the valve command that answers one sample. The node owns the contract (topics, QoS,
stamps, arming, latched faults); the backend owns the transport and the calibration.

Safety at this level: a non-finite command never reaches the valve (a disarmed 0 V command
goes out instead and is counted); the command is saturated at the finite ``valve_limit``;
:meth:`ActuatorBackend.safe` and :meth:`ActuatorBackend.close` leave the valve at 0 V with the
amplifier disabled.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Any

from ehs_hardware.board.settings import DacUpdate

__all__ = [
    'ERROR',
    'OK',
    'WARN',
    'ActuatorBackend',
    'AppliedReport',
    'CommandReport',
    'Health',
    'SensorReading',
]

#: Health levels, numerically those of diagnostic_msgs/DiagnosticStatus.
OK, WARN, ERROR = 0, 1, 2


@dataclass(frozen=True)
class AppliedReport:
    """What the valve had applied at the sampling instant, as the actuator reports it.

    u : valve command relative to the hydraulic null [V] that the valve receives (with the
        amplifier disabled the coil is off: ``−null_offset``); what an estimator integrates.
    volts : amplifier input voltage the DAC outputs [V].
    dac : the raw DAC code (None for the simulated plant).
    command_seq : sequence of the command this value came from; None when the actuator
        wrote its own safe value (boot, disarm, watchdog, E-stop).
    switch_time_ns : when the valve switched to this value, on the sample clock [ns].
    amplifier_enabled : the amplifier enable output.
    clamped : the command was clamped by the board to its DAC range.
    """

    u: float
    volts: float
    dac: int | None
    command_seq: int | None
    switch_time_ns: int
    amplifier_enabled: bool
    clamped: bool = False


@dataclass(frozen=True)
class SensorReading:
    """One sensor sample in SI units.

    seq : sample sequence of the actuator's current boot.
    boot_id : the boot it belongs to (changes when the board restarts).
    time_ns : sampling instant on the actuator's sample clock [ns since its boot].
    received_ns : host ``time.monotonic_ns()`` when it arrived.
    theta : encoder angle [rad] (REP 103: counter-clockwise positive).
    p_a, p_b : chamber pressures [Pa].
    applied : the valve report at the sampling instant.
    estop : E-stop pressed right now.
    armed : the actuator accepts commands (amplifier enabled or about to be).
    watchdog : the actuator's own watchdog is expired.
    faults : names of the latched faults (``'ESTOP'``, ``'WATCHDOG'``, ``'BOOT'``, …).
    rebooted : the first sample after the actuator restarted.
    """

    seq: int
    boot_id: int
    time_ns: int
    received_ns: int
    theta: float
    p_a: float
    p_b: float
    applied: AppliedReport
    estop: bool = False
    armed: bool = False
    watchdog: bool = False
    faults: tuple[str, ...] = ()
    rebooted: bool = False


@dataclass(frozen=True)
class CommandReport:
    """What :meth:`ActuatorBackend.write` sent.

    seq : the command's sequence (what a later :attr:`AppliedReport.command_seq` refers to).
    u : the command after saturation [V] (0 when rejected).
    dac : the DAC code sent (None for the simulated plant).
    arm : the arm flag sent (False when rejected).
    saturated : ``u`` was clamped at ``valve_limit`` or by the calibration's range.
    rejected : the request was not finite; a disarmed 0 V command went out instead.
    """

    seq: int
    u: float
    dac: int | None
    arm: bool
    saturated: bool = False
    rejected: bool = False


@dataclass(frozen=True)
class Health:
    """Level (:data:`OK`, :data:`WARN`, :data:`ERROR`), one-line message, diagnostics values,
    and the anomalies counted so far as ``(count, what)`` pairs (the actuator's status is WARN
    while one is not 0: e.g. the intrusions a board reports)."""

    level: int
    message: str
    values: dict[str, Any] = field(default_factory=dict)
    anomalies: tuple[tuple[int, str], ...] = ()


class ActuatorBackend(abc.ABC):
    """What an actuator node drives. Attributes: ``period`` [s], ``dac_update``,
    ``valve_limit`` [V], ``hardware_id``."""

    period: float
    dac_update: DacUpdate
    valve_limit: float
    hardware_id: str

    @abc.abstractmethod
    def open(self) -> None:
        """Connect; the valve stays at 0 V with the amplifier disabled."""

    @abc.abstractmethod
    def close(self) -> None:
        """Safe state (0 V, amplifier disabled), then release the transport. Idempotent."""

    @abc.abstractmethod
    def read(self, timeout: float) -> SensorReading | None:
        """The next new sample, waiting up to ``timeout`` [s]; None if none came."""

    def read_all(self, timeout: float) -> list[SensorReading]:
        """Every new sample, oldest first, waiting up to ``timeout`` [s] for the first (a
        loop that reads between its own work: none is passed over). This default has
        :meth:`read`'s newest one only."""
        reading = self.read(timeout)
        return [] if reading is None else [reading]

    @abc.abstractmethod
    def write(self, u: float, *, arm: bool, answers: SensorReading) -> CommandReport:
        """Send valve command ``u`` [V, relative to the hydraulic null] answering ``answers``.

        ``arm=False`` is a standby command: 0 V, amplifier disabled, but it proves the
        controller is streaming (it feeds the board's watchdog). Non-finite ``u`` → a
        disarmed 0 V command, ``rejected`` set."""

    @abc.abstractmethod
    def safe(self) -> None:
        """0 V and amplifier disabled now (every exit path calls it)."""

    @abc.abstractmethod
    def health(self) -> Health:
        """Link quality and faults since the previous call, for /diagnostics."""

    def silent(self) -> bool:
        """No sample for longer than the backend's silence timeout (link loss)."""
        return False
