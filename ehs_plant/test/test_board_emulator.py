# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""``ehs_board_emulator`` as a real process over real UDP on 127.0.0.1, protocol version 2
under a fresh rig key (the insecure version 1 where a test says so).

Expectations come from outside the emulator: the plant at rest stays at rest (eq 4 has an
equilibrium at x = 0, u = 0), readings through the hand-worked calibration of
board_harness.CALIBRATION, the firmware rules of docs/hardware.md (what is applied, when,
and with which sequence; latched faults; the watchdog). Times are only printed, never
asserted.
"""

from __future__ import annotations

import math
import signal
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from board_harness import drive, emulator, new_key_file, until, write_board_yaml

from ehs_hardware.board.keys import load_key, write_new_key
from ehs_hardware.board.link import BoardLink
from ehs_hardware.board.protocol import Fault, SensorFrame, Status

PS = 1.0e7  # Table 1 supply pressure [Pa]: at rest each chamber holds Ps / 2
ZERO_CODE = 100  # dac_offset of the test calibration: the code of 0 V
QUIET = ['--no-disturbance', '--duration', '20']


def code_of(u: float) -> int:
    """DAC code of u [V] by the test calibration: floor(100 - 3000 u + 0.5)."""
    return math.floor(100 - 3000 * u + 0.5)


def standby(_f: SensorFrame) -> tuple[int, bool]:
    return ZERO_CODE, False


def clear_boot(link: BoardLink) -> SensorFrame:
    """Disarmed commands until the board's power-up latch (BOOT) is cleared."""
    return until(link, lambda f: f.faults == Fault(0), standby, 5.0)


@pytest.fixture
def board_yaml(tmp_path: Path) -> Path:
    return write_board_yaml(tmp_path / 'board.yaml')


@pytest.mark.parametrize('spin', [[], ['--spin-us', '300']], ids=['asleep', 'spinning'])
def test_streams_on_the_period_grid_and_rests_at_zero_volts(
    tmp_path: Path, board_yaml: Path, spin: list[str]
) -> None:
    """Also awake before each tick (``--spin-us``): the same board, taking its input."""
    args = ['--config', str(board_yaml), '--theta0', '0.3', *QUIET, *spin]
    with emulator(args, tmp_path) as emu, emu.link() as link:
        frames = drive(link, 0.4, standby)
    assert len(frames) > 50
    for f in frames:
        assert f.board_time_us == 1000 * f.seq  # board time on the 1 ms grid of the period
        # at rest at 0.3 rad: counts = 5000 - round(0.3 / 1e-4) = 2000
        assert f.encoder_counts == 2000
        assert f.adc_a == 13000  # (5e6 + 2e5) / 400
        assert f.adc_b == 16333  # round((5e6 - 1e5) / 300)
        assert f.dac_applied == ZERO_CODE
        assert Status.AMP_ENABLED not in f.status
    assert Fault.BOOT in frames[0].faults  # latched at power-up
    assert frames[-1].faults == Fault(0)  # cleared by the first disarmed command
    assert link.counters.reboots == 0
    seqs = emu.record['seq']
    assert np.array_equal(seqs, np.arange(len(seqs)))  # one row per sample
    assert np.array_equal(emu.record['board_time_us'], 1000 * seqs)
    # samples skipped after a stall of the process are taken but not sent
    assert np.sum(emu.record['sent'] == 0) >= emu.summary()['skipped_samples']
    lat = emu.record['latency_us']
    answered = lat[np.isfinite(lat)]
    assert len(answered) >= len(frames) // 2
    assert np.all(answered > 0.0)
    print(
        f'\nsensor->command latency over loopback: median {np.median(answered):.0f} us, '
        f'max {answered.max():.0f} us ({len(answered)} samples)'
    )


