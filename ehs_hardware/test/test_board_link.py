# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The driver-side link against a fake board: a UDP socket in this test that sends frames
crafted here, in a chosen order, with loss, duplicates, reordering, corruption, reboots and
silence; every case is counted, and only new frames of the current boot are handed out.
The fake board speaks protocol version 2 (it answers the link's claim and signs its frames
with the session key; the insecure version 1 where a test says so); the claim's answers,
refusals, replays of an earlier session and the release are checked here too."""

from __future__ import annotations

import secrets
import socket
import time
from collections.abc import Iterator
from dataclasses import replace

import pytest

from ehs_hardware.board.claim import (
    Claim,
    ClaimAccepted,
    ClaimRefused,
    Refusal,
    Release,
    decode_driver_frame,
    encode_accepted,
    encode_refused,
)
from ehs_hardware.board.link import BoardLink, BoardOwnedError
from ehs_hardware.board.mac import FrameMac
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
RIG_KEY = secrets.token_bytes(32)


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
    """A board socket of this test: version 2 under ``key`` (None: version 1)."""

    def __init__(self, key: bytes | None = RIG_KEY) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(('127.0.0.1', 0))
        self.sock.settimeout(1.0)
        self.port = self.sock.getsockname()[1]
        self.rig = None if key is None else FrameMac(key)
        self.session: FrameMac | None = None
        self.peer: tuple[str, int] | None = None
        self.received: list[CommandFrame] = []
        self.claims: list[Claim] = []
        self.releases: list[Release] = []

    def receive(self) -> object:
        """The next datagram from the link, decoded as a board decodes it."""
        data, self.peer = self.sock.recvfrom(2048)
        if self.rig is None:
            return decode_command(data)
        return decode_driver_frame(data, self.rig, self.session)

    def wait_peer(self) -> None:
        """The link's first datagram: its claim, accepted (version 1: its HELLO)."""
        first = self.receive()
        if self.rig is None:
            assert isinstance(first, CommandFrame)
            assert first.is_hello
            self.received.append(first)
            return
        assert isinstance(first, Claim)
        self.accept(first)

    def accept(self, claim: Claim) -> bytes:
        """Answer ``claim`` with claim accepted: a new session; returns the board nonce."""
        assert self.rig is not None
        assert self.peer is not None
        nonce = secrets.token_bytes(16)
        self.session = FrameMac.session(self.rig.key, claim.driver_nonce, nonce)
        reply = ClaimAccepted(BOOT, claim.driver_nonce, nonce)
        self.sock.sendto(encode_accepted(reply, self.rig), self.peer)
        return nonce

    def encode(self, f: SensorFrame) -> bytes:
        return encode_sensor(f) if self.rig is None else encode_sensor(f, self.session)

    def send(self, *frames: SensorFrame | bytes) -> None:
        assert self.peer is not None
        for f in frames:
            self.sock.sendto(f if isinstance(f, bytes) else self.encode(f), self.peer)

    def drain(self) -> None:
        self.sock.settimeout(0.0)
        try:
            while True:
                got = self.receive()
                if isinstance(got, Claim):
                    self.claims.append(got)
                elif isinstance(got, Release):
                    self.releases.append(got)
                else:
                    assert isinstance(got, CommandFrame), got
                    self.received.append(got)
        except BlockingIOError:
            pass
        self.sock.settimeout(1.0)


def _pair(key: bytes | None) -> Iterator[tuple[FakeBoard, BoardLink]]:
    board = FakeBoard(key)
    link = BoardLink('127.0.0.1', board.port, key=key, silence_timeout=0.1, hello_interval=0.05)
    link.open()
    board.wait_peer()
    yield board, link
    link.close()
    board.sock.close()


@pytest.fixture
def pair() -> Iterator[tuple[FakeBoard, BoardLink]]:
    yield from _pair(RIG_KEY)


@pytest.fixture
def pair_v1() -> Iterator[tuple[FakeBoard, BoardLink]]:
    yield from _pair(None)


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
    good = board.encode(frame(0))
    bad_mac = good[:30] + bytes([good[30] ^ 0xFF]) + good[31:]
    version_1 = encode_sensor(frame(0))  # unauthenticated: never taken in version 2
    out = send_each(
        board,
        link,
        bad_mac,
        b'XXXX' + good[4:],
        good[:4] + b'\x07' + good[5:],
        good[:40],
        version_1,
        good,
    )
    assert out == [0]
    c = link.counters
    assert (c.rejected_mac, c.rejected_magic, c.rejected_version, c.rejected_length) == (
        1,
        1,
        2,
        1,
    )
    assert c.rejected_crc == 0
    assert c.datagrams == 6 + 1  # and the claim's answer


def test_version_1_corrupt_frames_are_counted_by_reason(
    pair_v1: tuple[FakeBoard, BoardLink],
) -> None:
    board, link = pair_v1
    assert link.insecure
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


def test_poll_all_hands_out_every_new_frame_in_order_none_superseded(
    pair: tuple[FakeBoard, BoardLink],
) -> None:
    """What a direct loop reads after its own work: every frame that came meanwhile, so
    the record keeps each period's valve/applied (a duplicate and an old frame dropped)."""
    board, link = pair
    board.send(frame(0), frame(1), frame(1), frame(3), frame(2), frame(4))
    time.sleep(0.05)
    assert [f.seq for f in link.poll_all(0.1)] == [0, 1, 3, 4]
    c = link.counters
    assert (c.superseded, c.frames, c.duplicates, c.reordered) == (0, 4, 1, 1)
    assert link.poll_all(0.0) == []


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
    commands = board.received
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


