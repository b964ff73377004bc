# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Nodes killed and signals, with real processes over DDS (docs/reliability.md §2, §3).

- a node killed (SIGKILL) mid-run, in the separate form (controller, planner, plant,
  recorder) and the composed container: the launcher names it, stops the rest and exits
  non-zero; no child is left; the bag is closed (``metadata.yaml``) when the recorder
  lived, and the valve commands the plant applied are all commands the controller sent
  (nothing invented after the kill); a killed recorder's bag is salvaged by
  ``ehs_bag_recover``;
- SIGTERM to the launcher while running: exit 143, every node exits 0, the bag is closed;
- Ctrl-C during start-up: exit 130, ``stop requested before the start``, no child left;
- two Ctrl-C in a row while running: the stop goes on, exit 130, the bag is closed.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from ros_harness import ManagedProcess, child_processes

from ehs_workbench.bag.reader import find_bags
from ehs_workbench.bag.run import load_run
from ehs_workbench.scenario import scenario_path

pytestmark = pytest.mark.ros

#: A progress line of the launcher at sim time t >= 0.1 s.
_PAST_100_MS = r't = +(?:0\.[1-9]\d*|[1-9]\d*\.\d+) /'


def _long_case2(tmp_path: Path) -> Path:
    data = yaml.safe_load(scenario_path('case2').read_text())
    data['scenario'].update(name='long', duration=60.0, metrics={'windows': [[0.0, 60.0]]})
    path = tmp_path / 'long.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


def _start(launch, tmp_path: Path, *extra: str) -> tuple[ManagedProcess, Path]:
    bag_dir = tmp_path / 'bags'
    cmd = [sys.executable, '-m', 'ehs_bringup.launcher', '--scenario', str(_long_case2(tmp_path))]
    proc = launch([*cmd, '--controller', 'proposed', '--bag-dir', str(bag_dir), *extra], 'launch')
    return proc, bag_dir


def _running(launch, tmp_path: Path, *extra: str) -> tuple[ManagedProcess, Path]:
    """A launcher whose run is past t = 0.1 s (100 samples: a loaded machine starts slowly)."""
    proc, bag_dir = _start(launch, tmp_path, *extra)
    proc.wait_for_line(_PAST_100_MS, timeout=120.0)
    return proc, bag_dir


def _closed_and_complete(bag_dir: Path) -> None:
    """The one bag in ``bag_dir`` is closed and loses nothing (see below)."""
    (bag,) = find_bags([bag_dir])
    assert (bag / 'metadata.yaml').is_file(), 'the recorder closed its bag'
    _applied_are_sent_commands(bag)


