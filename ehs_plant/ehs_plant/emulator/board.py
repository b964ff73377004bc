# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The emulated I/O board: the board's loop over real UDP (its command line:
:mod:`ehs_plant.emulator.cli`, ``ehs_board_emulator``).

It runs the plant physics with the same :class:`~ehs_plant.simulator.PlantSimulator` as the
simulated actuator (nominal or deviated model, eq-60 disturbances, encoder quantisation,
pressure noise) plus a valve null offset, on a steady wall clock (``time.monotonic_ns``;
sample k is due at ``boot + k·T``, so it never drifts), and runs the firmware logic of
:mod:`ehs_plant.emulator.board_state` (command acceptance, arming, latched faults, its own
watchdog, ``dac_update`` rule). It speaks the protocol of :mod:`ehs_hardware.board.protocol`.

A board samples at its tick and its frame leaves at once; the emulator has to integrate the
plant over the period first. So when a command switches the valve while the emulator waits
for the next tick (with at least ``AHEAD_MARGIN_NS`` left), it integrates that period
ahead with the inputs known then; at the tick it takes that result if no input came since
(the very same arithmetic, so the same plant to the bit; ``integrated_ahead`` counts them),
else it integrates the period again with the new input
(:class:`~ehs_plant.emulator.periods.PeriodIntegrator`).

Sensor frames go to the board's owner (:mod:`ehs_plant.emulator.ownership`: one driver
session at a time, claimed and authenticated by protocol version 2 under the rig key, or
version 1 in the insecure mode); without one the board samples but sends nothing. Faults are
injected on request
(:mod:`ehs_plant.emulator.faults`, :mod:`ehs_plant.emulator.uplink`). Every sample taken is a
row of the per-sample :class:`Record` (sensor→command latency, applied DAC, status).
"""

from __future__ import annotations

import csv
import math
import random
import selectors
import socket
import struct
import sys
import time
from array import array
from dataclasses import dataclass, field
from pathlib import Path

from ehs_hardware.board.calibration import BoardCalibration
from ehs_hardware.board.protocol import CommandFrame
from ehs_hardware.board.settings import BoardSettings, DacUpdate
from ehs_plant.emulator.board_state import BoardState, DacEvent
from ehs_plant.emulator.faults import FaultPlan
from ehs_plant.emulator.ownership import Ownership
from ehs_plant.emulator.periods import AHEAD_MARGIN_NS, PeriodIntegrator
from ehs_plant.emulator.uplink import Uplink
from ehs_plant.simulator import Disturbance, PlantSimulator

__all__ = ['ArrivalClock', 'EmulatedBoard', 'Plant', 'Record']

_I32 = (-(1 << 31), (1 << 31) - 1)
_SYSTEM_RANDOM = random.SystemRandom()


def _i32(code: int) -> int:
    """``code`` clipped to the i32 range of the sensor frame's code fields."""
    return min(max(code, _I32[0]), _I32[1])


#: Behind by more than this many periods, the emulator skips samples instead of catching up.
_MAX_CATCH_UP = 100

#: The board's counters (the summary's first values, in this order).
COUNTERS = (
    'samples',
    'frames_sent',
    'dropped',
    'duplicated',
    'delayed',
    'corrupted',
    'frozen_resends',
    'silent',
    'no_peer',
    'commands_lost',
    'datagrams_rejected',
    'unauthenticated',
    'claims_accepted',
    'claims_repeated',
    'claims_refused',
    'claims_deferred',
    'releases',
    'replies_sent',
    'commands_accepted',
    'commands_rejected',
    'overruns',
    'skipped_samples',
    'reboots',
    'encoder_stuck_samples',
    'integrated_ahead',
)

#: Linux ``SO_TIMESTAMPNS`` / ``SCM_TIMESTAMPNS`` (absent from Python's socket module):
#: the kernel stamps each datagram with its arrival time.
_SO_TIMESTAMPNS = 35
_ANC_SIZE = socket.CMSG_SPACE(16)


