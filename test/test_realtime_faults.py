# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Nodes killed and signals during a real-time run, real processes (docs/reliability.md §2, §3).

``ehs_launch --realtime`` against the simulated plant at 1 kHz, separate and composed, a
case 2 cut by the fault about 1 s in. Only outcomes are asserted, never timings (the loop
misses samples on a loaded 2-core machine):

- a node killed (SIGKILL) mid-run: the launcher names it, stops the rest, exits non-zero,
  leaves no child; the bag is closed, or ``ehs_bag_recover`` salvages it when the recorder
  was killed;
- SIGINT / SIGTERM to the launcher mid-run: exit 130 / 143, every node exits 0, the bag is
  closed; a second SIGINT while the launcher stops its nodes changes nothing of that;
- in every case every voltage the actuator applied is 0 V or a command the controller sent,
  and when the actuator was stopped (not killed) and the recorder lived, the record ends at
  0 V;
- the actuator stopped (SIGINT) while it drives the valve publishes 0 V last, for the
  period after its last sample.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from actuator_harness import (
    DAC_STEP,
    T_NS,
    Controller,
    board_yaml,
    start_driver,
    start_emulator,
    start_plant,
)
from ros_harness import ManagedProcess, child_processes
from rosbags.rosbag2 import Reader
from test_faults import _assert_no_child_left, _closed_or_recovered
from test_launcher import _short_scenario

from ehs_bringup.launch_run import EXIT_ACTUATOR_FAULT, EXIT_NODE_FAILED, EXIT_NOT_CONNECTED
from ehs_runtime import contract, wire
from ehs_workbench.bag.reader import find_bags

pytestmark = [pytest.mark.ros, pytest.mark.slow]

#: The valve input after the switch of a period, in a detailed ``valve/applied``.
AFTER = f'{contract.VALVE_NAME}/after'

#: The scenario's 1 kHz: the paper's gains are for it (at 500 Hz the proposed controller
#: diverges, offline too).
PERIOD = 0.001
#: Longer than any run here lasts: each is cut by its fault ~1 s into the scenario.
DURATION = 10.0
#: The launcher's progress line (once a second of wall time after the engagement).
_PROGRESS = r't = +\d+\.\d+ / 10\.000 s'

#: (form, launcher child name) -> a word of the victim's command line.
KILLED = {
    ('separate', 'estimator'): 'estimator_node',
    ('separate', 'controller'): 'controller_node',
    ('separate', 'recorder'): 'recorder_node',
    ('separate', 'plant'): 'plant_node',
    ('composed', 'control'): 'ehs_bringup.container',
    ('composed', 'plant'): 'plant_node',
}


def _running(launch, tmp_path: Path, compose: bool) -> tuple[ManagedProcess, Path]:
    """A real-time launcher about a second into its scenario (its first progress line).

    On a loaded 2-core machine a run of four 1 kHz processes can end by itself before that:
    the actuator's watchdog latches a fault (exit 5), the launcher, at normal priority behind
    them, misses a service answer (exit 3), or planner and controller get the engagement
    stamp after it has passed, four times (exit 4, measured in the soak, docs/reliability.md
    §7). That path too must end at 0 V with the bag closed (checked), and then there is
    nothing to kill: a fresh run is started, once. A machine on which two runs in a row
    cannot reach their first second of real time is a skip that names what each launcher said
    (the kill needs a run in progress; whether the loop keeps up is timing itself).
    """
    said = []
    for attempt in range(2):
        folder = tmp_path / f'run{attempt}'
        folder.mkdir()
        proc, bag_dir = _start(launch, folder, compose)
        if proc.running():
            return proc, bag_dir
        said.append(_ended_by_itself(proc, bag_dir))
    pytest.skip(f'both runs ended before the kill on this machine: {said} (0 V checked)')


def _start(launch, folder: Path, compose: bool) -> tuple[ManagedProcess, Path]:
    """``ehs_launch --realtime`` on case 2, until its first progress line or its end."""
    path = _short_scenario(folder, 'case2', duration=DURATION)
    bag_dir = folder / 'bags'
    argv = [sys.executable, '-m', 'ehs_bringup.launcher', '--realtime', '--scenario', str(path)]
    argv += ['--controller', 'proposed', '--bag-dir', str(bag_dir), '--period', str(PERIOD)]
    if compose:
        argv.append('--compose')
    proc = launch(argv, 'launch')
    try:
        proc.wait_for_line(_PROGRESS, timeout=180.0)
    except TimeoutError as exc:
        # Its output ended: it exits (judged by its exit status: just after its output ends
        # it can still be running, seen on a loaded machine); else 180 s went by silently.
        try:
            proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            raise exc from None
    return proc, bag_dir


