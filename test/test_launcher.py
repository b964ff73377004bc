# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""``ehs_launch`` as a user runs it: real processes over Fast DDS, in a private domain.

- lockstep exactness: for a shortened case 1 (the step moved to 0.25 s) and case 2, with each
  controller, the trajectory recorded from the node graph equals the single-process offline
  run of the same cores at every sample (to 1e-9 rad; same order of operations, so it is
  in fact exact);
- a node that dies stops the rest, and the launcher exits non-zero naming it;
- Ctrl-C stops every node cleanly (exit 0 each), the bag is closed, the launcher says so;
  Ctrl-C after the scenario completed, while the launcher stops the nodes, exits 130 too;
- a run that diverges (case 2 at T = 2 ms, the proposed controller) says when it diverged and
  exits 6, whether it completes or its graph stalls after the divergence.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from ros_harness import child_processes

from ehs_workbench.bag.reader import find_bags
from ehs_workbench.bag.run import load_run
from ehs_workbench.offline import run_offline
from ehs_workbench.scenario import load_scenario, scenarios_dir, write_shortened

pytestmark = pytest.mark.ros

CONTROLLERS = ('proposed', 'deso_bc', 'seso_bc')


def _short_scenario(tmp_path: Path, case: str, duration: float = 0.6) -> Path:
    """case1/case2 shortened to ``duration``; case 1's step moved inside it."""
    return write_shortened(case, duration, tmp_path)


def _launcher(*args: str) -> list[str]:
    return [sys.executable, '-m', 'ehs_bringup.launcher', *args]


@pytest.mark.slow
@pytest.mark.parametrize('case', ['case1', 'case2'])
def test_node_graph_equals_offline_run_at_every_sample(launch, tmp_path: Path, case: str):
    path = _short_scenario(tmp_path, case)
    scenario = load_scenario(path)
    bag_dir = tmp_path / 'bags'
    for controller in CONTROLLERS:
        out = tmp_path / f'{controller}.json'
        proc = launch(
            _launcher(
                '--scenario',
                str(path),
                '--controller',
                controller,
                '--bag-dir',
                str(bag_dir),
                '--json',
                str(out),
            ),
            f'launch-{controller}',
        )
        assert proc.wait(timeout=180.0) == 0, proc.output
        doc = json.loads(out.read_text())
        graph = doc[scenario.name][controller]
        assert doc['meta']['steps_per_s'] > 0
        assert doc['meta']['wall_s'] > 0

        offline = run_offline(scenario, controller)
        bags = [b for b in find_bags([bag_dir]) if f'_{controller}_' in b.name]
        assert len(bags) == 1, bags
        run = load_run(bags[0])
        assert run.samples_missing == 0
        assert run.signals['x1'].shape == offline.signals['x1'].shape
        # Every sample, not a summary: position, command and the planner's output.
        for name in ('x1', 'u', 'x1d', 'x2_hat', 'd2_hat'):
            diff = np.max(np.abs(run.signals[name] - offline.signals[name]))
            assert diff <= 1e-9, f'{controller} {name}: max |graph - offline| = {diff}'
        for key in ('Me', 'mu', 'sigma', 'peak_u'):
            assert graph[key] == pytest.approx(offline.metrics[key], rel=1e-12, abs=1e-15)


