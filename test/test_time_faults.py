# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The wall clock stepped during a run does not affect the loop (docs/reliability.md §6).

The host clock is never stepped here. Instead:

- every time source of the packages is listed from their source (AST): no module
  reads the wall clock (``time.time``, ``datetime.now``, an rclpy ``SYSTEM_TIME`` or
  ``ROS_TIME`` clock, ``node.get_clock()``, a timer on the node's default ROS clock) except
  the few listed in :data:`WALL_CLOCK_USES`, none of which is on the loop; everything else
  that tells time uses ``time.monotonic*``/``perf_counter`` or the steady rclpy clock;
- the cores (plant, estimator, planner, controller, the offline latency model) run a
  scenario with ``time.time``/``time.time_ns`` jumping by +1 h and by -1 h half-way: every
  signal is bit-identical to an undisturbed run;
- the board emulator's datagram arrival times (kernel ``SO_TIMESTAMPNS`` stamps are
  CLOCK_REALTIME) follow the steady clock through a step of ±1 h (``time.time_ns``, the
  kernel's stamps with it, stepped in the test process).
"""

from __future__ import annotations

import ast
import socket
import struct
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ehs_runtime.version import EHS_PACKAGES
from ehs_workbench.latency import LatencyParams
from ehs_workbench.offline import RUN_FIELDS, run_offline
from ehs_workbench.scenario import load_scenario
from ehs_workbench.setup_loop import build_loop

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = EHS_PACKAGES
HOUR_NS = 3600 * 1_000_000_000

#: (module, what) -> why it is not on the loop. Anything else found fails the test.
WALL_CLOCK_USES = {
    ('ehs_runtime/diagnostics.py', 'SYSTEM_TIME'): (
        "the /diagnostics header stamp, read by people and rqt; the loop's diagnostics "
        'timers are steady'
    ),
    ('ehs_plant/emulator/board.py', 'time.time_ns'): (
        'ArrivalClock: the offset from kernel datagram stamps (CLOCK_REALTIME) to the '
        'monotonic clock (see the xfail test below)'
    ),
    ('ehs_workbench/bag/format.py', 'datetime.now'): 'the bag folder name',
    ('ehs_workbench/report.py', 'datetime.now'): "the report's 'created' field",
    ('ehs_workbench/campaign/store.py', 'time.gmtime'): "a campaign's 'created_utc' field",
    ('ehs_bringup/launcher.py', 'time.time'): 'launched_at, a flag that a bag is expected',
    ('ehs_bringup/recorder_node.py', 'time.time_ns'): (
        "the bag's log time with log_time:=receive (not the default 'stamp'), as rosbag2 does"
    ),
}

_WALL_CALLS = {
    ('time', 'time'),
    ('time', 'time_ns'),
    ('time', 'localtime'),
    ('time', 'gmtime'),
    ('time', 'ctime'),
    ('datetime', 'now'),
    ('datetime', 'utcnow'),
    ('datetime', 'today'),
    ('date', 'today'),
}


def _wall_clock_uses(path: Path) -> list[tuple[int, str]]:
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
        what = None
        if isinstance(node, ast.Attribute):
            base = node.value
            name = base.attr if isinstance(base, ast.Attribute) else getattr(base, 'id', None)
            if (name, node.attr) in _WALL_CALLS:
                what = f'{name}.{node.attr}'
            elif node.attr in ('SYSTEM_TIME', 'ROS_TIME', 'get_clock', 'create_rate'):
                what = node.attr
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            if node.func.attr == 'create_timer' and not any(
                k.arg == 'clock' for k in node.keywords
            ):
                what = "create_timer on the node's ROS clock"
        if what:
            found.append((node.lineno, what))
    return found


def test_no_loop_module_reads_the_wall_clock():
    found: dict[tuple[str, str], list[int]] = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg / pkg).rglob('*.py')):
            module = str(path.relative_to(ROOT / pkg))
            for line, what in _wall_clock_uses(path):
                found.setdefault((module, what), []).append(line)
    unexpected = {key: lines for key, lines in found.items() if key not in WALL_CLOCK_USES}
    assert unexpected == {}, f'wall-clock reads outside the list: {unexpected}'
    assert set(found) == set(WALL_CLOCK_USES), 'a listed use is gone: update the list'


def test_the_scan_finds_each_kind_of_wall_clock_read(tmp_path: Path):
    """The scan above is only as good as what it recognises."""
    source = tmp_path / 'm.py'
    source.write_text(
        'import time, datetime\n'
        'a = time.time()\n'
        'b = datetime.datetime.now()\n'
        'c = node.get_clock().now()\n'
        'd = Clock(clock_type=ClockType.ROS_TIME)\n'
        'e = node.create_timer(0.1, f)\n'
        'g = node.create_timer(0.1, f, clock=steady_clock())\n'
        'h = time.monotonic_ns()\n'
    )
    assert [what for _line, what in sorted(_wall_clock_uses(source))] == [
        'time.time',
        'datetime.now',
        'get_clock',
        'ROS_TIME',
        "create_timer on the node's ROS clock",
    ]


class _SteppedWallClock:
    """``time.time``/``time.time_ns`` that jump by ``step_ns`` once :meth:`step` is called."""

    def __init__(self, step_ns: int) -> None:
        self._time_ns = time.time_ns
        self.step_ns = step_ns
        self.offset_ns = 0
        self.reads = 0

    def step(self) -> None:
        self.offset_ns = self.step_ns

    def time_ns(self) -> int:
        self.reads += 1
        return self._time_ns() + self.offset_ns

    def time(self) -> float:
        return self.time_ns() * 1e-9


@pytest.mark.parametrize('step_ns', [HOUR_NS, -HOUR_NS], ids=['plus_1h', 'minus_1h'])
@pytest.mark.parametrize('case', ['case2', 'latency'])
def test_a_wall_clock_step_mid_run_changes_no_signal_of_the_cores(
    monkeypatch: pytest.MonkeyPatch, case: str, step_ns: int
):
    # Case 2 for 4 s (its disturbance and sine reference), with the metrics over all of it.
    scenario = replace(load_scenario('case2'), duration=4.0, windows=((0.0, 4.0),))
    if case == 'latency':  # the offline latency model too: jitter, drops, a seed
        latency = LatencyParams(fixed=1e-3, jitter=5e-4, drop=0.01, seed=3)
        scenario = replace(scenario, latency=latency)
    reference = run_offline(scenario, 'proposed')

    clock = _SteppedWallClock(step_ns)
    parts = build_loop(scenario, 'proposed')
    plant_step = parts.plant.step
    steps = {'k': 0}

    def step(u: float, dt: float) -> float:
        steps['k'] += 1
        if steps['k'] == scenario.samples // 2:
            clock.step()
        return plant_step(u, dt)

    monkeypatch.setattr(parts.plant, 'step', step)
    monkeypatch.setattr(time, 'time', clock.time)
    monkeypatch.setattr(time, 'time_ns', clock.time_ns)
    stepped = run_offline(scenario, 'proposed', parts)
    assert clock.offset_ns == step_ns, 'the clock stepped during the run'
    for name in RUN_FIELDS:
        assert np.array_equal(stepped.signals[name], reference.signals[name]), name
    assert stepped.metrics == reference.metrics
    assert stepped.counters == reference.counters


#: How far a mapped arrival may lie from the true one [ns] (two clock reads apart; a loaded
#: machine may preempt between them).
_ARRIVAL_TOLERANCE_NS = 5_000_000


def _kernel_stamp(realtime_ns: int) -> list[tuple[int, int, bytes]]:
    """The ancillary data of a datagram the kernel stamped at ``realtime_ns``."""
    sec, nsec = divmod(realtime_ns, 1_000_000_000)
    return [(socket.SOL_SOCKET, 35, struct.pack('qq', sec, nsec))]  # SO_TIMESTAMPNS


@pytest.mark.parametrize('step_ns', [-HOUR_NS, HOUR_NS], ids=['minus_1h', 'plus_1h'])
def test_emulator_arrival_times_follow_a_wall_clock_step(
    monkeypatch: pytest.MonkeyPatch, step_ns: int
):
    """Found: after a step back every arrival was clamped to the last one before it (the
    offset to the steady clock was measured once, at start)."""
    from ehs_plant.emulator.board import ArrivalClock

    wall = _SteppedWallClock(step_ns)
    monkeypatch.setattr(time, 'time_ns', wall.time_ns)  # the kernel's CLOCK_REALTIME too
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        clock = ArrivalClock(sock)
        if not clock.kernel:
            pytest.skip('no kernel datagram timestamps here')

        def arrives() -> tuple[int, list[tuple[int, int, bytes]]]:
            """A datagram arriving now: its true (steady) arrival and its kernel stamp."""
            return time.monotonic_ns(), _kernel_stamp(wall.time_ns())

        first, stamp = arrives()
        assert abs(clock.arrival_ns(stamp) - first) < _ARRIVAL_TOLERANCE_NS
        queued, queued_stamp = arrives()  # arrives before the step, read after it
        time.sleep(0.02)
        wall.step()
        assert abs(clock.arrival_ns(queued_stamp) - queued) < _ARRIVAL_TOLERANCE_NS
        late, late_stamp = arrives()  # arrives after the step, read after the next one
        for _ in range(3):
            time.sleep(0.02)
            arrived, stamp = arrives()
            if late_stamp:
                read = time.monotonic_ns()
                mapped = clock.arrival_ns(late_stamp)
                assert late - _ARRIVAL_TOLERANCE_NS < mapped <= read
                late_stamp = []
            mapped = clock.arrival_ns(stamp)
            assert abs(mapped - arrived) < _ARRIVAL_TOLERANCE_NS, (
                f'a datagram is dated {(mapped - arrived) * 1e-6:+.1f} ms from its arrival '
                f'after a {step_ns * 1e-9:+.0f} s step of the wall clock'
            )
        assert clock.steps == 1


def test_emulator_arrival_times_of_datagrams_read_late_are_their_arrivals():
    """An emulator that stalled (no step of the wall clock) dates a datagram read 2 s after
    its arrival at the arrival, not at the read (its watchdog and latency are judged there)."""
    from ehs_plant.emulator.board import ArrivalClock

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        clock = ArrivalClock(sock)
        if not clock.kernel:
            pytest.skip('no kernel datagram timestamps here')
        stall_ns = 2_000_000_000
        arrived = time.monotonic_ns() - stall_ns
        mapped = clock.arrival_ns(_kernel_stamp(time.time_ns() - stall_ns))
        assert abs(mapped - arrived) < _ARRIVAL_TOLERANCE_NS
        assert clock.steps == 0