@pytest.mark.parametrize('rule', ['immediate', 'next_tick'])
def test_dac_update_rules_report_value_sequence_and_switch_time(
    tmp_path: Path, board_yaml: Path, rule: str
) -> None:
    args = ['--config', str(board_yaml), '--dac-update', rule, *QUIET]
    sent: dict[int, tuple[int, int]] = {}  # command seq -> (answered board time, dac)

    with emulator(args, tmp_path) as emu, emu.link() as link:
        clear_boot(link)
        frames: list[SensorFrame] = []

        def step(f: SensorFrame) -> None:
            frames.append(f)
            dac = code_of(0.5 if f.seq % 2 else -0.5)
            cmd = link.send_command(dac, True, f.boot_id, f.seq)
            sent[cmd.seq] = (f.board_time_us, dac)

        end = len(frames) + 200
        while len(frames) < end:
            f = link.poll(0.05)
            if f is not None:
                step(f)
    print(f'\n{rule}: {emu.summary()}')
    reports = [f for f in frames if Status.DAC_FROM_COMMAND in f.status]
    assert len(reports) > 20
    next_tick = rule == 'next_tick'
    for f in reports:
        assert Status.AMP_ENABLED in f.status
        assert (Status.NEXT_TICK in f.status) == next_tick
        answered_us, dac = sent[f.applied_seq]
        assert f.dac_applied == dac  # exactly the value of the command it names
        assert answered_us < f.switch_time_us <= f.board_time_us
        if next_tick:
            assert f.switch_time_us % 1000 == 0  # at a sample instant
    if next_tick:
        # the sample at which a command switched reports it with that very time
        switched_at = {f.switch_time_us for f in reports}
        assert switched_at & {f.board_time_us for f in reports}
    else:
        off_grid = [f for f in reports if f.switch_time_us % 1000]
        assert off_grid  # on arrival: between samples
    assert emu.summary()['commands_accepted'] > 20


def test_watchdog_trips_to_zero_volts_and_latches(tmp_path: Path, board_yaml: Path) -> None:
    args = ['--config', str(board_yaml), '--watchdog-ms', '50', *QUIET]
    with emulator(args, tmp_path) as emu, emu.link() as link:
        clear_boot(link)
        armed = until(
            link,
            lambda f: Status.AMP_ENABLED in f.status,
            lambda f: (code_of(0.2), True),
            2.0,
        )
        assert armed.dac_applied == code_of(0.2)
        last_command_us = armed.switch_time_us
        tripped = until(link, lambda f: Status.AMP_ENABLED not in f.status, None, 2.0)
        assert Status.WATCHDOG in tripped.status
        assert Fault.WATCHDOG in tripped.faults
        assert tripped.dac_applied == ZERO_CODE
        assert Status.DAC_FROM_COMMAND not in tripped.status
        trip_ms = (tripped.switch_time_us - last_command_us) / 1000.0
        # streaming arm=1 again does not re-arm: the fault is latched
        after = drive(link, 0.1, lambda f: (code_of(0.2), True))
        assert all(Status.AMP_ENABLED not in f.status for f in after)
        assert all(Fault.WATCHDOG in f.faults for f in after)
        # explicit re-arm: a disarmed command clears the latch, then arm
        until(link, lambda f: f.faults == Fault(0), standby, 2.0)
        rearmed = until(
            link, lambda f: Status.AMP_ENABLED in f.status, lambda f: (code_of(0.1), True), 2.0
        )
        assert rearmed.dac_applied == code_of(0.1)
    s = emu.summary()
    assert s['watchdog_trips'] == 1
    print(
        f'\nboard watchdog 50 ms: tripped {trip_ms:.3f} ms after the last command switch '
        f'(emulator: {s["watchdog_trip_ms_max"]:.3f} ms after the last valid command)'
    )


def test_estop_disables_and_latches_until_released_and_disarmed(
    tmp_path: Path, board_yaml: Path
) -> None:
    args = ['--config', str(board_yaml), '--estop-at', '1.0', '--estop-for', '0.3', *QUIET]
    arm = lambda f: (code_of(0.3), True)  # noqa: E731
    with emulator(args, tmp_path) as emu, emu.link() as link:
        until(
            link,
            lambda f: Status.AMP_ENABLED in f.status,
            lambda f: (ZERO_CODE, False) if Fault.BOOT in f.faults else (code_of(0.3), True),
            2.0,
        )
        pressed = until(link, lambda f: Status.ESTOP in f.status, arm, 3.0)
        assert Fault.ESTOP in pressed.faults
        assert Status.AMP_ENABLED not in pressed.status
        assert pressed.dac_applied == ZERO_CODE
        during = drive(link, 0.1, standby)  # disarmed commands while pressed: still latched
        assert all(Fault.ESTOP in f.faults for f in during if Status.ESTOP in f.status)
        released = until(link, lambda f: Status.ESTOP not in f.status, standby, 2.0)
        cleared = until(link, lambda f: f.faults == Fault(0), standby, 2.0)
        assert cleared.seq >= released.seq
        until(link, lambda f: Status.AMP_ENABLED in f.status, arm, 2.0)
    assert emu.proc.returncode == 0