class ArrivalClock:
    """Arrival times of datagrams on the monotonic clock.

    With kernel timestamps (Linux) a datagram's time is when it reached the host, not when
    the emulator got round to reading it, so a late emulator still switches the valve, feeds
    its watchdog and measures latency at the true arrival. Kernel stamps are CLOCK_REALTIME;
    they are mapped to the monotonic clock with the offset between the two clocks. A mapped
    stamp later than now or earlier than the previous datagram's cannot be an arrival: the
    offset is measured again (counted in :attr:`remeasured`; also once a second) and the
    stamp mapped with it.
    If the offset moved by more than :data:`STEP_NS` the wall clock was stepped
    (:attr:`steps`), and a stamp still implausible (the datagram was queued across the step)
    takes its read time. Otherwise the stamp is clamped to [previous arrival, now] (an
    emulator that stalled reads old datagrams at their true arrival).
    """

    #: An offset that moved by more than this [ns] between two measurements is a step of
    #: the wall clock (far above a measurement's error; NTP slews by at most 0.5 ms/s).
    STEP_NS = 1_000_000
    #: The offset is measured again at least this often [ns] (a step back by less than the
    #: spacing of two datagrams maps plausibly; a slew drifts).
    REMEASURE_NS = 1_000_000_000

    def __init__(self, sock: socket.socket) -> None:
        self.kernel = False
        if sys.platform.startswith('linux'):
            try:
                sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
                self.kernel = True
            except OSError:
                pass
        self._offset = self._measure_offset()
        self._measured_ns = time.monotonic_ns()
        self._last = 0
        self.remeasured = 0
        self.steps = 0

    @staticmethod
    def _measure_offset() -> int:
        """CLOCK_REALTIME minus the monotonic clock [ns], from the realtime read bracketed
        most tightly by two monotonic ones (of five)."""
        width, offset = -1, 0
        for _ in range(5):
            m1, real, m2 = time.monotonic_ns(), time.time_ns(), time.monotonic_ns()
            if width < 0 or m2 - m1 < width:
                width, offset = m2 - m1, real - (m1 + m2) // 2
        return offset

    def arrival_ns(self, ancillary: list[tuple[int, int, bytes]]) -> int:
        now = time.monotonic_ns()
        t = now
        for level, kind, data in ancillary:
            if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMPNS and len(data) >= 16:
                sec, nsec = struct.unpack_from('qq', data)
                t = self._mapped(sec * 1_000_000_000 + nsec, now)
        t = min(max(t, self._last), now)
        self._last = t
        return t

    def _mapped(self, real_ns: int, now: int) -> int:
        """The kernel stamp ``real_ns`` (CLOCK_REALTIME) on the monotonic clock."""
        t = real_ns - self._offset
        if self._last <= t <= now and now - self._measured_ns < self.REMEASURE_NS:
            return t
        self.remeasured += 1
        offset, previous = self._measure_offset(), self._offset
        self._offset, self._measured_ns = offset, now
        t = real_ns - offset
        if abs(offset - previous) > self.STEP_NS:
            self.steps += 1
            if not self._last <= t <= now:
                return now  # queued across the step: its stamp is on the old wall clock
        return t  # no step (a slew, an old datagram): clamped by the caller


@dataclass
class Plant:
    """What the board is wired to: the simulated actuator and its valve's null offset."""

    sim: PlantSimulator
    null_offset: float  # [V] input at which the valve is hydraulically centred (truth)

    def valve_input(self, cal: BoardCalibration, dac: int, amp_enabled: bool) -> float:
        """Valve input relative to the hydraulic null [V]: coil off is 0 V at the input."""
        volts = cal.valve.to_volts(dac) if amp_enabled else 0.0
        return volts - self.null_offset


@dataclass
class Record:
    """One row per sample taken (sent or not); 8 bytes per value (~100 bytes per sample).

    Kept only when it will be written (``ehs_board_emulator --record``, the tests): a board
    that runs for hours without one keeps no row (``keep=False``), so it does not grow."""

    keep: bool = True

    columns: dict[str, array[float]] = field(
        default_factory=lambda: {
            name: array('d')
            for name in (
                'boot_id',
                'seq',
                'board_time_us',
                'sent',
                'send_late_us',
                'latency_us',
                'status',
                'faults',
                'dac_applied',
                'applied_seq',
                'switch_time_us',
                'theta',
                'u_valve',
            )
        }
    )

    def add(self, **values: float) -> int:
        """Append a row and return its index; -1 (nothing kept) when not ``keep``."""
        if not self.keep:
            return -1
        for name, column in self.columns.items():
            column.append(values[name])
        return len(self.columns['seq']) - 1

    def write(self, path: Path, summary: dict[str, float]) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.suffix == '.csv':
            with open(path, 'w', newline='', encoding='utf-8') as stream:
                writer = csv.writer(stream)
                writer.writerow(list(self.columns))
                writer.writerows(zip(*self.columns.values(), strict=True))
            with open(path.with_suffix('.summary.csv'), 'w', encoding='utf-8') as stream:
                stream.writelines(f'{k},{v}\n' for k, v in summary.items())
            return
        import numpy as np

        arrays = {k: np.frombuffer(v, dtype=float) for k, v in self.columns.items()}
        arrays.update({f'summary_{k}': np.asarray(v, dtype=float) for k, v in summary.items()})
        np.savez(path, **arrays)  # type: ignore[arg-type]  # numpy stubs: kwds meet allow_pickle


