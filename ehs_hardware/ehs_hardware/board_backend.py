# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The I/O board as an actuator backend: :class:`~ehs_hardware.board.link.BoardLink` plus the
calibration of board.yaml, ROS-free.

With the rig key it claims the board when it opens (a refusal by another owner is
:class:`~ehs_hardware.board.link.BoardOwnedError`, or later :meth:`BoardBackend.owned`) and
releases it when it closes, after the safe state. The board's refused claims and dropped
unauthenticated datagrams are a WARN naming the intruder's address."""

from __future__ import annotations

import math
import time

from ehs_hardware.backend import (
    ERROR,
    OK,
    WARN,
    ActuatorBackend,
    AppliedReport,
    CommandReport,
    Health,
    SensorReading,
)
from ehs_hardware.board.calibration import BoardCalibration
from ehs_hardware.board.link import BoardLink, BoardOwnedError
from ehs_hardware.board.protocol import Fault, SensorFrame, Status
from ehs_hardware.board.settings import BoardSettings
from ehs_runtime.errors import ParameterError

__all__ = ['BoardBackend']

#: A safe-state command is sent this many times (UDP may lose one; the board watchdog
#: covers the rest).
_SAFE_REPEAT = 3
#: How long :meth:`BoardBackend.open` waits for the board's answer to its claim [s] (none:
#: the claims go on while the link is silent, and a later refusal is :meth:`owned`).
CLAIM_TIMEOUT = 0.5
#: Link counters that are no news in /diagnostics (every healthy run has them).
_ROUTINE = frozenset(
    ('datagrams', 'frames', 'commands_sent', 'hellos_sent', 'claims_accepted', 'releases_sent')
)


#: ``fault_names`` of the fault sets seen (a frame's usually has none): a lookup instead of
#: iterating the flag on every sample of the driver's reader thread.
_FAULT_NAMES: dict[Fault, tuple[str, ...]] = {}


def fault_names(faults: Fault) -> tuple[str, ...]:
    names = _FAULT_NAMES.get(faults)
    if names is None:
        names = tuple(f.name for f in Fault if f in faults and f.name is not None)
        if len(_FAULT_NAMES) < 1024:  # bounded, whatever a board sends
            _FAULT_NAMES[faults] = names
    return names


