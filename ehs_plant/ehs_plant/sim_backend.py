# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The simulated plant as an actuator backend, ROS-free: in virtual time (lockstep) or paced
on the steady wall clock (the real-time simulated plant).

:meth:`SimulatedBackend.read` returns sample k = 0, 1, …; each call after the first first
integrates the period ``[t_k, t_(k+1)]`` with what the valve had over it. A command written
for sample k switches the valve at ``t_k + latency`` (``immediate``; ``latency = 0`` is the
lockstep plant of docs/topic_contract.md, bit for bit the offline run) or at ``t_(k+1)``
(``next_tick``). The applied report is the same as the board's: value, the command sequence
it came from, and when it switched.

``paced=True``: sample k is due at ``t0 + k·T`` of ``time.monotonic_ns()`` (``t0`` = the
first read); :meth:`read` waits for it (up to its timeout), integrates every period that has
elapsed (a late read skips the samples in between, counted as ``overruns``, and never
replays them) and returns the newest sample. An ``immediate`` command switches the valve at
its arrival (its wall-clock offset into the running period); a command may answer one of the
last ``max_command_age + 1`` samples, as on the I/O board. Reads (a reader thread) and writes
(the node's spin thread) may run concurrently.
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict

from ehs_hardware import backend
from ehs_hardware.backend import (
    ActuatorBackend,
    AppliedReport,
    CommandReport,
    Health,
    SensorReading,
)
from ehs_hardware.board.settings import DacUpdate
from ehs_plant.simulator import PlantSimulator, Truth
from ehs_plant.valve_segments import step_piecewise
from ehs_runtime.errors import ParameterError
from ehs_runtime.timebase import period_ns

__all__ = ['SimulatedBackend']

_BOOT_ID = 1


class SimulatedBackend(ActuatorBackend):
    """Drive a :class:`PlantSimulator` one sample at a time.

    Parameters
    ----------
    sim : the simulated actuator (its state and time are where the run starts).
    period : T [s], a whole number of ns.
    dac_update : when a command reaches the valve.
    valve_limit : symmetric saturation of ``u`` [V] (``inf`` = off, as in the paper's runs).
    latency : ``immediate`` only: the switch lies this far after the sample it answers [s],
        in ``[0, period)`` (not paced).
    paced : run on the steady wall clock (see the module doc).
    max_command_age : a command may answer one of the last ``max_command_age + 1`` samples.
    """

    hardware_id = 'ehs_sim'

    def __init__(
        self,
        sim: PlantSimulator,
        period: float,
        dac_update: DacUpdate = DacUpdate.IMMEDIATE,
        *,
        valve_limit: float = math.inf,
        latency: float = 0.0,
        paced: bool = False,
        max_command_age: int = 0,
    ) -> None:
        self.period_ns = period_ns(period)
        self.period = period
        if math.isnan(valve_limit) or valve_limit <= 0.0:
            raise ParameterError(f'valve_limit must be > 0 V (inf = off), got {valve_limit!r}')
        if not 0.0 <= latency < period:
            raise ParameterError(f'latency must lie in [0, period), got {latency!r}')
        self.sim = sim
        self.dac_update = DacUpdate(dac_update)
        self.valve_limit = float(valve_limit)
        self.latency = float(latency)
        self.paced = paced
        self.max_command_age = int(max_command_age)
        #: Held while integrating or writing (a paced backend is read from another thread).
        self.lock = threading.Lock()
        self._t0 = 0
        self._last_seq = 0  # the newest sample a command answered
        self.overruns = 0
        self._jitter_sum = 0.0
        self._jitter_max = 0.0
        self._jitter_n = 0
        self._truths: OrderedDict[int, Truth] = OrderedDict()
        self._k = -1
        self._seq = 0
        self._u = 0.0
        self._switches: list[tuple[float, float]] = []
        self._pending: tuple[float, int, bool] | None = None
        self._applied = AppliedReport(0.0, 0.0, None, None, 0, False)
        self._next_applied: AppliedReport | None = None
        self.rejected_commands = 0
        self.saturations = 0
        self.stale_commands = 0
        self._reported = (0, 0, 0)

    def open(self) -> None:
        self._k = -1

    def close(self) -> None:
        self.safe()

    def safe(self) -> None:
        with self.lock:
            self._pending = None
            self._switches = []
            self._next_applied = None
            self._u = 0.0
            if self._applied.amplifier_enabled or self._applied.u != 0.0:
                self._applied = AppliedReport(0.0, 0.0, None, None, self._now_ns(), False)

    def _now_ns(self) -> int:
        return max(self._k, 0) * self.period_ns

    def read(self, timeout: float) -> SensorReading | None:
        if self.paced and self._k >= 0:
            due = self._t0 + (self._k + 1) * self.period_ns
            now = time.monotonic_ns()
            if now < due:
                if timeout <= 0.0:
                    return None
                time.sleep(min((due - now) * 1e-9, timeout))
                now = time.monotonic_ns()
                if now < due:
                    return None
            jitter = (now - due) * 1e-9
            self._jitter_sum += jitter
            self._jitter_max = max(self._jitter_max, jitter)
            self._jitter_n += 1
            k_new = (now - self._t0) // self.period_ns
            self.overruns += k_new - self._k - 1
            with self.lock:
                if k_new - self._k > 1000:  # suspended for over a second: do not replay it all
                    self._k = k_new - 1
                while self._k < k_new:
                    self._step()
                return self._sample()
        with self.lock:
            if self._k >= 0:
                self._step()
            else:
                self._k = 0
                self._t0 = time.monotonic_ns()
            return self._sample()

    def _step(self) -> None:
        """Integrate ``[t_k, t_(k+1)]`` and move to sample k + 1 (with :attr:`lock` held)."""
        self._u = step_piecewise(self.sim, self.period_ns * 1e-9, self._u, self._switches)
        self._switches = []
        if self._next_applied is not None:
            self._applied = self._next_applied
            self._next_applied = None
        self._k += 1
        if self._pending is not None:
            u, seq, arm = self._pending
            self._pending = None
            self._u = u
            origin = seq if arm else None
            self._applied = AppliedReport(u, u, None, origin, self._now_ns(), arm)

    def _sample(self) -> SensorReading:
        m = self.sim.measure()
        truths = self._truths
        truths[self._k] = self.sim.truth()
        while len(truths) > 64:
            truths.popitem(last=False)
        return SensorReading(
            seq=self._k,
            boot_id=_BOOT_ID,
            time_ns=self._k * self.period_ns,
            received_ns=time.monotonic_ns(),
            theta=m.theta,
            p_a=m.p_a,
            p_b=m.p_b,
            applied=self._applied,
            armed=self._applied.amplifier_enabled,
        )

    def truth_of(self, seq: int) -> Truth | None:
        """The true state at sample ``seq`` (one of the last 64), for ``sim/truth``."""
        with self.lock:
            return self._truths.get(seq)

    def write(self, u: float, *, arm: bool, answers: SensorReading) -> CommandReport:
        with self.lock:
            return self._write(u, arm, answers)

    def _write(self, u: float, arm: bool, answers: SensorReading) -> CommandReport:
        self._seq += 1
        age = self._k - answers.seq
        if (
            answers.boot_id != _BOOT_ID
            or not 0 <= age <= self.max_command_age
            or answers.seq < self._last_seq
        ):
            self.stale_commands += 1
            return CommandReport(self._seq, 0.0, None, False, rejected=True)
        self._last_seq = answers.seq
        rejected = not (isinstance(u, (int, float)) and math.isfinite(u))
        if rejected:
            self.rejected_commands += 1
            arm, value = False, 0.0
        else:
            value = min(max(float(u), -self.valve_limit), self.valve_limit)
            if value != u:
                self.saturations += 1
        if not arm:
            value = 0.0
        if self.dac_update is DacUpdate.NEXT_TICK:
            self._pending = (value, self._seq, arm)
        else:
            if self.paced:  # on arrival: its offset into the running period, on the wall clock
                elapsed = time.monotonic_ns() - self._t0 - self._k * self.period_ns
                offset_ns = min(max(elapsed, 0), self.period_ns - 1)
            else:
                offset_ns = round(self.latency * 1e9)
            latency = offset_ns * 1e-9 if self.paced else self.latency
            switch_ns = self._k * self.period_ns + offset_ns
            self._switches = [s for s in self._switches if s[0] < latency]
            self._switches.append((latency, value))
            report = AppliedReport(value, value, None, self._seq if arm else None, switch_ns, arm)
            if offset_ns == 0:
                self._applied = report  # switched at the sampling instant itself
            else:
                self._next_applied = report
        return CommandReport(
            self._seq, value, None, arm, saturated=not rejected and value != u, rejected=rejected
        )

    def health(self) -> Health:
        counts = (self.rejected_commands, self.saturations, self.stale_commands)
        values: dict[str, object] = {
            'rejected_commands': counts[0],
            'valve_saturations': counts[1],
            'stale_commands': counts[2],
            'sqrt_clamps': self.sim.clamp_count,
        }
        if self.paced:
            values['overruns'] = self.overruns
            if self._jitter_n:
                values['jitter_mean_s'] = self._jitter_sum / self._jitter_n
                values['jitter_max_s'] = self._jitter_max
            self._jitter_sum = self._jitter_max = 0.0
            self._jitter_n = 0
        new = counts != self._reported
        self._reported = counts
        if new:
            return Health(backend.WARN, 'new rejected, saturated or stale commands', values)
        return Health(backend.OK, 'ok', values)
