# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The board belongs to one driver (docs/hardware.md §1.10-1.11), as real processes over real
UDP on 127.0.0.1: ``ehs_board_emulator`` under the test's rig key, driven by a
:class:`~ehs_hardware.board.link.BoardLink` of this process or by ``valve_driver_node``;
intruders are plain sockets of this process.

The takeover of issue 26: while a driver holds the board armed and streaming, a second
sender's HELLO (version 1), its armed full-scale commands, a claim under another key and a
claim under the rig key (a second legitimate driver): the board keeps its owner, sends the
intruder no sensor frame, applies none of its commands, answers only the valid claim (a
refusal naming the owner) and reports every intrusion to the owner. Then: a new driver gets
the board only after the owner's silence with the board in the safe state, or at once after
the owner's release; a frame recorded in an earlier session is dropped; an unauthenticated
frame is never answered; key files that are missing or open are refused.
"""

from __future__ import annotations

import re
import secrets
import socket
import time
from pathlib import Path

import numpy as np
import pytest
from actuator_harness import (
    DRIVER,
    Controller,
    board_yaml,
    expected_code,
    rig_key_file,
    ros_params,
    start_driver,
    start_emulator,
)
from diagnostic_msgs.msg import DiagnosticStatus
from ros_harness import node_command

from ehs_hardware.board.claim import Claim, ClaimRefused, Refusal, decode_board_frame, encode_claim
from ehs_hardware.board.keys import load_key, write_new_key
from ehs_hardware.board.link import BoardLink, BoardOwnedError
from ehs_hardware.board.mac import FrameMac
from ehs_hardware.board.protocol import (
    CommandFrame,
    Fault,
    SensorFrame,
    Status,
    encode_command,
)

ZERO = expected_code(0.0)  # the code of 0 V (null offset 0)
OWNER_CODE = expected_code(0.2)
INTRUDER_CODE = 32767  # full scale: never a code the owner sends


def standby(_f: SensorFrame) -> tuple[int, bool]:
    return ZERO, False


def armed(_f: SensorFrame) -> tuple[int, bool]:
    return OWNER_CODE, True


def link(tmp_path: Path, port: int) -> BoardLink:
    return BoardLink('127.0.0.1', port, key=load_key(rig_key_file(tmp_path)))


def arm(owner: BoardLink) -> SensorFrame:
    """Clear the power-up latch, then arm with OWNER_CODE; the first armed frame."""
    owner.serve(standby, 10.0, until=lambda f: f.faults == Fault(0))
    return owner.serve(armed, 10.0, until=lambda f: Status.AMP_ENABLED in f.status)[-1]


class Intruder:
    """A second sender: a UDP socket of this test on another port."""

    def __init__(self, port: int, bind_port: int = 0) -> None:
        self.board = ('127.0.0.1', port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(('127.0.0.1', bind_port))
        self.address = f'127.0.0.1:{self.sock.getsockname()[1]}'

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.board)

    def received(self, wait: float = 0.3) -> list[bytes]:
        """Everything the board sent this socket, after ``wait`` [s] of quiet."""
        out: list[bytes] = []
        self.sock.settimeout(wait)
        try:
            while True:
                out.append(self.sock.recv(2048))
        except TimeoutError:
            return out

    def close(self) -> None:
        self.sock.close()


def _record(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def test_a_second_sender_can_neither_take_over_an_armed_board_nor_get_its_frames(
    launch, tmp_path: Path
) -> None:
    config = board_yaml(tmp_path)
    emu, port, record = start_emulator(launch, tmp_path, config)
    key = load_key(rig_key_file(tmp_path))
    intruder = Intruder(port)
    nonce = secrets.token_bytes(16)
    with link(tmp_path, port) as owner:
        assert owner.claim(10.0)
        first = arm(owner)
        boot, seq = first.boot_id, first.seq
        attacks = [
            encode_command(CommandFrame(0, 0, 0, 0, False)),  # the HELLO of version 1
            encode_command(CommandFrame(boot, 1 << 20, seq, INTRUDER_CODE, True)),  # v1, armed
            encode_claim(Claim(secrets.token_bytes(16)), FrameMac(secrets.token_bytes(32))),
            # a version-2 command under the rig key itself: it has no session
            encode_command(CommandFrame(boot, 1 << 21, seq, INTRUDER_CODE, True), FrameMac(key)),
            encode_claim(Claim(nonce), FrameMac(key)),  # a second legitimate driver
        ]
        during: list[SensorFrame] = []
        for data in attacks:
            intruder.send(data)
            during += owner.serve(armed, 0.1)
        during += owner.serve(armed, 0.3)
        owner_address = owner.local_address
        counters = owner.counters
    replies = intruder.received()
    assert emu.stop() == 0
    intruder.close()
    # the intruder got no sensor frame: only the refusal of its valid claim, naming the owner
    rig = FrameMac(key)
    assert [decode_board_frame(r, rig, None) for r in replies] == [
        ClaimRefused(
            boot,
            socket.inet_aton('127.0.0.1'),
            int(owner_address.split(':')[1]),  # type: ignore[union-attr]
            Refusal.OWNER_LIVE | Refusal.ARMED,
            nonce,
        )
    ]
    # the owner kept the board armed at its own command, and saw every intrusion
    assert during
    assert all(f.boot_id == boot for f in during)
    assert all(Status.AMP_ENABLED in f.status and f.dac_applied == OWNER_CODE for f in during)
    last = during[-1]
    assert (last.claims_refused, last.unauthenticated) == (1, 4)
    assert last.intruder == intruder.address
    assert (counters.board_claims_refused, counters.board_unauthenticated) == (1, 4)
    rec = _record(record)
    assert INTRUDER_CODE not in rec['dac_applied']  # nothing of the intruder was applied
    assert rec['summary_claims_refused'] == 1
    assert rec['summary_unauthenticated'] == 4
    # the owner's accept, the one refusal, and the answers to the owner's own claims when
    # this process was descheduled long enough for its link to fall silent
    assert rec['summary_replies_sent'] == 2 + rec['summary_claims_deferred']


def test_the_board_is_claimed_again_only_after_the_owners_silence_in_the_safe_state(
    launch, tmp_path: Path
) -> None:
    """The owner hangs while armed: a second driver is refused while the owner is live or
    the board armed; a driver claiming again and again (a driver restarted on the same host)
    gets it once the board watchdog has put it in the safe state, and finds the latch. The
    old owner, back, gets nothing and is refused naming the new one."""
    config = board_yaml(tmp_path, watchdog_ms=1000.0)
    emu, port, record = start_emulator(launch, tmp_path, config)
    with link(tmp_path, port) as old:
        assert old.claim(10.0)
        arm(old)  # then silent: it answers nothing more
        with link(tmp_path, port) as refused:
            with pytest.raises(
                BoardOwnedError, match=re.escape(f'is owned by {old.local_address}')
            ):
                refused.claim(5.0)
        new: BoardLink | None = None
        deadline = time.monotonic() + 30.0
        while new is None and time.monotonic() < deadline:
            attempt = link(tmp_path, port)
            try:
                taken = attempt.claim(1.0)
            except BoardOwnedError:
                taken = False
            if taken:
                new = attempt
            else:
                attempt.close()
                time.sleep(0.02)
        assert new is not None, 'the board was never claimed again'
        with new:
            first = new.poll(2.0)
            assert first is not None
            assert Fault.WATCHDOG in first.faults  # the safe state the old owner left
            assert Status.AMP_ENABLED not in first.status
            after = new.serve(armed, 0.2)  # streaming ARM does not re-arm a latched board
            assert all(Status.AMP_ENABLED not in f.status for f in after)
            arm(new)  # an explicit re-arm
            # the old owner comes back while the new one streams (in turns: one thread): its
            # commands are another session's, its claim is refused naming the new owner
            back: list[SensorFrame] = []
            held: list[SensorFrame] = []
            while old.refused is None and time.monotonic() < deadline:
                back += old.serve(armed, 0.02)
                held += new.serve(armed, 0.02)
            held += new.serve(armed, 0.1)
            assert old.refused is not None
            assert old.refused.owner == new.local_address
            assert all(f.seq < first.seq for f in back)  # only what it was sent as the owner
            assert old.counters.claims_accepted == 1
            assert held
            assert all(f.dac_applied == OWNER_CODE for f in held)
            assert held[-1].intruder == old.local_address
            assert held[-1].claims_refused >= 1
            new.serve(standby, 10.0, until=lambda f: Status.AMP_ENABLED not in f.status)
            new.release()  # safe and released: no second watchdog trip before the stop
    assert emu.stop() == 0
    rec = _record(record)
    assert rec['summary_watchdog_trips'] == 1
    assert rec['summary_claims_accepted'] == 2


def test_a_frame_recorded_in_an_earlier_session_is_dropped(launch, tmp_path: Path) -> None:
    config = board_yaml(tmp_path)
    emu, port, record = start_emulator(launch, tmp_path, config)
    with link(tmp_path, port) as first:
        assert first.claim(10.0)
        last = arm(first)
        session = first.session
        assert session is not None
        # a frame as the first driver would send it next (valid in its session)
        recorded = encode_command(
            CommandFrame(last.boot_id, 1 << 20, last.seq, INTRUDER_CODE, True), session
        )
        first.serve(standby, 10.0, until=lambda f: Status.AMP_ENABLED not in f.status)
        first.release()
        old_port = int(first.local_address.split(':')[1])  # type: ignore[union-attr]
    with link(tmp_path, port) as second:
        assert second.claim(10.0)
        arm(second)
        replayer = Intruder(port, bind_port=old_port)  # even from the first driver's port
        replayer.send(recorded)
        held = second.serve(armed, 0.4)
        assert replayer.received() == []
        replayer.close()
    assert emu.stop() == 0
    assert held
    assert all(f.dac_applied == OWNER_CODE for f in held)
    assert held[-1].unauthenticated == 1
    rec = _record(record)
    assert INTRUDER_CODE not in rec['dac_applied']
    assert rec['summary_releases'] == 1


def test_an_unauthenticated_frame_is_never_answered(launch, tmp_path: Path) -> None:
    config = board_yaml(tmp_path)
    emu, port, record = start_emulator(launch, tmp_path, config)
    stranger = Intruder(port)
    frames = [
        encode_command(CommandFrame(0, 0, 0, 0, False)),  # HELLO, version 1
        encode_command(CommandFrame(1, 1, 0, INTRUDER_CODE, True)),
        encode_claim(Claim(secrets.token_bytes(16)), FrameMac(secrets.token_bytes(32))),
        encode_claim(Claim(secrets.token_bytes(16)), FrameMac(load_key(rig_key_file(tmp_path))))[
            :-1
        ],
        b'EHSH',
        b'',
    ]
    for data in frames:  # to a board nobody owns
        stranger.send(data)
    assert stranger.received(0.5) == []
    with link(tmp_path, port) as owner:
        assert owner.claim(10.0)
        arm(owner)
        for data in frames:  # and to an owned one
            stranger.send(data)
        owner.serve(armed, 0.3)
        assert stranger.received(0.3) == []
    stranger.close()
    assert emu.stop() == 0
    rec = _record(record)
    assert rec['summary_unauthenticated'] == 2 * len(frames)
    assert rec['summary_replies_sent'] == 1 + rec['summary_claims_deferred']  # the owner's
    assert INTRUDER_CODE not in rec['dac_applied']


def test_key_file_errors_of_the_launcher_are_one_line_and_exit_2(tmp_path: Path, capsys) -> None:
    from ehs_bringup import launcher

    readable = write_new_key(tmp_path / 'open.key')
    readable.chmod(0o644)
    base = ['--realtime', '--hardware', 'udp://127.0.0.1:9', '--valve-limit', '1']
    cases = [
        (base, '--hardware needs --key-file PATH'),
        ([*base, '--key-file', str(tmp_path / 'typo.key')], 'not found'),
        ([*base, '--key-file', str(readable)], 'is open to group or others (mode 0644)'),
    ]
    for argv, message in cases:
        assert launcher.main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1, err
        assert message in err[0]
    with pytest.raises(SystemExit) as stop:
        launcher.main(['--realtime', '--emulate', '--key-file', str(readable)])
    assert stop.value.code == 2
    assert '--key-file needs --hardware' in capsys.readouterr().err
    assert not (tmp_path / 'typo.key').exists()


# -- the valve driver ---------------------------------------------------------------------


def _second_driver(launch, port: int, config: Path, *params: str):
    """Another valve_driver_node (another namespace: the graph guard would refuse a
    namesake) with the same board and key."""
    args = [
        f'board:=udp://127.0.0.1:{port}',
        f'board_config:={config}',
        'valve_limit:=1.0',
        *params,
    ]
    return launch(node_command(DRIVER, *ros_params(args), namespace='/second'), name='second')


@pytest.mark.ros
def test_a_second_driver_exits_2_naming_the_owner_which_warns_of_it(
    launch, make_node, tmp_path: Path
) -> None:
    config = board_yaml(tmp_path)
    emu, port, _record_path = start_emulator(launch, tmp_path, config)
    start_driver(launch, port, config)
    c = Controller(make_node('controller_stub'), 'valve_driver')
    c.wait(lambda: len(c.encoder) > 50 and bool(c.status), 30.0, 'driver samples')
    c.u = 0.3
    c.spin(0.3)
    assert c.arm_until(10.0).success  # the owner holds the board armed and streaming
    second = _second_driver(launch, port, config, f'key_file:={rig_key_file(tmp_path)}')
    deadline = time.monotonic() + 60.0
    while second.running() and time.monotonic() < deadline:
        c.spin(0.05)  # the owner's controller streams on meanwhile, as a real one does
    assert second.wait(5.0) == 2
    lines = [line for line in second.output.splitlines() if line.strip()]
    assert len(lines) == 1, second.output
    owned = re.search(
        rf'board udp://127\.0\.0\.1:{port} is owned by (127\.0\.0\.1:\d+) \(armed and live\)',
        lines[0],
    )
    assert owned, lines[0]
    status = c.wait_status(
        lambda s: 'intrusions at the board' in s.message, 20.0, 'the intrusion warning'
    )
    intruder = re.search(r'the latest from (127\.0\.0\.1:\d+)', status.message)
    assert intruder, status.message
    assert intruder.group(1) != owned.group(1)  # the refusal names the owner, the WARN the other
    assert status.level in (DiagnosticStatus.WARN, DiagnosticStatus.ERROR)
    values = {kv.key: kv.value for kv in status.values}
    assert values['board_intruder'] == intruder.group(1)
    assert values['armed'] == 'True'  # the owner still holds the board
    c.settle_at('servo_valve', 0.3, tol=1.0 / 3100.0)
    assert emu.stop() == 0


@pytest.mark.ros
def test_the_driver_releases_the_board_on_a_clean_stop(launch, make_node, tmp_path: Path) -> None:
    # a 9 s board watchdog: without the release the stopped driver would stay the live owner
    # long after its exit
    config = board_yaml(tmp_path, watchdog_ms=9000.0)
    emu, port, record = start_emulator(launch, tmp_path, config)
    driver = start_driver(launch, port, config)
    c = Controller(make_node('controller_stub'), 'valve_driver')
    c.wait(lambda: len(c.encoder) > 50, 30.0, 'driver samples')
    with link(tmp_path, port) as probe:
        with pytest.raises(BoardOwnedError):
            probe.claim(5.0)
    assert driver.stop() == 0
    with link(tmp_path, port) as after:
        assert after.claim(5.0)  # released: claimed at once
        f = after.poll(2.0)
        assert f is not None
        assert Status.AMP_ENABLED not in f.status
    assert emu.stop() == 0
    rec = _record(record)
    assert rec['summary_releases'] == 1


@pytest.mark.ros
def test_the_driver_refuses_a_missing_or_open_key_file_with_one_line(
    launch, tmp_path: Path
) -> None:
    readable = write_new_key(tmp_path / 'open.key')
    readable.chmod(0o604)
    missing = tmp_path / 'typo.key'
    cases = [
        ((), "parameter 'key_file' must name the rig's key file"),
        ((f'key_file:={missing}',), f'key file {missing} not found'),
        ((f'key_file:={readable}',), 'is open to group or others (mode 0604)'),
        ((f'key_file:={readable}', 'insecure:=true'), "parameter 'insecure': true excludes"),
    ]
    config = board_yaml(tmp_path)
    for params, message in cases:
        proc = _second_driver(launch, 9, config, *params)
        assert proc.wait(60.0) == 2
        lines = [line for line in proc.output.splitlines() if line.strip()]
        assert len(lines) == 1, proc.output
        assert message in lines[0]
    assert not missing.exists()