def _recover(bag: Path) -> None:
    """``ehs_bag_recover BAG`` exits 0 (it writes ``<bag>_recovered`` beside it)."""
    done = subprocess.run(
        [sys.executable, '-m', 'ehs_workbench.bag.recover', str(bag)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr


def _closed_or_recovered(bag_dir: Path, recorder_killed: bool) -> Path:
    """The run's one bag: closed by its recorder, or, when the recorder was killed, left
    open (no ``metadata.yaml``) and salvaged by ``ehs_bag_recover``; returns the readable bag."""
    (bag,) = find_bags([bag_dir])
    if not recorder_killed:
        assert (bag / 'metadata.yaml').is_file(), 'the recorder closed its bag'
        return bag
    assert not (bag / 'metadata.yaml').exists()
    _recover(bag)
    return next(p for p in find_bags([bag_dir]) if (p / 'metadata.yaml').is_file())


def _assert_no_child_left(proc: ManagedProcess, children: dict[int, str]) -> None:
    deadline = time.monotonic() + 10.0
    while any(Path(f'/proc/{pid}').exists() for pid in children) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = [cmd for pid, cmd in children.items() if Path(f'/proc/{pid}/cmdline').exists()]
    assert left == [], f'still running: {left}'


def _applied_are_sent_commands(bag: Path) -> None:
    """Every valve command the plant applied is one the controller sent (none invented)."""
    run = load_run(bag)
    u, applied = run.signals['u'], run.signals['u_applied']  # the reader aligns them by sample
    t = run.signals['t']
    assert t.size > 10
    assert np.allclose(np.diff(t), 1.0e-3, rtol=0.0, atol=1e-9), 'no sample lost in between'
    k = np.isfinite(applied)
    assert k.sum() >= t.size - 1
    assert np.array_equal(applied[k], u[k]), 'the plant applied only what the controller sent'


KILLED = {  # launcher child name -> a word of its command line
    'controller': 'controller_node',
    'planner': 'planner_node',
    'plant': 'plant_node',
    'recorder': 'recorder_node',
}


@pytest.mark.slow
@pytest.mark.parametrize('name', sorted(KILLED))
def test_killed_node_is_named_and_the_rest_stop(launch, tmp_path: Path, name: str):
    proc, bag_dir = _running(launch, tmp_path)
    children = child_processes(proc.pid)
    victim = [pid for pid, cmd in children.items() if KILLED[name] in cmd]
    assert len(victim) == 1, children
    if name == 'recorder':
        time.sleep(1.5)  # > its flush_period (1 s): a part of the bag is in the file
    os.kill(victim[0], signal.SIGKILL)
    assert proc.wait(timeout=60.0) != 0, proc.output
    assert f"node '{name}' died" in proc.output
    _assert_no_child_left(proc, children)
    _applied_are_sent_commands(_closed_or_recovered(bag_dir, recorder_killed=name == 'recorder'))


@pytest.mark.slow
def test_killed_container_is_named_and_the_bag_closed(launch, tmp_path: Path):
    proc, bag_dir = _running(launch, tmp_path, '--compose')
    children = child_processes(proc.pid)
    (loop,) = [pid for pid, cmd in children.items() if 'ehs_bringup.container' in cmd]
    os.kill(loop, signal.SIGKILL)
    assert proc.wait(timeout=60.0) != 0, proc.output
    assert "node 'loop' died" in proc.output
    _assert_no_child_left(proc, children)
    _closed_and_complete(bag_dir)


def test_sigterm_while_running_stops_every_node_cleanly(launch, tmp_path: Path):
    proc, bag_dir = _running(launch, tmp_path)
    os.kill(proc.pid, signal.SIGTERM)
    assert proc.wait(timeout=60.0) == 143, proc.output
    assert 'exited with code' not in proc.output, 'every node exits 0 on a stop'
    _closed_and_complete(bag_dir)


def test_ctrl_c_during_start_up_stops_before_the_start(launch, tmp_path: Path):
    proc, _bag_dir = _start(launch, tmp_path)
    proc.wait_for_line(r'waiting for the graph to connect', timeout=60.0)
    children = child_processes(proc.pid)
    os.killpg(proc.pid, signal.SIGINT)
    assert proc.wait(timeout=60.0) == 130, proc.output
    assert 'stop requested before the start' in proc.output
    _assert_no_child_left(proc, children)


def test_a_second_ctrl_c_does_not_break_the_stop(launch, tmp_path: Path):
    proc, bag_dir = _running(launch, tmp_path)
    os.killpg(proc.pid, signal.SIGINT)
    time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGINT)
    assert proc.wait(timeout=60.0) == 130, proc.output
    _closed_and_complete(bag_dir)


_LIMITED = (
    'import os, resource, sys; limit = int(sys.argv.pop(1)); '
    'resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit)); '
    'os.execv(sys.executable, [sys.executable, "-m", "ehs_bringup.recorder_node", *sys.argv[1:]])'
)


def test_disk_full_while_recording_is_one_line_and_the_bag_recoverable(
    launch, make_node, tmp_path: Path
):
    """A file-size limit (RLIMIT_FSIZE) stands in for a full disk: the write fails mid-run."""
    from rosbags.rosbag2 import Reader
    from sensor_msgs.msg import JointState

    from ehs_runtime import contract
    from ehs_workbench.bag.format import typestore

    limit = 400_000
    recorder = launch(
        [
            *(sys.executable, '-c', _LIMITED, str(limit), '--ros-args', '-r', '__ns:=/ehs'),
            *('-p', f'bag_dir:={tmp_path}', '-p', 'bag_name:=full', '-p', 'chunk_size:=65536'),
            *('-p', 'flush_period:=0.05'),
        ],
        'recorder',
    )
    recorder.wait_for_line(r'recording \d+ topics to', timeout=30.0)
    node = make_node('disk_full_source')
    pub = node.create_publisher(JointState, contract.TOPIC_ENCODER, contract.LOOP_QOS)
    deadline = time.monotonic() + 20.0
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    rng = np.random.default_rng(7)
    sent = []
    while recorder.running and len(sent) < 400:  # 40 kB of noise each: no compression helps
        msg = JointState(name=[contract.JOINT_NAME], position=rng.standard_normal(5000).tolist())
        contract.set_stamp(msg.header, (len(sent) + 1) * 1_000_000)
        pub.publish(msg)
        sent.append(msg.position)
        time.sleep(0.01)
    assert recorder.wait(timeout=20.0) == 1, recorder.output
    assert 'Traceback' not in recorder.output
    errors = [line for line in recorder.output.splitlines() if line.startswith('recorder:')]
    assert len(errors) == 1, recorder.output
    assert f'cannot write the bag {tmp_path / "full"}: File too large' in errors[0]
    assert 'ehs_bag_recover' in errors[0]
    bag = tmp_path / 'full'
    assert (bag / 'full_0.mcap').stat().st_size <= limit
    _recover(bag)
    store = typestore()
    with Reader(tmp_path / 'full_recovered') as reader:
        conns = [c for c in reader.connections if c.topic == contract.resolve('encoder')]
        got = [
            store.deserialize_cdr(raw, c.msgtype).position
            for c, _t, raw in reader.messages(connections=conns)
        ]
    assert len(got) > 0, 'what was flushed before the failure is back'
    for i, position in enumerate(got):  # a prefix of what was sent, in order, intact
        assert np.array_equal(position, sent[i]), f'message {i}'


def test_an_unwritable_bag_folder_is_refused_with_one_line(launch, tmp_path: Path):
    (tmp_path / 'a_file').write_text('not a folder')
    recorder = launch(
        [
            *(sys.executable, '-m', 'ehs_bringup.recorder_node', '--ros-args'),
            *('-p', f'bag_dir:={tmp_path / "a_file" / "bags"}'),
        ],
        'recorder',
    )
    assert recorder.wait(timeout=30.0) == 2, recorder.output
    lines = [line for line in recorder.output.splitlines() if line.strip()]
    assert len(lines) == 1, recorder.output
    assert lines[0].startswith("recorder: parameter 'bag_dir': cannot create the bag")
