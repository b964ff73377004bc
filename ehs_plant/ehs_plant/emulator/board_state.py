# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The board's firmware logic, without I/O: command acceptance, arming, faults, watchdog, DAC.

This is what docs/hardware.md asks a firmware to do, written once so the emulated board runs
it; times are board microseconds since boot. Rules:

- A command is *valid* when it decodes, carries this boot's id, answers one of the last
  ``max_command_age + 1`` sensor samples, and its sequence is newer than the last valid one
  of the session. Only a valid command feeds the watchdog. Who may send commands at all (the
  owner, the claims) is :mod:`ehs_plant.emulator.ownership`; a session that begins or ends
  puts the board in the safe state and starts the command sequence over.
- The amplifier is enabled only by a valid command with the arm flag while no fault is
  latched and the E-stop is released. Disarmed: DAC at the 0 V code, amplifier disabled.
- Faults (E-stop, watchdog while armed, boot) latch; a valid *disarmed* command clears
  those whose cause is gone. So a driver that keeps streaming arm=1 never re-arms by itself.
- ``immediate``: an armed command is written to the DAC on arrival; ``next_tick``: at the
  next sample instant. Disarming always acts at once.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ehs_hardware.board.protocol import (
    COUNTER_MODULUS,
    HELLO_BOOT_ID,
    CommandFrame,
    Fault,
    SensorFrame,
    Status,
    seq_add,
    seq_diff,
)
from ehs_hardware.board.settings import DacUpdate

__all__ = ['BoardState', 'DacEvent']


@dataclass(frozen=True)
class DacEvent:
    """The valve input changed at ``time_us``: DAC code and amplifier enable from then on."""

    time_us: int
    dac: int
    amp_enabled: bool


