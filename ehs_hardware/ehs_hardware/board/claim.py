# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The frames of the board's ownership, protocol version 2 (docs/hardware.md §1.10-1.11).

A driver **claims** the board with a fresh 16-byte nonce; the board answers **claim
accepted** with its own fresh nonce (the two make the session key,
:meth:`~ehs_hardware.board.mac.FrameMac.session`) or **claim refused** naming the owner's
address; the owner ends its session with a **release** on a clean stop. Claim, accepted and
refused carry the MAC of the rig key, the release that of the session key. The sensor and
command frames are :mod:`ehs_hardware.board.protocol`'s.

:func:`decode_driver_frame` (what a board receives) and :func:`decode_board_frame` (what a
driver receives) tell the frames apart by their magic and return the typed frame or a
:class:`~ehs_hardware.board.protocol.Rejected`; they never raise on bad bytes.
"""

from __future__ import annotations

import enum
import socket
import struct
from dataclasses import dataclass

from ehs_hardware.board.mac import NONCE_SIZE, FrameMac
from ehs_hardware.board.protocol import (
    COMMAND_MAGIC,
    COMMAND_V2_SIZE,
    SENSOR_MAGIC,
    SENSOR_V2_SIZE,
    VERSION_2,
    CommandFrame,
    Reject,
    Rejected,
    SensorFrame,
    check_header,
    check_mac,
    check_reserved,
    decode_command,
    decode_sensor,
)

__all__ = [
    'ACCEPTED_FORMAT',
    'ACCEPTED_MAGIC',
    'CLAIM_FORMAT',
    'CLAIM_MAGIC',
    'REFUSED_FORMAT',
    'REFUSED_MAGIC',
    'RELEASE_FORMAT',
    'RELEASE_MAGIC',
    'Claim',
    'ClaimAccepted',
    'ClaimRefused',
    'Refusal',
    'Release',
    'decode_board_frame',
    'decode_driver_frame',
    'encode_accepted',
    'encode_claim',
    'encode_refused',
    'encode_release',
]

CLAIM_MAGIC = b'EHSH'
ACCEPTED_MAGIC = b'EHSA'
REFUSED_MAGIC = b'EHSN'
RELEASE_MAGIC = b'EHSX'

# magic, version, flags, length, driver_nonce, (mac)
CLAIM_FORMAT = '<4sBBH16s16s'
# magic, version, flags, length, boot_id, reserved, driver_nonce, board_nonce, (mac)
ACCEPTED_FORMAT = '<4sBBHII16s16s16s'
# magic, version, flags, length, boot_id, owner_ip, owner_port, reasons, reserved,
# driver_nonce, (mac)
REFUSED_FORMAT = '<4sBBHI4sHBB16s16s'
# magic, version, flags, length, boot_id, seq, (mac)
RELEASE_FORMAT = '<4sBBHII16s'
_CLAIM = struct.Struct(CLAIM_FORMAT[:-3])
_ACCEPTED = struct.Struct(ACCEPTED_FORMAT[:-3])
_REFUSED = struct.Struct(REFUSED_FORMAT[:-3])
_RELEASE = struct.Struct(RELEASE_FORMAT[:-3])
CLAIM_SIZE = struct.calcsize(CLAIM_FORMAT)
ACCEPTED_SIZE = struct.calcsize(ACCEPTED_FORMAT)
REFUSED_SIZE = struct.calcsize(REFUSED_FORMAT)
RELEASE_SIZE = struct.calcsize(RELEASE_FORMAT)
_U32 = (1 << 32) - 1


class Refusal(enum.IntFlag):
    """Why a claim was refused (the ``reasons`` byte of claim refused)."""

    OWNER_LIVE = 1 << 0  # the owner claimed or sent a valid command within the watchdog time
    ARMED = 1 << 1  # the board is armed or its amplifier enabled
    SAME_PEER = 1 << 2  # the claim came from the owner's own address and port


@dataclass(frozen=True)
class Claim:
    """A driver asks for the board (HELLO of version 2)."""

    driver_nonce: bytes


@dataclass(frozen=True)
class ClaimAccepted:
    """The board is the claimer's: the session key is made of the two nonces."""

    boot_id: int
    driver_nonce: bytes
    board_nonce: bytes


@dataclass(frozen=True)
class ClaimRefused:
    """The board belongs to another session: its owner's address and why."""

    boot_id: int
    owner_ip: bytes
    owner_port: int
    reasons: Refusal
    driver_nonce: bytes

    @property
    def owner(self) -> str:
        """``'HOST:PORT'`` of the owner."""
        return f'{socket.inet_ntoa(self.owner_ip)}:{self.owner_port}'


@dataclass(frozen=True)
class Release:
    """The owner gives the board up (a clean stop); ``seq`` follows its last command's."""

    boot_id: int
    seq: int


def _nonce(name: str, value: bytes) -> bytes:
    if not isinstance(value, bytes) or len(value) != NONCE_SIZE:
        raise ValueError(f'{name} must be {NONCE_SIZE} bytes, got {value!r}')
    return value


