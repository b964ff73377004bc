# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The board's ownership rules (docs/hardware.md §1.11) without I/O: who may claim the board
and when, what a refusal says, release, the unauthenticated datagrams, version 1. Times are
board microseconds, chosen by hand against the 50 ms watchdog of the state below; every
frame is built with the protocol's encoders under keys made here."""

from __future__ import annotations

import socket

from ehs_hardware.board.claim import (
    Claim,
    ClaimAccepted,
    ClaimRefused,
    Refusal,
    Release,
    decode_board_frame,
    encode_claim,
    encode_release,
)
from ehs_hardware.board.mac import FrameMac
from ehs_hardware.board.protocol import CommandFrame, Fault, encode_command
from ehs_hardware.board.settings import DacUpdate
from ehs_plant.emulator.board_state import BoardState
from ehs_plant.emulator.ownership import Ownership

KEY = bytes(range(32))
RIG = FrameMac(KEY)
WATCHDOG_US = 50_000
BOOT = 9
A = ('127.0.0.1', 40001)
B = ('127.0.0.1', 40002)
NONCE_A = bytes([0xA]) * 16
NONCE_B = bytes([0xB]) * 16
BOARD_NONCE = bytes([0x77]) * 16


def board() -> tuple[Ownership, BoardState]:
    state = BoardState(
        zero_code=0,
        dac_min=-1000,
        dac_max=1000,
        watchdog_us=WATCHDOG_US,
        max_command_age=2,
        dac_update=DacUpdate.IMMEDIATE,
        boot_id=BOOT,
    )
    state.tick(0, False)  # sample 0
    return Ownership(KEY, WATCHDOG_US, nonces=lambda n: BOARD_NONCE[:n]), state


def claim(owners: Ownership, state: BoardState, addr: tuple[str, int], nonce: bytes, t: int):
    return owners.admit(encode_claim(Claim(nonce), RIG), addr, state, t)


def session(nonce: bytes) -> FrameMac:
    return FrameMac.session(KEY, nonce, BOARD_NONCE)


def command(
    owners: Ownership, state: BoardState, addr: tuple[str, int], mac: FrameMac, seq: int, t: int
) -> str:
    """An armed command of ``seq`` from ``addr`` under ``mac``: the board's outcome."""
    frame = CommandFrame(BOOT, seq, state.seq or 0, 500, True)
    got = owners.admit(encode_command(frame, mac), addr, state, t)
    if got.command is None:
        return got.counter
    return state.on_command(got.command, t)


def test_the_first_claim_gets_the_board_and_the_session_of_both_nonces() -> None:
    owners, state = board()
    got = claim(owners, state, A, NONCE_A, 1000)
    assert got.counter == 'claims_accepted'
    assert got.reply is not None
    assert decode_board_frame(got.reply, RIG, None) == ClaimAccepted(BOOT, NONCE_A, BOARD_NONCE)
    assert owners.peer == A
    assert owners.session is not None
    assert owners.session.key == session(NONCE_A).key
    # the same claim again (its answer was lost): the same answer, nothing else changes
    again = claim(owners, state, A, NONCE_A, 2000)
    assert (again.counter, again.reply) == ('claims_repeated', got.reply)
    assert owners.owner is not None
    assert owners.owner.since_us == 1000