@dataclass(kw_only=True, eq=False)
class BoardState:
    """The firmware state machine of one boot of the board: its configuration (the
    keyword arguments) and its state (set by the rules below)."""

    zero_code: int
    dac_min: int
    dac_max: int
    watchdog_us: int
    max_command_age: int
    dac_update: DacUpdate
    boot_id: int
    seq: int | None = field(default=None, init=False)  # the last sensor sample taken
    faults: Fault = field(default=Fault.BOOT, init=False)
    estop: bool = field(default=False, init=False)
    armed: bool = field(default=False, init=False)
    amp: bool = field(default=False, init=False)
    dac: int = field(default=0, init=False)
    clamped: bool = field(default=False, init=False)
    from_command: bool = field(default=False, init=False)
    applied_seq: int = field(default=0, init=False)
    switch_us: int = field(default=0, init=False)
    last_cmd_seq: int | None = field(default=None, init=False)
    last_valid_us: int | None = field(default=None, init=False)
    pending: tuple[CommandFrame, int] | None = field(default=None, init=False)
    accepted: int = field(default=0, init=False)
    rejected: int = field(default=0, init=False)
    #: (trip time, last valid command)
    watchdog_trips: list[tuple[int, int]] = field(default_factory=list, init=False)
    events: list[DacEvent] = field(default_factory=list, init=False)

    def __post_init__(self) -> None:
        if self.boot_id == HELLO_BOOT_ID:
            raise ValueError('a board never boots with id 0 (reserved for HELLO)')
        self.dac = self.zero_code

    # -- commands -----------------------------------------------------------------------
    def on_command(self, cmd: CommandFrame, now_us: int) -> str:
        """Judge one decoded command frame; returns the outcome (for counters)."""
        if cmd.is_hello:
            return 'hello'
        outcome = self._judge(cmd)
        if outcome != 'accepted':
            self.rejected += 1
            return outcome
        self.accepted += 1
        self.last_cmd_seq = cmd.seq
        self.last_valid_us = now_us
        if not cmd.arm:
            cleared = Fault.WATCHDOG | Fault.BOOT | (Fault(0) if self.estop else Fault.ESTOP)
            self.faults &= ~cleared
            self.pending = None
            self._safe(now_us)
            return outcome
        if self.faults or self.estop:
            self.pending = None
            self._safe(now_us)
            return 'arm_refused'
        self.armed = True
        if self.dac_update is DacUpdate.NEXT_TICK:
            self.pending = (cmd, now_us)
        else:
            self._apply(cmd, now_us)
        return outcome

    def _judge(self, cmd: CommandFrame) -> str:
        if cmd.boot_id != self.boot_id:
            return 'wrong_boot'
        if self.seq is None:
            return 'no_sample'
        age = seq_diff(self.seq, cmd.answers_seq)
        # ARM clear is the safe state whatever sample it answers: a driver that lost the
        # sensor frames (a board silent on its way out) can still disarm it
        if cmd.arm and age < 0:
            return 'future_answer'
        if cmd.arm and age > self.max_command_age:
            return 'old_answer'
        if self.last_cmd_seq is not None and seq_diff(cmd.seq, self.last_cmd_seq) <= 0:
            return 'duplicate'
        return 'accepted'

    def _apply(self, cmd: CommandFrame, t_us: int) -> None:
        dac = min(max(cmd.dac, self.dac_min), self.dac_max)
        self.clamped = dac != cmd.dac
        self.dac = dac
        self.amp = True
        self.from_command = True
        self.applied_seq = cmd.seq
        self.switch_us = t_us
        self.events.append(DacEvent(t_us, dac, True))

    def _safe(self, t_us: int) -> None:
        """Disarm: 0 V code, amplifier disabled (a new switch only if something changed)."""
        self.armed = False
        self.pending = None
        if self.amp or self.dac != self.zero_code or self.from_command:
            self.amp = False
            self.dac = self.zero_code
            self.clamped = False
            self.from_command = False
            self.switch_us = t_us
            self.events.append(DacEvent(t_us, self.zero_code, False))

    def new_session(self, now_us: int) -> None:
        """A driver session begins (claim accepted) or ends (release): the safe state, and
        the command sequence starts over (a new driver counts from 1)."""
        self._safe(now_us)
        self.last_cmd_seq = None

    # -- sample instant -----------------------------------------------------------------
    def watchdog_expired(self, now_us: int) -> bool:
        return self.last_valid_us is None or now_us - self.last_valid_us > self.watchdog_us

    def tick(self, now_us: int, estop: bool) -> None:
        """The sample instant: E-stop input, watchdog, pending command (next_tick)."""
        self.estop = estop
        if estop:
            self.faults |= Fault.ESTOP
        if self.armed and self.watchdog_expired(now_us):
            self.faults |= Fault.WATCHDOG
            assert self.last_valid_us is not None
            self.watchdog_trips.append((now_us, self.last_valid_us))
        if self.faults and (self.armed or self.amp):
            self._safe(now_us)
        if self.pending is not None and self.pending[1] < now_us:
            cmd, _ = self.pending
            self.pending = None
            self._apply(cmd, now_us)
        self.seq = 0 if self.seq is None else seq_add(self.seq, 1)

    def status(self, now_us: int) -> Status:
        s = Status(0)
        if self.amp:
            s |= Status.AMP_ENABLED
        if self.armed:
            s |= Status.ARMED
        if self.estop:
            s |= Status.ESTOP
        if self.watchdog_expired(now_us):
            s |= Status.WATCHDOG
        if self.from_command:
            s |= Status.DAC_FROM_COMMAND
        if self.clamped:
            s |= Status.DAC_CLAMPED
        if self.dac_update is DacUpdate.NEXT_TICK:
            s |= Status.NEXT_TICK
        return s

    def frame(
        self,
        now_us: int,
        encoder_counts: int,
        adc_a: int,
        adc_b: int,
        owners: tuple[int, int, bytes, int] = (0, 0, bytes(4), 0),
    ) -> SensorFrame:
        """The sensor frame of the sample just taken by :meth:`tick` at ``now_us``;
        ``owners``: the ownership's report (claims refused, unauthenticated datagrams,
        intruder address and port; version 2)."""
        assert self.seq is not None
        return SensorFrame(
            boot_id=self.boot_id,
            seq=self.seq,
            board_time_us=now_us,
            encoder_counts=encoder_counts,
            adc_a=adc_a,
            adc_b=adc_b,
            dac_applied=self.dac,
            rx_command_seq=self.last_cmd_seq if self.last_cmd_seq is not None else 0,
            applied_seq=self.applied_seq if self.from_command else 0,
            switch_time_us=self.switch_us,
            status=self.status(now_us),
            faults=self.faults,
            commands_accepted=self.accepted % COUNTER_MODULUS,
            commands_rejected=self.rejected % COUNTER_MODULUS,
            claims_refused=owners[0],
            unauthenticated=owners[1],
            intruder_ip=owners[2],
            intruder_port=owners[3],
        )