def _u32(name: str, value: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= _U32:
        raise ValueError(f'{name} = {value!r} does not fit a u32')
    return value


def encode_claim(claim: Claim, rig: FrameMac) -> bytes:
    """The wire bytes of a claim, under the rig key."""
    nonce = _nonce('driver_nonce', claim.driver_nonce)
    return rig.sign(_CLAIM.pack(CLAIM_MAGIC, VERSION_2, 0, CLAIM_SIZE, nonce))


def encode_accepted(reply: ClaimAccepted, rig: FrameMac) -> bytes:
    """The wire bytes of claim accepted, under the rig key."""
    body = _ACCEPTED.pack(
        ACCEPTED_MAGIC,
        VERSION_2,
        0,
        ACCEPTED_SIZE,
        _u32('boot_id', reply.boot_id),
        0,
        _nonce('driver_nonce', reply.driver_nonce),
        _nonce('board_nonce', reply.board_nonce),
    )
    return rig.sign(body)


def encode_refused(reply: ClaimRefused, rig: FrameMac) -> bytes:
    """The wire bytes of claim refused, under the rig key."""
    if not isinstance(reply.owner_ip, bytes) or len(reply.owner_ip) != 4:
        raise ValueError(f'owner_ip must be 4 bytes, got {reply.owner_ip!r}')
    if not 0 <= reply.owner_port <= 0xFFFF:
        raise ValueError(f'owner_port = {reply.owner_port} does not fit a u16')
    body = _REFUSED.pack(
        REFUSED_MAGIC,
        VERSION_2,
        0,
        REFUSED_SIZE,
        _u32('boot_id', reply.boot_id),
        reply.owner_ip,
        reply.owner_port,
        int(reply.reasons) & 0xFF,
        0,
        _nonce('driver_nonce', reply.driver_nonce),
    )
    return rig.sign(body)


def encode_release(release: Release, session: FrameMac) -> bytes:
    """The wire bytes of a release, under the session key."""
    body = _RELEASE.pack(
        RELEASE_MAGIC,
        VERSION_2,
        0,
        RELEASE_SIZE,
        _u32('boot_id', release.boot_id),
        _u32('seq', release.seq),
    )
    return session.sign(body)


def _checked(
    data: bytes, magic: bytes, size: int, mac: FrameMac | None, **reserved: int
) -> Rejected | None:
    """Header, MAC, then the flags byte and the ``reserved`` fields (name: value, with no
    bit allowed) of a claim-phase frame."""
    bad = check_header(data, magic, VERSION_2, size) or check_mac(data, mac)
    if bad is not None:
        return bad
    for name, value in {'flags': data[5], **reserved}.items():
        bad = check_reserved(name, value)
        if bad is not None:
            return bad
    return None


def decode_driver_frame(
    data: bytes, rig: FrameMac, session: FrameMac | None
) -> Claim | Release | CommandFrame | Rejected:
    """What a board receives: a claim (under the rig key ``rig``), a release or a command
    (under the sender's session key ``session``; None: the sender has none), or why the
    datagram is none of them."""
    magic = data[:4]
    if magic == CLAIM_MAGIC:
        bad = _checked(data, CLAIM_MAGIC, CLAIM_SIZE, rig)
        if bad is not None:
            return bad
        return Claim(_CLAIM.unpack_from(data)[4])
    if magic == RELEASE_MAGIC:
        bad = _checked(data, RELEASE_MAGIC, RELEASE_SIZE, session)
        if bad is not None:
            return bad
        v = _RELEASE.unpack_from(data)
        return Release(boot_id=v[4], seq=v[5])
    if magic == COMMAND_MAGIC:
        if session is None:
            return _no_session(data, COMMAND_MAGIC, COMMAND_V2_SIZE)
        return decode_command(data, auth=session)
    return _unknown(data, 'claim, release or command')


def decode_board_frame(
    data: bytes, rig: FrameMac, session: FrameMac | None
) -> SensorFrame | ClaimAccepted | ClaimRefused | Rejected:
    """What a driver receives: claim accepted or refused (under the rig key ``rig``), a
    sensor frame (under the session key ``session``; None: no session yet), or why the
    datagram is none of them."""
    magic = data[:4]
    if magic == SENSOR_MAGIC:
        if session is None:
            return _no_session(data, SENSOR_MAGIC, SENSOR_V2_SIZE)
        return decode_sensor(data, auth=session)
    if magic == ACCEPTED_MAGIC:
        v = _ACCEPTED.unpack_from(data) if len(data) == ACCEPTED_SIZE else ()
        bad = _checked(data, ACCEPTED_MAGIC, ACCEPTED_SIZE, rig, reserved=v[5] if v else 0)
        if bad is not None:
            return bad
        return ClaimAccepted(boot_id=v[4], driver_nonce=v[6], board_nonce=v[7])
    if magic == REFUSED_MAGIC:
        v = _REFUSED.unpack_from(data) if len(data) == REFUSED_SIZE else ()
        bad = _checked(data, REFUSED_MAGIC, REFUSED_SIZE, rig, reserved=v[8] if v else 0)
        bad = bad or check_reserved('reasons', v[7], sum(Refusal))
        if bad is not None:
            return bad
        return ClaimRefused(
            boot_id=v[4], owner_ip=v[5], owner_port=v[6], reasons=Refusal(v[7]), driver_nonce=v[9]
        )
    return _unknown(data, 'sensor frame, claim accepted or claim refused')


def _no_session(data: bytes, magic: bytes, size: int) -> Rejected:
    """A session frame without a session key to check it: unauthenticated (after the header
    checks, so a malformed datagram keeps its own reason)."""
    bad = check_header(data, magic, VERSION_2, size)
    return bad if bad is not None else Rejected(Reject.MAC, 'no session: nothing is authenticated')


def _unknown(data: bytes, expected: str) -> Rejected:
    if len(data) < 8:
        return Rejected(Reject.LENGTH, f'{len(data)} bytes, shorter than the 8-byte header')
    return Rejected(Reject.MAGIC, f'magic {data[:4]!r}, expected a {expected}')