def test_a_claim_while_the_owner_is_live_and_armed_is_refused_naming_it() -> None:
    owners, state = board()
    claim(owners, state, A, NONCE_A, 1000)
    state.faults = Fault(0)
    assert command(owners, state, A, session(NONCE_A), 1, 2000) == 'accepted'
    assert state.armed
    got = claim(owners, state, B, NONCE_B, 3000)
    assert got.counter == 'claims_refused'
    assert got.reply is not None
    refusal = decode_board_frame(got.reply, RIG, None)
    assert refusal == ClaimRefused(
        BOOT, socket.inet_aton('127.0.0.1'), 40001, Refusal.OWNER_LIVE | Refusal.ARMED, NONCE_B
    )
    assert owners.peer == A
    assert owners.report() == (1, 0, socket.inet_aton('127.0.0.1'), 40002)
    # the intruder's commands under any key it may have are never judged
    assert command(owners, state, B, session(NONCE_B), 2, 3500) == 'unauthenticated'
    assert command(owners, state, B, RIG, 3, 3600) == 'unauthenticated'
    assert state.applied_seq == 1
    assert owners.report()[:2] == (1, 2)
    # the owner's own second claim (a new nonce) is deferred: it holds the board already
    deferred = claim(owners, state, A, NONCE_B, 4000)
    assert deferred.counter == 'claims_deferred'
    own = decode_board_frame(deferred.reply or b'', RIG, None)
    assert isinstance(own, ClaimRefused)
    assert Refusal.SAME_PEER in own.reasons
    assert owners.report() == (1, 2, socket.inet_aton('127.0.0.1'), 40002)  # no intrusion


def test_the_board_is_free_after_the_watchdog_time_in_the_safe_state() -> None:
    owners, state = board()
    claim(owners, state, A, NONCE_A, 1000)
    state.faults = Fault(0)
    assert command(owners, state, A, session(NONCE_A), 1, 2000) == 'accepted'
    # silent from 2000 on: live up to 2000 + 50 ms, then armed until the watchdog trips
    assert claim(owners, state, B, NONCE_B, 2000 + WATCHDOG_US).counter == 'claims_refused'
    refused = claim(owners, state, B, NONCE_B, 2001 + WATCHDOG_US)
    refusal = decode_board_frame(refused.reply or b'', RIG, None)
    assert isinstance(refusal, ClaimRefused)
    assert refusal.reasons == Refusal.ARMED  # the owner is not live, but it is armed
    state.tick(2001 + WATCHDOG_US, False)  # the board watchdog: safe state, latched
    assert not state.armed
    assert not state.amp
    taken = claim(owners, state, B, NONCE_B, 2002 + WATCHDOG_US)
    assert taken.counter == 'claims_accepted'
    assert owners.peer == B
    assert Fault.WATCHDOG in state.faults  # the new owner finds the latch
    # the old owner comes back: its session is gone, its claim refused naming B
    assert command(owners, state, A, session(NONCE_A), 2, 60_000) == 'unauthenticated'
    back = decode_board_frame(claim(owners, state, A, NONCE_A, 60_000).reply or b'', RIG, None)
    assert isinstance(back, ClaimRefused)
    assert back.owner == '127.0.0.1:40002'
    # the new owner counts its commands from 1
    assert command(owners, state, B, session(NONCE_B), 1, 61_000) == 'arm_refused'  # latched


def test_an_owner_that_went_silent_and_comes_back_rearms_only_explicitly() -> None:
    owners, state = board()
    claim(owners, state, A, NONCE_A, 1000)
    state.faults = Fault(0)
    mac = session(NONCE_A)
    assert command(owners, state, A, mac, 1, 2000) == 'accepted'
    state.tick(100_000, False)  # silent past the watchdog: tripped, nobody else claimed
    assert Fault.WATCHDOG in state.faults
    assert command(owners, state, A, mac, 2, 101_000) == 'arm_refused'  # still latched
    disarm = CommandFrame(BOOT, 3, state.seq or 0, 0, False)
    got = owners.admit(encode_command(disarm, mac), A, state, 102_000)
    assert got.command is not None
    assert state.on_command(got.command, 102_000) == 'accepted'
    assert command(owners, state, A, mac, 4, 103_000) == 'accepted'
    assert state.armed