def test_dead_node_stops_the_rest_and_is_named(launch, tmp_path: Path):
    path = _short_scenario(tmp_path, 'case2', duration=60.0)
    proc = launch(
        _launcher('--scenario', str(path), '--controller', 'deso_bc', '--no-record'),
        'launch',
    )
    proc.wait_for_line(r'graph connected', timeout=60.0)
    proc.wait_for_line(r't = .*steps/s', timeout=30.0)
    children = child_processes(proc.pid)
    estimator = [pid for pid, cmd in children.items() if 'estimator_node' in cmd]
    assert len(estimator) == 1, children
    os.kill(estimator[0], signal.SIGKILL)
    code = proc.wait(timeout=60.0)
    assert code != 0, proc.output
    assert "'estimator'" in proc.output
    assert 'died' in proc.output
    deadline = time.monotonic() + 10.0
    while child_processes(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    for pid in children:
        assert not Path(f'/proc/{pid}').exists() or pid == estimator[0], f'{pid} still runs'


def test_ctrl_c_stops_every_node_cleanly_and_closes_the_bag(launch, tmp_path: Path):
    path = _short_scenario(tmp_path, 'case2', duration=60.0)
    bag_dir = tmp_path / 'bags'
    proc = launch(
        _launcher('--scenario', str(path), '--controller', 'proposed', '--bag-dir', str(bag_dir)),
        'launch',
    )
    # Past t = 0.1 s: on a loaded machine the first progress line may still be at t = 0.
    proc.wait_for_line(r't = +(?:0\.[1-9]\d*|[1-9]\d*\.\d+) /', timeout=120.0)
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does to the foreground group
    code = proc.wait(timeout=60.0)
    assert code == 130, proc.output
    assert 'stop requested' in proc.output
    assert 'exited with code' not in proc.output, 'every node exits 0 on Ctrl-C'
    bags = find_bags([bag_dir])
    assert len(bags) == 1
    assert (bags[0] / 'metadata.yaml').is_file(), 'the recorder closed its bag'
    run = load_run(bags[0])
    assert run.signals['x1'].size > 100


def test_ctrl_c_after_the_scenario_completed_exits_130(launch, tmp_path: Path):
    """The defect: a SIGINT that came after the plant had finished (while the launcher
    drained the tail and stopped the nodes) was recorded and never read: exit 0.

    Held deterministically: the recorder is stopped (SIGSTOP) once time starts, so the
    launcher, which stops the recorder last and waits for it, cannot exit before the test
    lets the recorder go on (SIGCONT), which it does only after its Ctrl-C.
    """
    path = _short_scenario(tmp_path, 'case2', duration=0.3)
    bag_dir = tmp_path / 'bags'
    proc = launch(
        _launcher('--scenario', str(path), '--controller', 'deso_bc', '--bag-dir', str(bag_dir)),
        'launch',
    )
    proc.wait_for_line(r'graph connected: starting time', timeout=120.0)
    recorder = [pid for pid, cmd in child_processes(proc.pid).items() if 'recorder_node' in cmd]
    assert len(recorder) == 1, child_processes(proc.pid)
    os.kill(recorder[0], signal.SIGSTOP)
    try:
        proc.wait_for_line(r'scenario complete', timeout=120.0)
        os.killpg(proc.pid, signal.SIGINT)  # the terminal's Ctrl-C
    finally:
        os.kill(recorder[0], signal.SIGCONT)
    code = proc.wait(timeout=60.0)
    assert code == 130, proc.output
    assert 'stop requested after the scenario completed: no report' in proc.output
    assert 'exited with code' not in proc.output, 'every node exits 0'
    assert '== case2_short' not in proc.output, 'no table after a stop request'
    bags = find_bags([bag_dir])
    assert len(bags) == 1
    assert (bags[0] / 'metadata.yaml').is_file(), 'the recorder closed its bag'


#: Case 2 at T = 2 ms: the proposed controller diverges at 0.678 s, and from 0.83 s on the
#: estimate overflows: the estimator does not publish it and the lockstep graph stalls. Cut to
#: 0.75 s the run completes; to 1.2 s it stalls, and the launcher ends it after the stall time.
COMPLETES, STALLS = 0.75, 1.2
#: ``--stall-timeout`` of the stalling runs [s] (the default is 10 s): long enough that a
#: loaded machine does not pause a healthy graph that long before the divergence.
STALL_TIMEOUT = 8.0


def _case2_at_2ms(folder: Path, duration: float) -> Path:
    """The installed case 2 at ``period: 2.0e-3``, cut to ``duration``."""
    doc = yaml.safe_load((scenarios_dir() / 'case2.yaml').read_text(encoding='utf-8'))
    doc['scenario'].update(name='case2_2ms', period=2.0e-3, duration=duration)
    doc['scenario']['metrics'] = {'windows': [[0.2, duration]]}
    path = folder / 'case2_2ms.yaml'
    path.write_text(yaml.safe_dump(doc), encoding='utf-8')
    return path


@pytest.mark.parametrize('record', [True, False], ids=['from the bag', 'no-record'])
@pytest.mark.parametrize('duration', [COMPLETES, STALLS], ids=['completes', 'stalls'])
def test_a_diverged_lockstep_run_says_when_and_exits_6(
    launch, tmp_path: Path, record: bool, duration: float
):
    """From the bag (the recorder) or, with ``--no-record``, from the launcher's monitor;
    whether the run completes or its graph stalls after the divergence."""
    path = _case2_at_2ms(tmp_path, duration)
    offline = run_offline(load_scenario(path), 'proposed')
    assert offline.outcome is not None
    at = offline.outcome.diverged_at  # the offline verdict on the same cores
    assert at is not None
    assert at < COMPLETES
    out = tmp_path / 'run.json'
    proc = launch(
        _launcher(
            *('--scenario', str(path), '--controller', 'proposed'),
            *('--bag-dir', str(tmp_path / 'bags'), '--json', str(out)),
            *('--stall-timeout', str(STALL_TIMEOUT)),
            *(() if record else ('--no-record',)),
        ),
        'launch',
    )
    code = proc.wait(timeout=180.0)
    assert code == 6, proc.output
    if duration == COMPLETES:
        assert 'scenario complete' in proc.output
        assert 'stalled' not in proc.output
    else:
        assert 'scenario complete' not in proc.output
        stalled = f'no new sample for {STALL_TIMEOUT:.1f} s (--stall-timeout)'
        assert stalled in proc.output, proc.output[-4000:]  # how it ended instead
        assert 'non-finite estimate' in proc.output, 'the estimator says why'
    assert 'exited with code' not in proc.output, 'every node exits 0'
    assert f'Proposed   diverged at t = {at:.3f} s' in proc.output
    assert f'the run diverged at t = {at:.3f} s: exit code 6' in proc.output
    result = json.loads(out.read_text())['case2_2ms']['proposed']
    assert result['outcome'] == 'diverged'
    assert result['diverged_at'] == pytest.approx(at, abs=1e-9)
    assert result['Me'] is None


def test_bad_scenario_is_rejected_before_any_node_starts(launch, tmp_path: Path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('scenario: {name: bad, duration: -1.0, reference: {type: constant}}\n')
    proc = launch(_launcher('--scenario', str(bad), '--no-record'), 'launch')
    assert proc.wait(timeout=30.0) == 2
    assert 'duration' in proc.output
    assert 'graph' not in proc.output
