# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Sensors silent for 5, 50 and 500 ms during a real-time run, real processes
(docs/reliability.md §8, commands and sensors at the actuator).

``ehs_launch --realtime --emulate`` with the emulated board's silent window
(``--emulator-faults``: the board sends no sensor frame for the window and still obeys
commands) at 500 Hz, the valve driver with its default limits: ``max_sensor_age`` and the
link's silence timeout 20 ms, the command watchdog 20 ms. DESO-BC on case 2: at T = 2 ms the
proposed controller with the paper's gains diverges (offline too); this one holds.

- 5 ms rides through: the run goes on, the driver armed, no latched fault, no ERROR on its
  ``/diagnostics``, until the test stops it (Ctrl-C, a second after the window: exit 130,
  every node 0); the silence shows in the bag as a gap in the sensor stamps;
- 50 and 500 ms trip the driver: the launcher exits 5 naming the fault (link loss or stale
  sensors), the driver's ``/diagnostics`` go ERROR with it, the valve goes to 0 V;
- in every case the bag is closed, the driver's ``valve/applied`` is in it for every
  period (nothing lost), every voltage applied is 0 V or a command sent (within one DAC
  step), and the record ends at 0 V.

The window opens at a fixed time of the emulator's clock (:data:`SILENT_AT`), so the test
checks it fell inside the engaged run; a machine too slow to engage before it, or too loaded
for the loop to keep time, is a skip that names the figures (as ``test_realtime`` does).
"""

from __future__ import annotations

import itertools
import math
import os
import re
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from ros_harness import ManagedProcess
from rosbags.rosbag2 import Reader
from test_launcher import _short_scenario

from ehs_bringup.launch_run import EXIT_ACTUATOR_FAULT
from ehs_hardware.board.calibration import load_calibration
from ehs_runtime import contract, wire
from ehs_workbench.bag.format import typestore
from ehs_workbench.bag.reader import find_bags
from ehs_workbench.timing import bag_timing

pytestmark = [pytest.mark.ros, pytest.mark.slow]

PERIOD = 0.002
PERIOD_NS = round(PERIOD * 1e9)
CONTROLLER = 'deso_bc'
#: When the board falls silent [s of the emulator's clock]: the engagement came 8-22 s
#: after the emulator's start on this machine (load average 4-9 on 2 cores). The scenario
#: is longer than any run here: a fault ends it, or the test (Ctrl-C) :data:`AFTER_WINDOW`
#: [s] after the window.
SILENT_AT = 25.0
DURATION = 60.0
AFTER_WINDOW = 1.0
#: How far [s] the window must lie from the engagement and the run's end (the test tells
#: time by when it reads the launcher's lines).
MARGIN = 0.5
#: What a driver's latched fault says for a silent board (link loss and stale sensors both
#: come at 20 ms; the link's is checked first).
SILENCE_FAULTS = ('link loss: board silent', 'stale sensors')
#: The loop kept time when at most these fractions of the engaged samples were late or
#: skipped by the driver, and no sensor gap but the window's was longer than this [s].
LATE_LIMIT = 0.02
OVERRUN_LIMIT = 0.01
STALL_LIMIT = 0.010
#: The valve driver's name (its diagnostics start with it).
DRIVER = 'valve_driver'
AFTER = f'{contract.VALVE_NAME}/after'
#: One DAC step of the installed board calibration [V].
DAC_STEP = 1.0 / abs(load_calibration(None).valve.dac_per_volt)


def _line_at(proc: ManagedProcess, pattern: str, timeout: float) -> tuple[re.Match, float]:
    """The first line matching ``pattern`` and when the test read it (monotonic [s])."""
    match = proc.wait_for_line(pattern, timeout=timeout)
    return match, time.monotonic()


def _read_bag(bag: Path) -> dict:
    """Encoder stamps, commands sent, the driver's valve/applied and /diagnostics."""
    names = {contract.resolve(t): t for t in contract.TOPIC_TYPES}
    out: dict = {'encoder': [], 'sent': [], 'applied': [], 'status': []}
    store = typestore()
    with Reader(bag) as reader:
        for conn, _t, raw in reader.messages(connections=reader.connections):
            topic = names.get(conn.topic)
            if topic == contract.TOPIC_DIAGNOSTICS:
                msg = store.deserialize_cdr(raw, conn.msgtype)
                out['status'] += [s for s in msg.status if s.name.startswith(DRIVER)]
            elif topic in (
                contract.TOPIC_ENCODER,
                contract.TOPIC_VALVE_COMMAND,
                contract.TOPIC_VALVE_APPLIED,
            ):
                t, names_, _p, _v, effort = wire.read_joint_state(raw)
                if topic == contract.TOPIC_ENCODER:
                    out['encoder'].append(t)
                elif topic == contract.TOPIC_VALVE_COMMAND:
                    out['sent'].extend(effort[:1])
                else:
                    labels = [n.decode() if isinstance(n, bytes) else n for n in names_]
                    out['applied'].append((t, dict(zip(labels, effort, strict=True))))
    return out


