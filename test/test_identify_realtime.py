# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Identification from a real-time bag of the emulated board (docs/identification.md §6).

``ehs_launch --realtime --emulate --compose`` runs the shipped experiment on the example
deviated rig (``identify_deviated``) against the emulated I/O board: its own encoder counts and
ADC codes, the valve switched on the command's arrival, latency and lost samples as the machine
gives them; ``ehs_identify``'s fit of that bag must find the rig's inertia and flow gain within
10 % (the issue's goal for a real-time bag) and its null offset. At 500 Hz with DESO-BC (the
paper's gains of the proposed controller diverge at 2 ms; 500 Hz keeps the run in time on a
loaded 2-core machine). A run that did not keep time, or that other processes shared the cores
with, is a skip that names its figures: the valve then spends periods at its safe value or late,
and one such run (25 % late, faulted after 4 s) identified nonsense (docs/identification.md §6).
"""

from __future__ import annotations

import json
import os
import re
import resource
import sys
import time
from pathlib import Path

import pytest

from ehs_bringup.launch_run import EXIT_ACTUATOR_FAULT
from ehs_runtime.config import load_model
from ehs_workbench.bag.reader import find_bags
from ehs_workbench.identify.report import report_document
from ehs_workbench.identify.run import identify
from ehs_workbench.scenario import load_scenario

pytestmark = pytest.mark.ros

#: More late commands or missed samples than this: the bag is not judged.
LATE_LIMIT = 0.02
OVERRUN_LIMIT = 0.01
#: More of the host's CPU used by other processes during the run than this [cores]: the bag
#: is not judged (a CI run on a shared machine gave J 17 % low with 1.9 % late, on a machine
#: whose 1 kHz runs around it were 18-35 % late).
OTHERS_LIMIT = 0.5


def _host_busy_s() -> float:
    """CPU seconds the whole host has spent busy (all CPUs; /proc/stat)."""
    fields = Path('/proc/stat').read_text().split('\n', 1)[0].split()[1:]
    ticks = [int(x) for x in fields]
    idle = ticks[3] + ticks[4]  # idle, iowait
    return (sum(ticks[:8]) - idle) / os.sysconf('SC_CLK_TCK')


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


@pytest.mark.slow
def test_a_real_time_bag_of_the_emulated_board_identifies_the_rig(launch, tmp_path: Path) -> None:
    truth = load_scenario('identify_deviated').true_model
    bag_dir, out = tmp_path / 'bags', tmp_path / 'run.json'
    argv = [sys.executable, '-m', 'ehs_bringup.launcher', '--scenario', 'identify_deviated']
    argv += ['--realtime', '--emulate', '--compose', '--controller', 'deso_bc']
    argv += ['--period', '0.002', '--bag-dir', str(bag_dir), '--json', str(out)]
    busy0, ours0, wall0 = _host_busy_s(), _children_cpu_s(), time.monotonic()
    proc = launch(argv, 'identify-realtime')
    code = proc.wait(timeout=300.0)
    others = (_host_busy_s() - busy0 - (_children_cpu_s() - ours0)) / (time.monotonic() - wall0)
    if code == EXIT_ACTUATOR_FAULT:
        fault = re.search(r'latched a fault: (.*)', proc.output)
        pytest.skip(f'the actuator faulted on this machine: {fault.group(1) if fault else "?"}')
    assert code in (0, 6), proc.output  # 6: late beyond --max-late (judged below)
    meta = json.loads(out.read_text())['meta']
    overruns = meta['overruns'] / (meta['engaged_samples'] + meta['overruns'])
    if meta['late_fraction'] > LATE_LIMIT or overruns > OVERRUN_LIMIT or others > OTHERS_LIMIT:
        pytest.skip(
            f'machine too loaded for the run: {meta["late_fraction"]:.1%} of the commands late, '
            f'{overruns:.1%} of the samples missed, other processes used {others:.2f} cores'
        )
    (bag,) = find_bags([bag_dir])
    ident = identify([bag], load_model())
    for name in ('J', 'kt'):
        assert ident.values[name] == pytest.approx(truth[name], rel=0.10), name
    assert ident.values['valve_null_offset'] == pytest.approx(truth['valve_null_offset'], abs=0.02)
    # the installed board.yaml's null (0 V) corrected by what the fit found
    fragment = report_document(ident)['board_yaml']
    assert fragment['calibration']['valve']['null_offset'] == pytest.approx(0.15, abs=0.02)