class EmulatedBoard:
    """The board's loop: sample, integrate, judge commands, send frames, inject faults."""

    def __init__(
        self,
        sock: socket.socket,
        settings: BoardSettings,
        calibration: BoardCalibration,
        plant: Plant,
        period: int,
        faults: FaultPlan,
        load_at_engage: bool = False,
        key: bytes | None = None,
        spin_ns: int = 0,
    ) -> None:
        """``key``: the rig key (protocol version 2); None: version 1, unauthenticated (the
        insecure mode). ``load_at_engage``: hold the plant's eq-60 disturbance off until the
        first sample
        at which the board is armed with a DAC code other than 0 V's (the controller has
        engaged: its standby commands are exactly 0 V), and run the disturbance's clock from
        0 there, as the scenario's time runs from the engagement (``ehs_launch --emulate``);
        False: from the start, on the board's clock. ``spin_ns``: poll, awake, for this long
        [ns] before each tick (0: sleep until it)."""
        self.sock = sock
        self.spin_ns = spin_ns
        self.settings = settings
        self.cal = calibration
        self.plant = plant
        self.period = period  # [ns], a whole number of µs
        self.faults = faults
        self.record = Record()
        self.stop = False
        self.state = self._new_state()
        self.backlog: list[tuple[bytes, tuple[str, int], int]] = []
        self.clock = ArrivalClock(sock)
        self.sent_index: dict[tuple[int, int], tuple[int, int]] = {}
        self.counts = dict.fromkeys(COUNTERS, 0)
        self.uplink = Uplink(sock, faults, faults.rng(), self.counts)
        self.owners = Ownership(key, self.state.watchdog_us)
        self._stuck_counts: int | None = None
        self.trips: list[tuple[int, int]] = []
        self._load: Disturbance | None = None
        #: The period being waited for (start µs, end µs, input at its start).
        self._open: tuple[int, int, float] | None = None
        self.periods = PeriodIntegrator(plant, calibration, self.counts)
        if load_at_engage and plant.sim.disturbance.enabled:
            self._load = plant.sim.disturbance
            plant.sim.disturbance = Disturbance()  # off until the engagement

    def _apply_load(self, t_us: int) -> None:
        """Switch the held-back disturbance on at the engagement (at a sample), its clock
        from 0: d(t) of eq 60 then has the phase it has in the scenario (case 1's step meets
        the disturbance's crest, as offline; on the board's clock it met other phases, and
        the step needed more than the 10 V the valve has)."""
        st = self.state
        if st.armed and st.dac != st.zero_code:
            self.plant.sim.t = 0.0
            self.plant.sim.disturbance = self._load  # type: ignore[assignment]
            self._load = None

    def _new_state(self) -> BoardState:
        v = self.cal.valve
        return BoardState(
            zero_code=v.zero_volt_code,
            dac_min=v.dac_min,
            dac_max=v.dac_max,
            watchdog_us=round(self.settings.watchdog_ms * 1000.0),
            max_command_age=self.settings.max_command_age,
            dac_update=self.settings.dac_update,
            boot_id=self._boot_id(),
        )

    def _boot_id(self) -> int:
        """A random non-zero id, never the previous boot's (a restarted process too)."""
        previous = getattr(self, 'state', None)
        while True:
            boot_id = _SYSTEM_RANDOM.randrange(1, 1 << 32)
            if previous is None or boot_id != previous.boot_id:
                return boot_id

    # -- input ----------------------------------------------------------------------------
    def _receive(self, boot_ns: int, due_ns: int) -> None:
        """Read every waiting datagram with its arrival time; one that arrived before the
        sample due at ``due_ns`` is judged now, the others after that sample (as a board's
        timer interrupt would order them)."""
        while True:
            try:
                data, anc, _flags, addr = self.sock.recvmsg(2048, _ANC_SIZE)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            arrived = self.clock.arrival_ns(anc)
            if arrived < due_ns and not self.backlog:
                self._datagram(data, addr, arrived, boot_ns)
            else:
                self.backlog.append((data, addr, arrived))

    def _catch_up_input(self, due_ns: int, boot_ns: int) -> None:
        """Before the sample due at ``due_ns``: everything that arrived before it."""
        self._receive(boot_ns, due_ns)
        self._take_backlog(due_ns, boot_ns)

    def _take_backlog(self, due_ns: int, boot_ns: int) -> None:
        """Judge the datagrams read late that arrived before the sample due at ``due_ns``
        (a late emulator keeps the board's order of events: sample, then what came after)."""
        keep = []
        for item in self.backlog:
            if item[2] < due_ns:
                self._datagram(item[0], item[1], item[2], boot_ns)
            else:
                keep.append(item)
        self.backlog = keep

    def _datagram(self, data: bytes, addr: tuple[str, int], now_ns: int, boot_ns: int) -> None:
        if self.uplink.chance(self.faults.drop_commands):
            self.counts['commands_lost'] += 1
            return
        now_us = max(0, now_ns - boot_ns) // 1000
        admitted = self.owners.admit(data, addr, self.state, now_us)
        if admitted.reply is not None:
            self.uplink.reply(admitted.reply, addr)
        self.uplink.peer = self.owners.peer
        cmd = admitted.command
        if cmd is None:
            self.counts[admitted.counter] += 1
            if admitted.counter == 'unauthenticated':
                self.counts['datagrams_rejected'] += 1
            return
        outcome = self.state.on_command(cmd, now_us)
        if outcome in ('accepted', 'arm_refused'):
            self.counts['commands_accepted'] += 1
            self._note_latency(cmd, now_ns)
        else:
            self.counts['commands_rejected'] += 1
            key = f'rejected_{outcome}'
            self.counts[key] = self.counts.get(key, 0) + 1

    def _note_latency(self, cmd: CommandFrame, now_ns: int) -> None:
        hit = self.sent_index.pop((cmd.boot_id, cmd.answers_seq), None)
        if hit is not None and hit[0] >= 0:
            row, sent_ns = hit
            self.record.columns['latency_us'][row] = (now_ns - sent_ns) / 1000.0

    def _wait_until(self, due_ns: int, boot_ns: int, selector: selectors.BaseSelector) -> None:
        """Take the input until the tick due at ``due_ns``: asleep in ``select`` until
        :attr:`spin_ns` before it, then polling (a board's timer is on time; a process woken
        from its sleep is tens of µs late on a busy or virtual machine)."""
        spin_from = due_ns - self.spin_ns
        while not self.stop:
            now = time.monotonic_ns()
            self.uplink.flush_delayed(now)
            if now >= due_ns:
                return
            delayed = self.uplink.next_delayed_ns()
            wake = spin_from if delayed is None else min(spin_from, delayed)
            if selector.select(max(0.0, (wake - now) / 1e9)):
                self._receive(boot_ns, due_ns)
                if self._open is not None and due_ns - time.monotonic_ns() > AHEAD_MARGIN_NS:
                    self.periods.integrate_ahead(self.state, *self._open)

    # -- one sample -----------------------------------------------------------------------
    def _period(self, k: int, u_start: float) -> float:
        """The plant over the period that ends at sample ``k``; the input held at its end."""
        start_us, end_us = ((k - 1) * self.period) // 1000, (k * self.period) // 1000
        return self.periods.integrate(self.state, start_us, end_us, u_start)

    def _sample(
        self, t_us: int, wall_s: float, late_ns: int, u_held: float, emit: bool = True
    ) -> float:
        """Sample instant ``t_us``: firmware tick, sensors, frame; returns the input held
        from now on (a change at the instant itself, safe state or next_tick, included)."""
        st = self.state
        st.tick(t_us, self.faults.estop(wall_s))
        if self._load is not None:
            self._apply_load(t_us)
        u_now = self._advance(u_held, t_us)
        m = self.plant.sim.measure()
        enc = self.cal.encoder.to_counts(m.theta)
        if self.faults.encoder_stuck(wall_s):
            if self._stuck_counts is None:
                self._stuck_counts = enc
            enc = self._stuck_counts
            self.counts['encoder_stuck_samples'] += 1
        else:
            self._stuck_counts = None
        adc_a = self.cal.pressure_a.to_adc(m.p_a)
        adc_b = self.cal.pressure_b.to_adc(m.p_b)
        frame = st.frame(t_us, _i32(enc), _i32(adc_a), _i32(adc_b), self.owners.report())
        data = self.owners.encode_sensor(frame)
        send_ns = time.monotonic_ns()
        sent = self.uplink.emit(data, wall_s) if emit else False
        row = self.record.add(
            boot_id=frame.boot_id,
            seq=frame.seq,
            board_time_us=t_us,
            sent=float(sent),
            send_late_us=late_ns / 1000.0,
            latency_us=math.nan,
            status=int(frame.status),
            faults=int(frame.faults),
            dac_applied=frame.dac_applied,
            applied_seq=frame.applied_seq,
            switch_time_us=frame.switch_time_us,
            theta=m.theta,
            u_valve=u_now,
        )
        if sent:
            self.sent_index[(frame.boot_id, frame.seq)] = (row, send_ns)
            if len(self.sent_index) > 4096:
                self.sent_index.pop(next(iter(self.sent_index)))
        self.counts['samples'] += 1
        return u_now

    def _advance(self, u: float, t_us: int) -> float:
        """The input held from ``t_us`` on: ``u`` updated by the DAC changes up to ``t_us``."""
        keep: list[DacEvent] = []
        for ev in sorted(self.state.events, key=lambda e: e.time_us):
            if ev.time_us <= t_us:
                u = self.plant.valve_input(self.cal, ev.dac, ev.amp_enabled)
            else:
                keep.append(ev)
        self.state.events = keep
        return u

    # -- the loop -------------------------------------------------------------------------
    def run(self, duration: float = 0.0) -> None:
        """Run until :attr:`stop` is set or ``duration`` [s] of wall time (0 = forever)."""
        # select(2), not the default epoll: epoll's timeout counts whole milliseconds (Python
        # rounds a wait up to the next one), so at 1 kHz a tick would wake up to a period
        # late; select's timeout is a timeval (µs). One socket: no cost to scale.
        selector = selectors.SelectSelector()
        selector.register(self.sock, selectors.EVENT_READ)
        start_ns = time.monotonic_ns()
        boot_ns = start_ns
        end_ns = start_ns + round(duration * 1e9) if duration > 0.0 else None
        rebooted = False
        k = 0
        u_held = self.plant.valve_input(self.cal, self.state.dac, self.state.amp)
        try:
            while not self.stop:
                due = boot_ns + k * self.period
                if end_ns is not None and due > end_ns:
                    break
                self._take_backlog(due, boot_ns)
                self._open = (((k - 1) * self.period) // 1000, (k * self.period) // 1000, u_held)
                self._open = self._open if k > 0 else None
                self._wait_until(due, boot_ns, selector)
                if self.stop:
                    break
                self._catch_up_input(due, boot_ns)
                now = time.monotonic_ns()
                late = now - due
                if late > _MAX_CATCH_UP * self.period:
                    # a stall: take the missed samples without sending them (counted; they
                    # are in the record with sent = 0)
                    missed = late // self.period
                    self.counts['skipped_samples'] += missed
                    for _ in range(missed):
                        t_us = (k * self.period) // 1000
                        if k > 0:
                            u_held = self.periods.integrate(
                                self.state, ((k - 1) * self.period) // 1000, t_us, u_held
                            )
                        self._catch_up_input(boot_ns + k * self.period, boot_ns)
                        wall_s = (boot_ns + k * self.period - start_ns) / 1e9
                        u_held = self._sample(t_us, wall_s, late, u_held, emit=False)
                        k += 1
                    continue
                if late > self.period:
                    self.counts['overruns'] += 1
                t_us = (k * self.period) // 1000
                if k > 0:
                    u_held = self.periods.integrate(
                        self.state, ((k - 1) * self.period) // 1000, t_us, u_held
                    )
                wall_s = (due - start_ns) / 1e9
                if not rebooted and wall_s >= self.faults.reboot_at:
                    rebooted = True
                    self.trips.extend(self.state.watchdog_trips)
                    self.state = self._new_state()
                    self.uplink.reset()
                    self.owners.reset()
                    self.counts['reboots'] += 1
                    self.periods.forget()
                    boot_ns, k, t_us = due, 0, 0
                    u_held = self.plant.valve_input(self.cal, self.state.dac, False)
                u_held = self._sample(t_us, wall_s, late, u_held)
                k += 1
        finally:
            selector.close()
            self.trips.extend(self.state.watchdog_trips)

    def summary(self) -> dict[str, float]:
        out: dict[str, float] = {k: float(v) for k, v in self.counts.items()}
        out['period_s'] = self.period / 1e9
        out['watchdog_ms'] = self.settings.watchdog_ms
        out['dac_update_next_tick'] = float(self.settings.dac_update is DacUpdate.NEXT_TICK)
        trips = [(trip - last) / 1000.0 for trip, last in self.trips]
        out['watchdog_trips'] = float(len(trips))
        out['watchdog_trip_ms_max'] = max(trips) if trips else math.nan
        out['watchdog_trip_ms_min'] = min(trips) if trips else math.nan
        return out