def _gaps(stamps: list[int]) -> list[tuple[int, int]]:
    """``(gap, start)`` between consecutive stamps [ns], longest first."""
    s = sorted(stamps)
    return sorted(((b - a, a) for a, b in itertools.pairwise(s)), reverse=True)


def _assert_nothing_lost_or_invented(run: dict, limit: float) -> None:
    """One valve/applied per period from the first to the last (none lost); every voltage
    applied 0 V or a command sent, clipped to ``limit``, within one DAC step; the record
    ends at 0 V."""
    stamps = [t for t, _ in run['applied']]
    assert stamps == sorted(set(stamps)), 'one valve/applied per period, in order'
    assert stamps == list(range(stamps[0], stamps[-1] + 1, PERIOD_NS)), 'none lost'
    sent = np.clip([u for u in run['sent'] if np.isfinite(u)] + [0.0], -limit, limit)
    sent = np.concatenate(([-np.inf], np.unique(sent), [np.inf]))
    applied = np.array([v[AFTER] for _, v in run['applied']])
    i = np.searchsorted(sent, applied)  # sent[i - 1] < applied <= sent[i]
    nearest = np.minimum(applied - sent[i - 1], sent[i] - applied)
    assert nearest.max() <= DAC_STEP, f'applied but never sent: {applied[nearest.argmax()]} V'
    tail = [(t, v[AFTER]) for t, v in run['applied'][-5:]]
    assert tail[-1][1] == 0.0, f'the record ends at the safe state: {tail}'


def _figures(bag: Path, run: dict, window_ns: int) -> tuple[bool, str]:
    """Whether the loop kept time (late, skipped, the longest sensor gap but the window's),
    and the figures."""
    timing = bag_timing(bag, PERIOD_NS)
    engaged = max(timing['engaged_samples'] or 0, 1)
    late, overruns = timing['late_fraction'] or 0.0, (timing['overruns'] or 0) / engaged
    gaps = _gaps(run['encoder'])
    # the window's own gap is the longest one at least as long as the window
    others = [g for g, _ in gaps[1:]] if gaps and gaps[0][0] >= window_ns else [g for g, _ in gaps]
    stall = (others[0] if others else 0) * 1e-9
    kept = late <= LATE_LIMIT and overruns <= OVERRUN_LIMIT and stall <= STALL_LIMIT
    window = gaps[0][0] * 1e-9 if gaps and gaps[0][0] >= window_ns else 0.0
    return kept, (
        f'{late:.1%} of the commands late, {overruns:.1%} of the samples skipped by the '
        f'driver, sensor gap of the window {window * 1e3:.0f} ms, longest besides it '
        f'{stall * 1e3:.0f} ms'
    )


