# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""``ehs_launch --realtime``: short wall-clock runs of case 1 and case 2 (docs/realtime.md).

The proposed controller with the paper's parameters (fixed funnel, paper planner bounds,
paper gains) against the simulated plant in real-time mode and against the emulated board,
at 1 kHz. Only outcomes are asserted, never timings: the run engages from the measured
state, ends with the valve at 0 V, and leaves a closed bag that ``ehs_analyze`` reads with
finite commands; when the machine delivered the samples in time, the whole run is in the
bag and the tracking error stayed inside the paper's funnel. A run that missed samples or
stalled beyond the limits below is a skip that names its figures and its funnel ratio: a
gap of a few periods leaves the valve unattended while the hydraulic mode rings, and on
this machine's kernel (a VM, HZ 250, no preemption) the gaps come in clusters of 3-4
periods that can tip the funnel controller over
(docs/notes/2026-realtime-notebook.md items 11 and 14).
"""

from __future__ import annotations

import itertools
import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from test_launcher import _short_scenario

from ehs_bringup.launch_run import EXIT_ACTUATOR_FAULT
from ehs_runtime import contract, wire
from ehs_workbench.analyze import run_result
from ehs_workbench.bag.reader import find_bags
from ehs_workbench.bag.run import load_run
from ehs_workbench.scenario import load_scenario

pytestmark = pytest.mark.ros

#: Beyond these (late commands, missing actuator samples, the longest stall of the actuator
#: in periods) the funnel is not asserted.
FUNNEL_LATE_LIMIT = 0.02
FUNNEL_OVERRUN_LIMIT = 0.01
FUNNEL_STALL_LIMIT = 3
#: On the board (DAC written on arrival) a command later than its period is latency, not a
#: missed period: there the 99th percentile of the sensor-to-valve latency is judged, against
#: what the offline study found the controller tolerates
#: (docs/notes/2026-realtime-notebook.md: up to 2 ms).
FUNNEL_BOARD_LATENCY_P99 = 2.0e-3


def _longest_stall(bag: Path, since: int) -> int:
    """The longest gap between two encoder samples from ``since`` on, in nanoseconds (a
    stall of the actuator: one 32 ms stall in a run that missed under 1 % of its samples
    broke the funnel of case 1; a cluster of three 3-4-period gaps within 12 ms broke case
    2's, docs/notes/2026-realtime-notebook.md item 14)."""
    stamps = []
    with Reader(bag) as reader:
        conns = [
            c for c in reader.connections if c.topic == contract.resolve(contract.TOPIC_ENCODER)
        ]
        for _conn, _t, raw in reader.messages(connections=conns):
            t = wire.read_joint_state(raw)[0]
            if t >= since:
                stamps.append(t)
    stamps.sort()
    return max((b - a for a, b in itertools.pairwise(stamps)), default=0)


def _first_samples(bag: Path, stamp: int) -> tuple[float, float]:
    """The encoder position and the first planned position at the engagement ``stamp``."""
    out = {contract.TOPIC_ENCODER: np.nan, contract.TOPIC_REFERENCE_PLANNED: np.nan}
    names = {contract.resolve(t): t for t in out}
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic in names]
        for conn, _t, raw in reader.messages(connections=conns):
            topic = names[conn.topic]
            if topic == contract.TOPIC_ENCODER:
                t, _n, position, _v, _e = wire.read_joint_state(raw)
            else:
                t, _j, position, _v, _a = wire.read_trajectory_point(raw)
            if t == stamp:
                out[topic] = position[0]
    return out[contract.TOPIC_ENCODER], out[contract.TOPIC_REFERENCE_PLANNED]


def _last_valve(bag: Path) -> tuple[float, float]:
    """The last command sent and the last voltage the actuator applied in the bag."""
    last = {contract.TOPIC_VALVE_COMMAND: np.nan, contract.TOPIC_VALVE_APPLIED: np.nan}
    names = {contract.resolve(t): t for t in last}
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic in names]
        for conn, _t, raw in reader.messages(connections=conns):
            effort = wire.read_joint_state(raw)[4]
            if effort:
                last[names[conn.topic]] = effort[0]
    return last[contract.TOPIC_VALVE_COMMAND], last[contract.TOPIC_VALVE_APPLIED]