def test_injected_link_faults_show_in_the_link_counters(tmp_path: Path, board_yaml: Path) -> None:
    faults = tmp_path / 'faults.yaml'
    faults.write_text(
        'faults: {drop: 10, duplicate: 10, corrupt: 10, delay: 10, delay_ms: 3,'
        ' drop_commands: 10}\n'
    )
    args = ['--config', str(board_yaml), '--faults', str(faults), '--seed', '7', *QUIET]
    with emulator(args, tmp_path) as emu, emu.link() as link:
        frames = drive(link, 0.6, standby)
    c = link.counters
    s = emu.summary()
    for injected in ('dropped', 'duplicated', 'corrupted', 'delayed', 'commands_lost'):
        assert s[injected] > 0
    # every command sent arrived and was judged, or was lost on the way in (loopback)
    assert s['commands_accepted'] + s['commands_rejected'] + s['commands_lost'] <= (
        c.commands_sent + c.hellos_sent
    )
    assert c.rejected_mac >= 1  # version 2: a corrupt frame's MAC does not verify
    assert c.duplicates >= 1
    assert c.reordered >= 1
    assert c.lost >= 1
    assert len({(f.boot_id, f.seq) for f in frames}) == len(frames)  # nothing handed out twice
    print(f'\ninjected {s}\nlink {c}')


def test_freeze_silence_and_reboot(tmp_path: Path, board_yaml: Path) -> None:
    args = [
        '--config',
        str(board_yaml),
        '--freeze-at',
        '0.5',
        '--freeze-for',
        '0.1',
        '--silent-at',
        '0.8',
        '--silent-for',
        '0.15',
        '--reboot-at',
        '1.1',
        *QUIET,
    ]

    def decide(f: SensorFrame) -> tuple[int, bool]:
        return (ZERO_CODE, False) if Fault.BOOT in f.faults else (code_of(0.0), True)

    with emulator(args, tmp_path) as emu, emu.link() as link:
        before = until(link, lambda f: Status.AMP_ENABLED in f.status, decide, 2.0)
        frames = drive(link, 1.5, lambda f: (code_of(0.0), True))  # never re-arms by itself
        c = link.counters
    boots = sorted({f.boot_id for f in frames} | {before.boot_id})
    assert len(boots) == 2
    assert c.reboots == 1
    print(f'\n{emu.summary()}\n{c}')
    assert emu.summary()['frozen_resends'] >= 1
    assert c.duplicates >= emu.summary()['frozen_resends']  # each resend is a duplicate
    assert c.silences >= 1
    after = [f for f in frames if f.boot_id != before.boot_id]
    old = [f for f in frames if f.boot_id == before.boot_id]
    assert after
    assert after[0].seq < old[-1].seq  # the sequence restarted
    assert after[0].board_time_us < old[-1].board_time_us  # and the board time
    assert all(Fault.BOOT in f.faults for f in after)
    assert all(Status.AMP_ENABLED not in f.status for f in after)
    assert emu.summary()['reboots'] == 1


def test_sigint_ends_cleanly_with_the_record(tmp_path: Path, board_yaml: Path) -> None:
    with emulator(['--config', str(board_yaml), *QUIET], tmp_path, stop=signal.SIGINT) as emu:
        with emu.link() as link:
            drive(link, 0.1, standby)
    assert emu.record['seq'].size > 0
    assert 'stopped' in emu.stderr