def _ended_by_itself(proc: ManagedProcess, bag_dir: Path) -> str:
    """A run that ended before its kill: a fault or a refusal, 0 V last, the bag closed;
    the launcher's last word."""
    code = proc.wait(timeout=10.0)
    assert code in (EXIT_ACTUATOR_FAULT, EXIT_NODE_FAILED, EXIT_NOT_CONNECTED), proc.output
    (bag,) = find_bags([bag_dir])
    assert (bag / 'metadata.yaml').is_file(), proc.output
    _sent, applied = _valve_series(bag)
    if applied:  # none: the actuator never published (the graph did not connect)
        assert applied[max(applied)] == 0.0
    said = [line for line in proc.output.splitlines() if line.startswith('[ehs_launch]')]
    return said[-1]


#: The real-time plant's valve saturation [V] (ehs_plant's plant defaults, mode realtime).
VALVE_LIMIT = 10.0


def _nothing_invented(bag: Path) -> None:
    """Every voltage the actuator applied is 0 V or a command the controller sent (at most
    the valve's saturation): no command was made up by the fault. Judged up to the newest
    command in the bag: a bag salvaged after the recorder was killed may end with periods
    whose commands were never flushed (they were sent, not recorded)."""
    sent, applied = _valve_series(bag)
    allowed = {0.0} | {
        max(-VALVE_LIMIT, min(VALVE_LIMIT, u)) for u in sent.values() if math.isfinite(u)
    }
    assert applied, 'the actuator published valve/applied'
    newest = max(sent, default=-1)
    invented = {u for t, u in applied.items() if t <= newest} - allowed
    assert not invented, f'applied but never sent: {sorted(invented)[:5]}'


def _valve_series(bag: Path) -> tuple[dict[int, float], dict[int, float]]:
    """valve/command and the value the actuator applied, by stamp, in the bag."""
    names = {
        contract.resolve(t): t
        for t in (contract.TOPIC_VALVE_COMMAND, contract.TOPIC_VALVE_APPLIED)
    }
    out: dict[str, dict[int, float]] = {t: {} for t in names.values()}
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic in names]
        for conn, _t, raw in reader.messages(connections=conns):
            stamp, _names, _position, _velocity, effort = wire.read_joint_state(raw)
            if len(effort) == len(contract.APPLIED_DETAIL_NAMES):
                # a detailed report: the value the valve held after the period's switch (the
                # first, the period's mean, blends two commands when it switched inside)
                effort = (effort[2],)
            if effort:
                out[names[conn.topic]][stamp] = effort[0]
    return out[contract.TOPIC_VALVE_COMMAND], out[contract.TOPIC_VALVE_APPLIED]


def _valve_values(bag: Path) -> tuple[list[float], list[float]]:
    """Every valve/command value and every value the actuator applied, in stamp order."""
    sent, applied = _valve_series(bag)
    return [sent[t] for t in sorted(sent)], [applied[t] for t in sorted(applied)]


@pytest.mark.parametrize(
    ('form', 'name'), sorted(KILLED), ids=[f'{form}-{name}' for form, name in sorted(KILLED)]
)
def test_a_node_killed_in_real_time_is_named_and_nothing_invented(
    launch, tmp_path: Path, form: str, name: str
):
    proc, bag_dir = _running(launch, tmp_path, compose=form == 'composed')
    children = child_processes(proc.pid)
    victim = [pid for pid, cmd in children.items() if KILLED[form, name] in cmd]
    assert len(victim) == 1, children
    os.kill(victim[0], signal.SIGKILL)
    code = proc.wait(timeout=120.0)
    assert code != 0, proc.output
    assert f'node {name!r} exited with code -9' in proc.output, proc.output
    _assert_no_child_left(proc, children)
    bag = _closed_or_recovered(bag_dir, recorder_killed=name == 'recorder')
    _nothing_invented(bag)
    if name not in ('plant', 'recorder'):  # the actuator stopped, the recorder took it all
        assert _valve_values(bag)[1][-1] == 0.0, 'the record ends at the safe state'