def _unanswered() -> tuple[FakeBoard, BoardLink, Claim]:
    """A link whose claim the fake board has read and not answered yet."""
    board = FakeBoard()
    link = BoardLink('127.0.0.1', board.port, key=RIG_KEY, silence_timeout=0.1)
    link.open()
    claim = board.receive()
    assert isinstance(claim, Claim)
    return board, link, claim


def _refuse(board: FakeBoard, claim: Claim, reasons: Refusal, nonce: bytes | None = None) -> None:
    assert board.rig is not None
    assert board.peer is not None
    refusal = ClaimRefused(
        BOOT, socket.inet_aton('10.0.0.7'), 4242, reasons, nonce or claim.driver_nonce
    )
    board.sock.sendto(encode_refused(refusal, board.rig), board.peer)


def test_a_claim_refused_for_another_owner_is_board_owned_naming_it() -> None:
    board, link, claim = _unanswered()
    try:
        _refuse(board, claim, Refusal.ARMED | Refusal.OWNER_LIVE)
        with pytest.raises(BoardOwnedError) as caught:
            link.claim(2.0)
        message = str(caught.value)
        assert (
            f'board udp://127.0.0.1:{board.port} is owned by 10.0.0.7:4242 (armed and live)'
            in (message)
        )
        assert link.session is None
        assert link.counters.claims_refused == 1
    finally:
        link.close()
        board.sock.close()


def test_a_refusal_for_the_links_own_session_is_deferred_not_an_error() -> None:
    board, link, claim = _unanswered()
    try:
        _refuse(board, claim, Refusal.OWNER_LIVE | Refusal.SAME_PEER)
        assert not link.claim(0.3)  # no answer that gives it the board, no error either
        assert link.refused is None
        assert link.counters.claims_deferred == 1
    finally:
        link.close()
        board.sock.close()


def test_answers_to_another_claim_change_nothing() -> None:
    board, link, claim = _unanswered()
    try:
        assert board.rig is not None
        assert board.peer is not None
        stale = ClaimAccepted(BOOT, secrets.token_bytes(16), secrets.token_bytes(16))
        board.sock.sendto(encode_accepted(stale, board.rig), board.peer)  # an old answer
        _refuse(board, claim, Refusal.ARMED, nonce=secrets.token_bytes(16))
        forged = ClaimAccepted(BOOT, claim.driver_nonce, secrets.token_bytes(16))
        board.sock.sendto(encode_accepted(forged, FrameMac(bytes(32))), board.peer)  # wrong key
        assert not link.claim(0.3)
        assert (link.session, link.refused) == (None, None)
        assert link.counters.rejected_mac == 1
        board.accept(claim)
        assert link.claim(1.0)
        assert link.session is not None
        assert link.session.key == board.session.key
    finally:
        link.close()
        board.sock.close()


def test_a_frame_of_an_earlier_session_is_dropped(pair: tuple[FakeBoard, BoardLink]) -> None:
    board, link = pair
    recorded = board.encode(frame(0))
    assert send_each(board, link, recorded) == [0]
    deadline = time.monotonic() + 0.5
    while time.monotonic() < deadline:  # silent: the link claims again
        link.poll(0.02)
    claim = board.receive()
    while not isinstance(claim, Claim):
        claim = board.receive()
    board.accept(claim)  # a new session (the board had forgotten the old one)
    assert link.poll(0.2) is None  # the answer: no frame
    forged = encode_sensor(frame(1), FrameMac(secrets.token_bytes(32)))  # another key
    assert send_each(board, link, recorded, forged, frame(1)) == [1]
    assert link.counters.rejected_mac == 2
    assert link.counters.claims_accepted == 2


def test_release_is_signed_and_ends_the_session(pair: tuple[FakeBoard, BoardLink]) -> None:
    board, link = pair
    got = send_each(board, link, frame(0))
    assert got == [0]
    sent = link.send_command(100, False, BOOT, 0)
    link.release()
    assert link.session is None
    unsent = link.send_command(100, False, BOOT, 0)  # no session: nothing goes out
    time.sleep(0.05)
    board.drain()
    assert board.received == [sent]
    assert board.releases == [Release(BOOT, sent.seq + 1)]
    assert unsent.seq == sent.seq + 2
    assert link.counters.commands_unsent == 1
    assert link.counters.releases_sent == 1


def test_the_boards_intruder_report_is_summed_and_named(
    pair: tuple[FakeBoard, BoardLink],
) -> None:
    board, link = pair
    quiet = frame(0)
    noisy = replace(
        frame(1),
        claims_refused=2,
        unauthenticated=5,
        intruder_ip=socket.inet_aton('192.168.7.9'),
        intruder_port=50123,
    )
    assert send_each(board, link, quiet, noisy) == [0, 1]
    c = link.counters
    assert (c.board_claims_refused, c.board_unauthenticated) == (2, 5)
    assert link.intruder == '192.168.7.9:50123'
