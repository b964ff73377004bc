# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The driver-side link against a fake board: a UDP socket in this test that sends frames
crafted here, in a chosen order, with loss, duplicates, reordering, corruption, reboots and
silence; every case is counted, and only new frames of the current boot are handed out."""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator
from dataclasses import replace

import pytest

from ehs_hardware.board.link import BoardLink
from ehs_hardware.board.protocol import (
    CommandFrame,
    Fault,
    SensorFrame,
    Status,
    decode_command,
    encode_sensor,
)

BOOT = 0x1234
T_US = 1000


def frame(seq: int, boot: int = BOOT, time_us: int | None = None) -> SensorFrame:
    return SensorFrame(
        boot_id=boot,
        seq=seq,
        board_time_us=seq * T_US if time_us is None else time_us,
        encoder_counts=seq,
        adc_a=1,
        adc_b=2,
        dac_applied=0,
        rx_command_seq=0,
        applied_seq=0,
        switch_time_us=0,
        status=Status.WATCHDOG,
        faults=Fault.BOOT,
    )


class FakeBoard:
    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(('127.0.0.1', 0))
        self.sock.settimeout(1.0)
        self.port = self.sock.getsockname()[1]
        self.peer: tuple[str, int] | None = None
        self.received: list[CommandFrame] = []

    def wait_peer(self) -> None:
        data, self.peer = self.sock.recvfrom(2048)
        cmd = decode_command(data)
        assert isinstance(cmd, CommandFrame)
        self.received.append(cmd)

    def send(self, *frames: SensorFrame | bytes) -> None:
        assert self.peer is not None
        for f in frames:
            self.sock.sendto(f if isinstance(f, bytes) else encode_sensor(f), self.peer)

    def drain(self) -> None:
        self.sock.settimeout(0.0)
        try:
            while True:
                data, _ = self.sock.recvfrom(2048)
                cmd = decode_command(data)
                assert isinstance(cmd, CommandFrame)
                self.received.append(cmd)
        except BlockingIOError:
            pass
        self.sock.settimeout(1.0)


@pytest.fixture
def pair() -> Iterator[tuple[FakeBoard, BoardLink]]:
    board = FakeBoard()
    link = BoardLink('127.0.0.1', board.port, silence_timeout=0.1, hello_interval=0.05)
    link.open()
    board.wait_peer()
    yield board, link
    link.close()
    board.sock.close()


def collect(link: BoardLink) -> list[int]:
    """Sequences handed out, one poll per frame sent (so nothing is superseded)."""
    out: list[int] = []
    while (f := link.poll(0.02)) is not None:
        out.append(f.seq)
    return out


def send_each(board: FakeBoard, link: BoardLink, *frames: SensorFrame | bytes) -> list[int]:
    out: list[int] = []
    for f in frames:
        board.send(f)
        got = link.poll(0.2 if isinstance(f, SensorFrame) else 0.02)
        if got is not None:
            out.append(got.seq)
    return out


def test_in_order_loss_late_and_duplicate_frames(pair: tuple[FakeBoard, BoardLink]) -> None:
    board, link = pair
    c = link.counters
    assert send_each(board, link, *(frame(s) for s in (0, 1, 2, 5, 6))) == [0, 1, 2, 5, 6]
    assert c.lost == 2  # 3 and 4
    assert send_each(board, link, frame(3)) == []  # late: not handed out
    assert (c.reordered, c.lost) == (1, 1)  # 3 was late, not lost; 4 is still missing
    assert send_each(board, link, frame(6), frame(6), frame(2)) == []
    assert (c.duplicates, c.reordered) == (2, 2)
    assert send_each(board, link, frame(7)) == [7]
    assert c.frames == 6
    assert c.reboots == 0


def test_corrupt_frames_are_counted_by_reason(pair: tuple[FakeBoard, BoardLink]) -> None:
    board, link = pair
    good = encode_sensor(frame(0))
    bad_crc = good[:30] + bytes([good[30] ^ 0xFF]) + good[31:]
    out = send_each(
        board, link, bad_crc, b'XXXX' + good[4:], good[:4] + b'\x07' + good[5:], good[:40], good
    )
    assert out == [0]
    c = link.counters
    assert (c.rejected_crc, c.rejected_magic, c.rejected_version, c.rejected_length) == (
        1,
        1,
        1,
        1,
    )
    assert c.datagrams == 5


def test_superseded_frames_are_counted_and_only_the_newest_is_handed_out(
    pair: tuple[FakeBoard, BoardLink],
) -> None:
    board, link = pair
    board.send(*(frame(s) for s in range(5)))
    time.sleep(0.05)
    assert link.poll(0.1).seq == 4  # type: ignore[union-attr]
    assert (link.counters.superseded, link.counters.frames, link.counters.lost) == (4, 5, 0)


@pytest.mark.parametrize(
    'restart',
    [
        [frame(0, boot=BOOT + 1), frame(1, boot=BOOT + 1)],  # new boot id
        [frame(0), frame(1)],  # same id, sequence reset (far behind)
        [frame(5001, time_us=10), frame(5002, time_us=1010)],  # newer seq, board time back
    ],
    ids=['boot_id', 'sequence_reset', 'time_back'],
)
def test_reboot_is_detected_and_tracking_restarts(
    pair: tuple[FakeBoard, BoardLink], restart: list[SensorFrame]
) -> None:
    board, link = pair
    assert send_each(board, link, *(frame(s) for s in range(4990, 5001))) == list(
        range(4990, 5001)
    )
    out = send_each(board, link, *restart)
    assert out == [f.seq for f in restart]
    c = link.counters
    assert (c.reboots, c.lost, c.reordered, c.duplicates) == (1, 0, 0, 0)
    assert link.last == restart[-1]


def test_sequence_wrap_is_continuous(pair: tuple[FakeBoard, BoardLink]) -> None:
    board, link = pair
    top = (1 << 32) - 1
    seqs = [top - 2, top - 1, top, 0, 1, 3]
    frames = [replace(frame(0, time_us=i * T_US), seq=s) for i, s in enumerate(seqs)]
    assert send_each(board, link, *frames) == seqs
    c = link.counters
    assert (c.reboots, c.lost, c.reordered) == (0, 1, 0)  # only 2 missing
    late = replace(frame(0, time_us=4 * T_US), seq=top)
    assert send_each(board, link, late) == []
    assert c.reordered == 1


def test_silent_board_is_flagged_counted_and_greeted(pair: tuple[FakeBoard, BoardLink]) -> None:
    board, link = pair
    assert send_each(board, link, frame(0), frame(1)) == [0, 1]
    assert not link.silent
    hellos = link.counters.hellos_sent
    deadline = time.monotonic() + 0.5
    while time.monotonic() < deadline:
        assert link.poll(0.02) is None
    assert link.silent
    assert link.counters.silences == 1
    assert link.counters.hellos_sent > hellos  # every 50 ms while silent
    assert send_each(board, link, frame(2)) == [2]
    assert not link.silent


def test_the_link_sends_nothing_but_hellos_and_commands_for_handed_out_frames(
    pair: tuple[FakeBoard, BoardLink],
) -> None:
    board, link = pair
    answered = []
    for f in (frame(0), frame(2), frame(2), frame(1), b'junk', frame(3)):
        board.send(f)
        got = link.poll(0.2 if isinstance(f, SensorFrame) else 0.02)
        if got is not None:
            answered.append(link.send_command(100, True, got.boot_id, got.seq))
    time.sleep(0.05)
    board.drain()
    commands = [c for c in board.received if not c.is_hello]
    assert [c.answers_seq for c in commands] == [0, 2, 3]
    assert [c.seq for c in commands] == [1, 2, 3]
    assert commands == answered


def test_a_late_frame_of_the_previous_boot_does_not_switch_back(
    pair: tuple[FakeBoard, BoardLink],
) -> None:
    board, link = pair
    assert send_each(board, link, frame(10), frame(11)) == [10, 11]
    assert send_each(board, link, frame(0, boot=BOOT + 1)) == [0]
    assert send_each(board, link, frame(12), frame(1, boot=BOOT + 1)) == [1]
    c = link.counters
    assert (c.reboots, c.stale_boot, c.lost) == (1, 1, 0)