@pytest.mark.parametrize(
    ('sig', 'code'), [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=['sigint', 'sigterm']
)
def test_a_signal_to_the_launcher_in_real_time_stops_every_node_cleanly(
    launch, tmp_path: Path, sig: int, code: int
):
    proc, bag_dir = _running(launch, tmp_path, compose=True)
    children = child_processes(proc.pid)
    if sig == signal.SIGINT:
        os.killpg(proc.pid, sig)  # Ctrl-C in a terminal goes to the whole group
    else:
        os.kill(proc.pid, sig)
    assert proc.wait(timeout=120.0) == code, proc.output
    _stopped_cleanly(proc, children, bag_dir)


def _stopped_cleanly(proc: ManagedProcess, children: dict[int, str], bag_dir: Path) -> None:
    """Every node exited 0, none is left, the bag is closed, nothing was applied that was
    not sent, and the record ends at 0 V."""
    assert 'exited with code' not in proc.output, 'every node exits 0 on a stop'
    _assert_no_child_left(proc, children)
    (bag,) = find_bags([bag_dir])
    assert (bag / 'metadata.yaml').is_file(), 'the recorder closed its bag'
    _nothing_invented(bag)
    assert _valve_values(bag)[1][-1] == 0.0, 'the record ends at the safe state'


def test_a_second_ctrl_c_while_the_launcher_stops_a_real_time_run(launch, tmp_path: Path):
    """Ctrl-C, and Ctrl-C again once the launcher is stopping its nodes: the stop goes on
    (the launcher only records the signal), exit 130, every node exits 0, the record ends
    at 0 V."""
    proc, bag_dir = _running(launch, tmp_path, compose=False)
    children = child_processes(proc.pid)
    os.killpg(proc.pid, signal.SIGINT)
    proc.wait_for_line(r'stop requested during the run', timeout=30.0)
    os.killpg(proc.pid, signal.SIGINT)  # while ProcessGroup.stop stops the nodes
    assert proc.wait(timeout=120.0) == 130, proc.output
    assert 'sending SIGTERM' not in proc.output, 'every node stopped at its SIGINT'
    _stopped_cleanly(proc, children, bag_dir)


#: The voltage an actuator drives when it is stopped [V] (inside the harness's valve limit).
DRIVEN = 1.5


@pytest.mark.parametrize('actuator', ['plant', 'valve_driver'])
def test_the_actuator_stopped_while_driving_the_valve_publishes_0v(
    launch, make_node, tmp_path: Path, actuator: str
):
    """SIGINT to the real-time actuator (the simulated plant, or the valve driver on the
    emulated board) while it drives 1.5 V (long watchdogs keep the command fresh on a loaded
    machine): the last valve/applied it publishes says 0 V from the period after its last
    sample on, so the record ends at the safe state, with no hole before it."""
    long_watchdog = 'watchdog_timeout:=10.0'
    if actuator == 'plant':
        proc = start_plant(launch, 'next_tick', long_watchdog)
    else:
        config = board_yaml(tmp_path, watchdog_ms=9_000.0)
        _emu, port, _record = start_emulator(launch, tmp_path, config)
        proc = start_driver(launch, port, config, long_watchdog)
    c = Controller(make_node('stop_client'), actuator)
    c.wait(lambda: len(c.encoder) > 50 and bool(c.status), 30.0, 'actuator samples')
    c.u = DRIVEN
    c.spin(0.3)
    if actuator == 'valve_driver':
        assert c.arm_until(10.0).success  # the simulated plant arms itself (auto_arm)
    c.settle_at(AFTER, DRIVEN, tol=DAC_STEP, n=20)
    assert proc.stop() == 0, proc.output
    c.spin(2.0)
    t_last, last = c.applied[-1]
    assert last[AFTER] == 0.0, f'the last voltage the actuator published is {last[AFTER]} V'
    # the safe state may span several periods (the driver reads on until the board reports
    # the amplifier disabled: more frames on a loaded machine); before it, the driven value
    afters = [v[AFTER] for _, v in c.applied]
    safe = len(afters) - max(i for i, a in enumerate(afters) if a != 0.0) - 1
    held = afters[: len(afters) - safe]
    assert abs(held[-1] - DRIVEN) <= DAC_STEP, 'it drove the valve until the stop'
    first_safe = c.applied[len(held)][0]
    assert first_safe >= c.encoder[-1][0], 'at 0 V only from the period of its last sample on'
    if actuator == 'plant':  # the safe state from the period's start: its mean is 0 V too
        assert last[contract.VALVE_NAME] == 0.0
    # the record has no hole: one valve/applied per period, on to the one after the last
    # sample (the board may report further periods before its frame shows the disarm)
    stamps = [t for t, _ in c.applied]
    assert stamps == sorted(set(stamps))
    tail = stamps[-20:]
    assert tail == list(range(tail[0], tail[0] + T_NS * len(tail), T_NS)), tail
    assert t_last >= c.encoder[-1][0]