@pytest.mark.parametrize(
    ('args', 'message'),
    [
        (['--port', '70000'], 'port must be an integer in [0, 65535]'),
        (['--drop', '150'], 'drop must be a number in [0, 100] %, got 150'),
        (['--dac-update', 'sometimes'], "invalid choice: 'sometimes'"),
        (['--period', '0.0010005'], 'not a whole number of microseconds'),
        (['--true', 'J'], 'expects NAME=VALUE'),
        (['--scenario', 'no_such_case'], "scenario 'no_such_case' not found"),
        (['--watchdog-ms', '-1'], 'watchdog_ms must be in'),
        (['--spin-us', '1000'], '--spin-us must be >= 0 and below the period, got 1000'),
        (['--spin-us', '-1'], '--spin-us must be >= 0 and below the period'),
    ],
)
def test_bad_arguments_exit_2_with_one_line(args: list[str], message: str) -> None:
    out = subprocess.run(
        [sys.executable, '-m', 'ehs_plant.emulator.cli', *args],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert lines[0].startswith('ehs_board_emulator: error: ')
    assert message in lines[0]


def test_scenario_period_deviated_model_and_csv_record(tmp_path: Path, board_yaml: Path) -> None:
    scenario = tmp_path / 'slow.yaml'
    scenario.write_text(
        'scenario:\n  name: slow\n  period: 2.0e-3\n  reference: {type: step}\n'
        '  true_model: {J: 0.22}\n  plant: {substeps: 10}\n'
    )
    record = tmp_path / 'run.csv'
    out = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'ehs_plant.emulator.cli',
            '--port',
            '0',
            '--config',
            str(board_yaml),
            '--scenario',
            str(scenario),
            '--duration',
            '0.3',
            '--record',
            str(record),
            '--key-file',
            str(new_key_file(tmp_path)),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert out.stdout is not None
    assert 'period_s=0.002' in out.stdout.readline()
    _stdout, stderr = out.communicate(timeout=20)
    assert out.returncode == 0, stderr  # --duration ends it by itself
    rows = np.genfromtxt(record, delimiter=',', names=True)
    assert rows.size >= 100  # 0.3 s at 2 ms
    assert np.array_equal(rows['board_time_us'], 2000 * rows['seq'])
    summary = dict(
        line.split(',') for line in record.with_suffix('.summary.csv').read_text().split()
    )
    assert float(summary['period_s']) == 0.002


def test_help_lists_every_fault_flag() -> None:
    out = subprocess.run(
        [sys.executable, '-m', 'ehs_plant.emulator.cli', '--help'],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert out.returncode == 0, out.stderr
    for flag in ('--drop-commands', '--freeze-at', '--reboot-at', '--silent-for', '--estop-at'):
        assert flag in out.stdout


def test_insecure_speaks_version_1_and_warns_at_start(tmp_path: Path, board_yaml: Path) -> None:
    args = ['--config', str(board_yaml), '--insecure', *QUIET]
    with emulator(args, tmp_path) as emu, emu.link() as link:
        assert link.insecure
        frames = drive(link, 0.3, standby)
    assert len(frames) > 20
    assert frames[-1].faults == Fault(0)  # its version-1 commands were judged
    assert link.counters.claims_accepted == 0  # no claim frames in version 1
    assert 'warning: --insecure: protocol version 1, nothing authenticated' in emu.stderr


def _run_emulator(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, '-m', 'ehs_plant.emulator.cli', *args],
        capture_output=True,
        text=True,
        timeout=30,
    )


def test_key_file_errors_are_one_line_and_exit_2(tmp_path: Path) -> None:
    missing = tmp_path / 'typo.key'
    readable = write_new_key(tmp_path / 'readable.key')
    readable.chmod(0o640)
    garbage = tmp_path / 'garbage.key'
    garbage.write_text('not a key\n')
    garbage.chmod(0o600)
    cases = [
        ([], 'needs --key-file PATH'),
        (['--key-file', str(missing)], f'key file {missing} not found'),
        (['--key-file', str(readable)], 'is open to group or others (mode 0640)'),
        (['--key-file', str(garbage)], 'must hold 64 hexadecimal digits'),
        (['--key-file', str(readable), '--insecure'], '--insecure excludes --key-file'),
        (['--new-key'], '--new-key needs --key-file'),
        (['--key-file', str(readable), '--new-key'], 'exists already'),
    ]
    for args, message in cases:
        out = _run_emulator('--port', '0', *args)
        lines = out.stderr.strip().splitlines()
        assert out.returncode == 2, (args, out.stderr)
        assert len(lines) == 1, out.stderr
        assert lines[0].startswith('ehs_board_emulator: error: ')
        assert message in lines[0]
    assert not missing.exists()  # a typo never makes a key
    assert stat.S_IMODE(readable.stat().st_mode) == 0o640  # and no key is overwritten


def test_new_key_writes_a_fresh_key_of_mode_0600(tmp_path: Path) -> None:
    keys = []
    for name in ('a.key', 'b.key'):
        path = tmp_path / name
        out = _run_emulator('--key-file', str(path), '--new-key')
        assert out.returncode == 0, out.stderr
        assert f'wrote a new rig key to {path}' in out.stdout
        assert stat.S_IMODE(path.stat().st_mode) == 0o600
        keys.append(load_key(path))
    assert all(len(k) == 32 for k in keys)
    assert keys[0] != keys[1]