def test_a_release_frees_the_board_at_once_and_only_once() -> None:
    owners, state = board()
    claim(owners, state, A, NONCE_A, 1000)
    state.faults = Fault(0)
    mac = session(NONCE_A)
    assert command(owners, state, A, mac, 1, 2000) == 'accepted'
    stale = owners.admit(encode_release(Release(BOOT, 1), mac), A, state, 2500)
    assert stale.counter == 'datagrams_rejected'  # not newer than the last command
    assert owners.peer == A
    released = owners.admit(encode_release(Release(BOOT, 2), mac), A, state, 3000)
    assert released.counter == 'releases'
    assert owners.peer is None
    assert not state.armed
    assert not state.amp
    assert claim(owners, state, B, NONCE_B, 3001).counter == 'claims_accepted'
    replay = owners.admit(encode_release(Release(BOOT, 2), mac), A, state, 3002)
    assert replay.counter == 'unauthenticated'
    assert owners.peer == B


def test_unauthenticated_datagrams_are_counted_and_never_answered() -> None:
    owners, state = board()
    hello_v1 = encode_command(CommandFrame(0, 0, 0, 0, False))
    armed_v1 = encode_command(CommandFrame(BOOT, 1, 0, 1000, True))
    forged = encode_claim(Claim(NONCE_B), FrameMac(bytes(32)))
    for data in (hello_v1, armed_v1, forged, b'junk'):
        got = owners.admit(data, B, state, 1000)
        assert (got.command, got.counter, got.reply) == (None, 'unauthenticated', None)
    assert owners.peer is None
    assert owners.report() == (0, 0, bytes(4), 0)  # no owner: nobody to report intrusions to
    assert state.rejected == 4  # but each is counted in commands_rejected
    claim(owners, state, A, NONCE_A, 2000)
    assert owners.admit(armed_v1, B, state, 3000).reply is None
    assert owners.admit(forged, A, state, 3100).reply is None  # from the owner: no intrusion
    assert owners.report() == (0, 1, socket.inet_aton('127.0.0.1'), 40002)
    assert state.accepted == 0


def test_version_1_claims_by_address() -> None:
    owners = Ownership(None, WATCHDOG_US)
    _, state = board()
    hello = encode_command(CommandFrame(0, 0, 0, 0, False))
    assert owners.admit(hello, A, state, 1000).counter == 'claims_accepted'
    state.faults = Fault(0)
    cmd = owners.admit(encode_command(CommandFrame(BOOT, 1, 0, 500, True)), A, state, 2000)
    assert cmd.command is not None
    assert state.on_command(cmd.command, 2000) == 'accepted'
    intruder = encode_command(CommandFrame(BOOT, 9, 0, 1000, True))
    got = owners.admit(intruder, B, state, 3000)
    assert (got.command, got.counter, got.reply) == (None, 'claims_refused', None)
    assert owners.admit(hello, B, state, 4000).counter == 'claims_refused'
    assert owners.peer == A
    state.tick(100_000, False)  # A silent: tripped, safe
    taken = owners.admit(intruder, B, state, 100_001)
    assert taken.command is not None  # B claimed it, and its command is judged
    assert owners.peer == B


def test_the_owners_command_with_a_reserved_flag_bit_is_rejected_not_an_intrusion() -> None:
    """Authentic (its MAC verifies) but of another protocol revision: not applied, counted in
    ``commands_rejected``, and neither unauthenticated nor an intruder."""
    owners, state = board()
    claim(owners, state, A, NONCE_A, 1000)
    mac = session(NONCE_A)
    good = encode_command(CommandFrame(BOOT, 1, state.seq or 0, 500, True), mac)
    body = bytearray(good[:-16])
    body[5] |= 0x02  # a flag this board does not know
    data = mac.sign(bytes(body))
    got = owners.admit(data, A, state, 2000)
    assert (got.command, got.counter, got.reply) == (None, 'datagrams_rejected', None)
    assert state.rejected == 1
    assert owners.report() == (0, 0, bytes(4), 0)
    assert owners.admit(good, A, state, 2100).command is not None  # the same, flags 0x01