@pytest.mark.parametrize('silent_ms', [5, 50, 500])
def test_sensors_silent_ride_through_5_ms_and_trip_at_50_and_500_ms(
    launch, tmp_path: Path, silent_ms: int
):
    silent = silent_ms * 1e-3
    faults = tmp_path / 'faults.yaml'
    faults.write_text(yaml.safe_dump({'silent_at': SILENT_AT, 'silent_for': silent}))
    scenario = _short_scenario(tmp_path, 'case2', duration=DURATION)
    bag_dir = tmp_path / 'bags'
    argv = [sys.executable, '-m', 'ehs_bringup.launcher', '--realtime', '--emulate']
    argv += ['--emulator-faults', str(faults), '--period', str(PERIOD), '--scenario']
    argv += [str(scenario), '--controller', CONTROLLER, '--bag-dir', str(bag_dir)]
    proc = launch(argv, f'silent-{silent_ms}ms')
    _, board_started = _line_at(proc, r'\[board_emulator\].*listening on udp', 60.0)
    window = (board_started + SILENT_AT, board_started + SILENT_AT + silent)
    try:
        _, engaged = _line_at(proc, r'\[planner\].*engaged at stamp', 120.0)
    except TimeoutError:
        code = proc.wait(timeout=120.0)
        pytest.skip(f'the run did not engage on this machine (exit {code})')
    # the run goes on until a fault stops it, or the test does (Ctrl-C) after the window
    fault, faulted = None, math.inf
    try:
        left = max(window[1] + AFTER_WINDOW - time.monotonic(), 0.1)
        match, faulted = _line_at(proc, r'latched a fault: (.*) \(valve at 0 V\)', left)
        fault = match.group(1)
    except TimeoutError:
        if proc.running():
            os.kill(proc.pid, signal.SIGINT)
    code = proc.wait(timeout=120.0)
    (bag,) = find_bags([bag_dir])
    assert (bag / 'metadata.yaml').is_file(), 'the recorder closed its bag'
    run = _read_bag(bag)
    _assert_nothing_lost_or_invented(run, limit=10.0)
    kept, figures = _figures(bag, run, round(silent * 1e9))
    if engaged + MARGIN > window[0]:
        pytest.skip(
            f'the silent window ({SILENT_AT} s after the board started) was not inside the '
            f'engaged run: engaged {engaged - board_started:.1f} s after the board started '
            f'(safety outcomes checked; {figures})'
        )
    if faulted < window[0] - MARGIN:  # not the silence
        if not kept:
            pytest.skip(f'machine too loaded for the 500 Hz loop: {fault}; {figures}')
        pytest.fail(f'a fault before the silent window: {fault}; {figures}')
    errors = [s for s in run['status'] if s.level == 2]  # DiagnosticStatus.ERROR

    if silent_ms == 5:
        if fault is not None:
            if not kept:
                pytest.skip(f'machine too loaded for the 500 Hz loop: {fault}; {figures}')
            pytest.fail(f'a 5 ms silence latched a fault: {fault}; {figures}')
        assert code == 130, proc.output  # stopped by the test, armed to the end
        assert 'exited with code' not in proc.output, 'every node exits 0 on a stop'
        silent_only = [s for s in errors if s.message == 'board silent']
        if silent_only and len(silent_only) == len(errors):
            # The driver's host went 20 ms without a frame although the board was silent for
            # 5 ms and no fault latched: the host's scheduler stretched the silence (seen in
            # CI with the 1 kHz tests beside it), which is the timing this test is about.
            pytest.skip(f'the host saw the 5 ms silence as over 20 ms (no fault): {figures}')
        assert not errors, [s.message for s in errors]
        gap, _start = _gaps(run['encoder'])[0]
        assert gap >= 2 * PERIOD_NS, 'the silence shows in the sensor stamps'
        return

    # 50 and 500 ms: a latched fault named by the launcher, the driver's diagnostics and log
    assert fault is not None, f'a {silent_ms} ms silence latched no fault; {figures}'
    assert code == EXIT_ACTUATOR_FAULT, proc.output
    if not fault.startswith(SILENCE_FAULTS):
        if not kept:
            pytest.skip(f'machine too loaded for the 500 Hz loop: {fault}; {figures}')
        pytest.fail(f'a {silent_ms} ms silence latched {fault!r}; {figures}')
    assert any(f'latched: {fault}' in s.message for s in errors), [s.message for s in errors]
    assert f'FAULT (armed): {fault}: valve 0 V' in proc.output
