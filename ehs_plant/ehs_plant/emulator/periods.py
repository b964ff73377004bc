# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The emulated board's plant over one period at a time, ahead of the tick when it can.

A board samples at its tick and its frame leaves at once; the emulator has to integrate the
plant over the period first. :meth:`PeriodIntegrator.integrate_ahead`, called while the board
waits for the tick after a command switched the valve, integrates the period with the inputs
known then and leaves the plant as it was; :meth:`PeriodIntegrator.integrate` at the tick
takes that result when no input came since (the very same arithmetic: the same plant to the
bit; counted as ``integrated_ahead``), else integrates the period again with the new input.
Each constant piece of the valve input is integrated separately, so a switch on arrival acts
at its µs instant (:func:`~ehs_plant.valve_segments.step_piecewise`).
"""

from __future__ import annotations

from collections.abc import MutableMapping, Sequence
from dataclasses import dataclass
from typing import Protocol

from ehs_hardware.board.calibration import BoardCalibration
from ehs_plant.emulator.board_state import BoardState, DacEvent
from ehs_plant.simulator import PlantSimulator
from ehs_plant.valve_segments import step_piecewise

__all__ = ['AHEAD_MARGIN_NS', 'PeriodIntegrator']

#: A period is integrated ahead only while at least this long [ns] is left before its sample
#: is due: the integration must not delay the frame.
AHEAD_MARGIN_NS = 150_000

#: (start µs, end µs, input at the start, the events then): what a period's result depends on.
Key = tuple[int, int, float, tuple[DacEvent, ...]]


class WiredPlant(Protocol):
    """The board's plant (``ehs_plant.emulator.board.Plant``)."""

    sim: PlantSimulator

    def valve_input(self, cal: BoardCalibration, dac: int, amp_enabled: bool) -> float: ...


@dataclass(frozen=True)
class _SimState:
    """What integrating a period changes in a :class:`PlantSimulator`."""

    x: tuple[float, float, float]
    t: float
    counts: tuple[int, int, int]

    @classmethod
    def of(cls, sim: PlantSimulator) -> _SimState:
        return cls(sim.x, sim.t, (sim.clamp_count, sim.saturation_count, sim.rejected_count))

    def apply(self, sim: PlantSimulator) -> None:
        sim.x, sim.t = self.x, self.t
        sim.clamp_count, sim.saturation_count, sim.rejected_count = self.counts


@dataclass(frozen=True)
class _Ahead:
    """A period integrated ahead: for which inputs, the plant after it, the events after
    the period, the input held at its end."""

    key: Key
    after: _SimState
    keep: tuple[DacEvent, ...]
    u_end: float


class PeriodIntegrator:
    """Integrates ``plant`` over the board's periods (see the module doc); ``counts`` gets
    ``integrated_ahead``."""

    def __init__(
        self, plant: WiredPlant, calibration: BoardCalibration, counts: MutableMapping[str, int]
    ) -> None:
        self.plant = plant
        self.cal = calibration
        self.counts = counts
        self._ahead: _Ahead | None = None

    def integrate(self, state: BoardState, start_us: int, end_us: int, u_start: float) -> float:
        """Integrate [start, end] with the DAC changes of ``state`` inside it (they are
        taken); the input held at its end."""
        events = tuple(state.events)
        ahead, self._ahead = self._ahead, None
        if ahead is not None and ahead.key == (start_us, end_us, u_start, events):
            ahead.after.apply(self.plant.sim)
            state.events = list(ahead.keep)
            self.counts['integrated_ahead'] += 1
            return ahead.u_end
        switches, keep = self._switches(events, start_us, end_us)
        state.events = keep
        return step_piecewise(self.plant.sim, (end_us - start_us) * 1e-6, u_start, switches)

    def integrate_ahead(
        self, state: BoardState, start_us: int, end_us: int, u_start: float
    ) -> None:
        """Integrate [start, end] now with the inputs known so far, the plant left as it
        was (kept for :meth:`integrate` at the tick)."""
        events = tuple(state.events)
        key = (start_us, end_us, u_start, events)
        if self._ahead is not None and self._ahead.key == key:
            return
        sim = self.plant.sim
        before = _SimState.of(sim)
        switches, keep = self._switches(events, start_us, end_us)
        u_end = step_piecewise(sim, (end_us - start_us) * 1e-6, u_start, switches)
        self._ahead = _Ahead(key, _SimState.of(sim), tuple(keep), u_end)
        before.apply(sim)

    def forget(self) -> None:
        """Drop a period integrated ahead (the board rebooted)."""
        self._ahead = None

    def _switches(
        self, events: Sequence[DacEvent], start_us: int, end_us: int
    ) -> tuple[list[tuple[float, float]], list[DacEvent]]:
        """The input switches of ``events`` inside [start, end) and the events after it."""
        keep: list[DacEvent] = []
        switches: list[tuple[float, float]] = []
        for ev in sorted(events, key=lambda e: e.time_us):
            if ev.time_us >= end_us:
                keep.append(ev)
                continue
            offset = max(0, ev.time_us - start_us) * 1e-6
            if switches and switches[-1][0] == offset:
                switches.pop()
            switches.append((offset, self.plant.valve_input(self.cal, ev.dac, ev.amp_enabled)))
        return switches, keep