class BoardBackend(ActuatorBackend):
    """Drive the valve through the I/O board.

    Parameters
    ----------
    settings : board address and ``dac_update`` rule (the board's configuration).
    calibration : codes ↔ SI.
    valve_limit : symmetric saturation of ``u`` [V]; must be finite (hardware).
    period : the board's sample period [s].
    key : the rig's key (protocol version 2); None: the unauthenticated version 1 (the
        driver's ``insecure: true``).
    silence_timeout : no frame for this long → health ERROR [s] (default 5 periods).
    """

    hardware_id = 'ehs_io_board'

    def __init__(
        self,
        settings: BoardSettings,
        calibration: BoardCalibration,
        *,
        valve_limit: float,
        period: float,
        key: bytes | None,
        silence_timeout: float | None = None,
    ) -> None:
        if not (isinstance(valve_limit, (int, float)) and math.isfinite(valve_limit)):
            raise ParameterError(f'valve_limit must be finite with hardware, got {valve_limit!r}')
        if valve_limit <= 0.0:
            raise ParameterError(f'valve_limit must be > 0 V, got {valve_limit!r}')
        if not (math.isfinite(period) and period > 0.0):
            raise ParameterError(f'period must be > 0 s, got {period!r}')
        self.settings = settings
        self.calibration = calibration
        self.valve_limit = float(valve_limit)
        self.period = float(period)
        self.dac_update = settings.dac_update
        timeout = 5.0 * period if silence_timeout is None else silence_timeout
        self.link = BoardLink(settings.host, settings.port, key=key, silence_timeout=timeout)
        self.rejected_commands = 0
        self.saturations = 0
        self._reboots_seen = 0
        self._last_counts: dict[str, int] = {}
        self._opened = False

    def open(self) -> None:
        """Claim the board; :class:`BoardOwnedError` when another driver owns it."""
        try:
            self.link.claim(CLAIM_TIMEOUT)
        except BoardOwnedError:
            self.link.close()
            raise
        self._opened = True

    def close(self) -> None:
        if not self._opened:
            return
        try:
            self.safe()
            self.link.release()
        finally:
            self.link.close()
            self._opened = False

    def owned(self) -> str | None:
        """Why this driver cannot have the board (another owner refused a later claim), in
        one line; None while it is not refused."""
        return self.link.owned_message() if self.link.refused is not None else None

    # -- sensors --------------------------------------------------------------------------
    def reading(self, f: SensorFrame, received_ns: int, rebooted: bool) -> SensorReading:
        """SI reading of one frame (public so a dry run can print any frame)."""
        cal = self.calibration
        amp = Status.AMP_ENABLED in f.status
        from_command = Status.DAC_FROM_COMMAND in f.status
        volts = cal.valve.to_volts(f.dac_applied)
        applied = AppliedReport(
            u=(volts if amp else 0.0) - cal.valve.null_offset,
            volts=volts,
            dac=f.dac_applied,
            command_seq=f.applied_seq if from_command else None,
            switch_time_ns=f.switch_time_us * 1000,
            amplifier_enabled=amp,
            clamped=Status.DAC_CLAMPED in f.status,
        )
        return SensorReading(
            seq=f.seq,
            boot_id=f.boot_id,
            time_ns=f.board_time_us * 1000,
            received_ns=received_ns,
            theta=cal.encoder.to_rad(f.encoder_counts),
            p_a=cal.pressure_a.to_pa(f.adc_a),
            p_b=cal.pressure_b.to_pa(f.adc_b),
            applied=applied,
            estop=Status.ESTOP in f.status,
            armed=Status.ARMED in f.status,
            watchdog=Status.WATCHDOG in f.status,
            faults=fault_names(f.faults),
            rebooted=rebooted,
        )

    def read(self, timeout: float) -> SensorReading | None:
        frame = self.link.poll(timeout)
        if frame is None:
            return None
        rebooted = self._rebooted()
        assert self.link.last_received_ns is not None
        return self.reading(frame, self.link.last_received_ns, rebooted)

    def read_all(self, timeout: float) -> list[SensorReading]:
        frames = self.link.poll_all(timeout)
        if not frames:
            return []
        restart = _restart_index(frames) if self._rebooted() else -1
        assert self.link.last_received_ns is not None
        received = self.link.last_received_ns
        return [self.reading(f, received, i == restart) for i, f in enumerate(frames)]

    def _rebooted(self) -> bool:
        """Whether the link saw a board reboot since the previous read."""
        reboots = self.link.counters.reboots
        rebooted = reboots != self._reboots_seen
        self._reboots_seen = reboots
        return rebooted

    # -- valve ----------------------------------------------------------------------------
    def write(self, u: float, *, arm: bool, answers: SensorReading) -> CommandReport:
        valve = self.calibration.valve
        if not (isinstance(u, (int, float)) and math.isfinite(u)):
            self.rejected_commands += 1
            cmd = self.link.send_command(valve.zero_volt_code, False, answers.boot_id, answers.seq)
            return CommandReport(cmd.seq, 0.0, cmd.dac, False, rejected=True)
        limited = min(max(float(u), -self.valve_limit), self.valve_limit)
        dac, clamped = valve.to_dac(limited)
        saturated = clamped or limited != u
        if saturated:
            self.saturations += 1
        if not arm:
            dac = valve.zero_volt_code
        cmd = self.link.send_command(dac, arm, answers.boot_id, answers.seq)
        return CommandReport(cmd.seq, limited if arm else 0.0, dac, arm, saturated=saturated)

    def safe(self) -> None:
        last = self.link.last
        if last is None or not self._opened:
            return  # nothing answered yet: the board is disarmed since its boot
        for _ in range(_SAFE_REPEAT):
            self.link.send_command(
                self.calibration.valve.zero_volt_code, False, last.boot_id, last.seq
            )

    # -- health ---------------------------------------------------------------------------
    def silent(self) -> bool:
        return self.link.silent

    def health(self) -> Health:
        counts = self.link.counters.as_dict()
        counts['rejected_commands'] = self.rejected_commands
        counts['valve_saturations'] = self.saturations
        new = {
            k: v - self._last_counts.get(k, 0)
            for k, v in counts.items()
            if k not in _ROUTINE and v != self._last_counts.get(k, 0)
        }
        self._last_counts = counts
        values: dict[str, object] = dict(counts)
        values['protocol'] = 'v1 (insecure)' if self.link.insecure else 'v2'
        values['intruder'] = self.link.intruder or 'none'
        last = self.link.last
        level, message = OK, 'link ok'
        if last is not None:
            values['boot_id'] = last.boot_id
            values['status'] = str(last.status)
            values['faults'] = ','.join(fault_names(last.faults)) or 'none'
            age = (time.monotonic_ns() - (self.link.last_received_ns or 0)) * 1e-9
            values['frame_age_s'] = age
        if self.link.silent:
            level, message = ERROR, 'board silent'
        elif last is not None and Status.ESTOP in last.status:
            level, message = ERROR, 'E-stop pressed'
        elif last is not None and last.faults & ~Fault.BOOT:
            level, message = ERROR, f'board fault latched: {values["faults"]}'
        elif new.keys() & {'board_claims_refused', 'board_unauthenticated'}:
            level, message = WARN, self._intrusion(new)
        elif new:
            level = WARN
            message = 'new: ' + ', '.join(f'{k} +{v}' for k, v in sorted(new.items()))
        intrusions = counts['board_claims_refused'] + counts['board_unauthenticated']
        anomalies = (
            ((intrusions, f'intrusions at the board (the latest from {self.link.intruder})'),)
            if intrusions
            else ()
        )
        return Health(level, message, values, anomalies)

    def _intrusion(self, new: dict[str, int]) -> str:
        """The WARN message when the board refused claims or dropped unauthenticated
        datagrams since the previous report: who, and how many."""
        refused = new.get('board_claims_refused', 0)
        dropped = new.get('board_unauthenticated', 0)
        return (
            f'intruder {self.link.intruder or "unknown"}: the board refused {refused} '
            f'claim(s) and dropped {dropped} unauthenticated datagram(s)'
        )


def _restart_index(frames: list[SensorFrame]) -> int:
    """Which of ``frames`` (new frames, oldest first, a reboot among them) is the first of
    the new boot: the first whose boot id differs from, or whose sequence or board time is
    not after, the one before it; the first frame when none is (the reboot came before)."""
    for i in range(1, len(frames)):
        a, b = frames[i - 1], frames[i]
        if b.boot_id != a.boot_id or b.board_time_us <= a.board_time_us:
            return i
    return 0