@pytest.mark.slow
@pytest.mark.parametrize(
    ('case', 'compose', 'emulate'),
    [
        ('case1', False, False),
        ('case2', True, False),
        ('case1', True, True),
        ('case2', True, True),
    ],
    ids=[
        'case1-separate-plant',
        'case2-composed-plant',
        'case1-composed-emulated-board',
        'case2-composed-emulated-board',
    ],
)
def test_realtime_run_engages_from_rest_ends_at_0v_and_records_the_run(
    launch, tmp_path: Path, case: str, compose: bool, emulate: bool
):
    path = _short_scenario(tmp_path, case, duration=3.0)  # case 1's step at 0.25 s
    scenario = load_scenario(path)
    bag_dir = tmp_path / 'bags'
    out = tmp_path / 'run.json'
    argv = [sys.executable, '-m', 'ehs_bringup.launcher', '--realtime', '--scenario', str(path)]
    argv += ['--controller', 'proposed', '--bag-dir', str(bag_dir), '--json', str(out)]
    if compose:
        argv.append('--compose')
    if emulate:
        argv.append('--emulate')
    proc = launch(argv, f'realtime-{case}')
    code = proc.wait(timeout=240.0)
    if code == EXIT_ACTUATOR_FAULT:
        # The actuator latched a fault (on a loaded machine: its watchdog, or the board's arm
        # confirmation): the launcher stopped the run; the valve must still end at 0 V.
        fault = re.search(r'latched a fault: (.*)', proc.output)
        assert fault is not None, proc.output
        bags = find_bags([bag_dir])
        assert len(bags) == 1
        assert (bags[0] / 'metadata.yaml').is_file()
        assert _last_valve(bags[0])[1] == 0.0
        pytest.skip(f'the actuator faulted on this machine: {fault.group(1)} (0 V checked)')
    # The verdict agrees with the exit status: 6 when the run did not keep time (more than
    # --max-late of the commands late) or the proposed controller left its funnel, else 0.
    verdict = re.search(r'verdict: (kept time|did NOT keep time) \(.*\); (.*)$', proc.output, re.M)
    assert verdict is not None, proc.output
    failed = verdict.group(1) != 'kept time' or verdict.group(2) != 'the funnel held'
    assert code == (6 if failed else 0), proc.output
    assert 'engaging at actuator stamp' in proc.output
    if emulate:
        assert 'valve driver: armed' in proc.output
        assert 'valve driver: disarmed' in proc.output

    bags = find_bags([bag_dir])
    assert len(bags) == 1
    assert (bags[0] / 'metadata.yaml').is_file(), 'the recorder closed its bag'
    # Engaged from the measured state: the planner's first point is the measured position
    # at the engagement stamp; the plant was held at rest in standby.
    engaged = re.search(r'planner\].*engaged at stamp (\d+) ns from x1 = (\S+) rad', proc.output)
    assert engaged is not None, proc.output
    stamp, x1 = int(engaged.group(1)), float(engaged.group(2))
    encoder, planned = _first_samples(bags[0], stamp)
    assert encoder == pytest.approx(x1, rel=1e-5, abs=1e-9)  # x1 is logged with 6 digits
    if not emulate:  # the simulated load starts at the engagement; the emulated one at arming
        assert abs(x1) < 1e-3
    assert abs(planned - x1) < 1e-6
    # Ended at 0 V: the controller's last command and the actuator's last applied voltage.
    command, applied = _last_valve(bags[0])
    assert command == 0.0
    assert applied == 0.0

    meta = json.loads(out.read_text())['meta']
    assert meta['realtime'] is True
    assert meta['kept_time'] is (verdict.group(1) == 'kept time')
    assert meta['kept_time'] is (meta['late_fraction'] <= meta['max_late'])
    assert 0.0 < meta['loop_cpu_fraction'] < 4.0  # the loop's processes, in cores
    if compose and emulate:  # the direct loop: read -> update -> write in one thread
        assert meta['loop'] == 'direct'
        assert meta['loop_samples'] > 0
        assert 0 < meta['loop_path_p50_us'] <= meta['loop_busy_p50_us']
        assert meta['loop_path_p99_us'] <= meta['loop_path_max_us']
    # ehs_analyze reads the bag, and every command in it is finite.
    run = load_run(bags[0])
    result = run_result(run)  # what ehs_analyze computes
    assert np.all(np.isfinite(run.signals['u']))
    late, overruns = meta['late_fraction'], meta['overruns'] / scenario.samples
    p99 = meta['latency_p99_s']
    stall = _longest_stall(bags[0], stamp) / scenario.period_ns
    in_time = p99 <= FUNNEL_BOARD_LATENCY_P99 if emulate else late <= FUNNEL_LATE_LIMIT
    if not in_time or overruns > FUNNEL_OVERRUN_LIMIT or stall > FUNNEL_STALL_LIMIT:
        pytest.skip(
            f'machine too loaded for the 1 kHz loop: {late:.1%} of the commands late '
            f'(latency p99 {p99 * 1e3:.2f} ms), {overruns:.1%} of the actuator samples '
            f'missed, longest stall {stall:.0f} periods; max |e1|/rho '
            f'{result["funnel_max_ratio"]:.3g} (safety outcomes and the bag checked)'
        )
    # In time: the whole run is in the bag, and the error stayed inside the paper's funnel.
    assert meta['engaged_samples'] + meta['overruns'] == pytest.approx(scenario.samples, abs=2)
    assert run.signals['t'][-1] == pytest.approx(scenario.duration, abs=0.01)
    assert result['funnel_max_ratio'] < 1.0, (late, overruns, stall, p99)
    assert result['funnel_violations'] == 0
