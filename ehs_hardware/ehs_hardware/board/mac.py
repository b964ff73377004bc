# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The message authentication of the board protocol, version 2 (docs/hardware.md §1.10).

Every version-2 frame ends in a 16-byte MAC: the first 16 bytes of HMAC-SHA256 (RFC 2104,
FIPS 180-4) over every byte of the frame before the MAC field. The claim frames (claim,
claim accepted, claim refused) are keyed with the rig's 32-byte shared key; the frames of a
session (sensor, command, release) with the **session key**::

    session_key = HMAC-SHA256(rig_key, b'EHS2 session' || driver_nonce || board_nonce)

where ``driver_nonce`` is the 16 random bytes of the driver's claim and ``board_nonce`` the
16 random bytes of the board's answer. Both ends draw a fresh nonce for every claim, so a
frame recorded in one session never carries a valid MAC in another.
"""

from __future__ import annotations

import hashlib
import hmac

__all__ = ['KEY_SIZE', 'MAC_SIZE', 'NONCE_SIZE', 'SESSION_LABEL', 'FrameMac']

#: Bytes of the rig key, of a nonce and of the MAC field.
KEY_SIZE = 32
NONCE_SIZE = 16
MAC_SIZE = 16
#: The ASCII label before the two nonces in the session key's derivation.
SESSION_LABEL = b'EHS2 session'


class FrameMac:
    """A MAC key: the rig key (claim frames) or a session key (the frames of one session)."""

    __slots__ = ('key',)

    def __init__(self, key: bytes) -> None:
        if not isinstance(key, bytes) or len(key) != KEY_SIZE:
            raise ValueError(f'a MAC key is {KEY_SIZE} bytes')
        self.key = key

    @classmethod
    def session(cls, rig_key: bytes, driver_nonce: bytes, board_nonce: bytes) -> FrameMac:
        """The session key of the claim with ``driver_nonce`` answered with ``board_nonce``."""
        if len(driver_nonce) != NONCE_SIZE or len(board_nonce) != NONCE_SIZE:
            raise ValueError(f'a nonce is {NONCE_SIZE} bytes')
        message = SESSION_LABEL + driver_nonce + board_nonce
        return cls(hmac.digest(rig_key, message, hashlib.sha256))

    def tag(self, data: bytes) -> bytes:
        """The MAC field of a frame whose bytes before the MAC are ``data``."""
        return hmac.digest(self.key, data, hashlib.sha256)[:MAC_SIZE]

    def sign(self, data: bytes) -> bytes:
        """``data`` with its MAC appended: the frame's wire bytes."""
        return data + self.tag(data)

    def verify(self, frame: bytes) -> bool:
        """The last :data:`MAC_SIZE` bytes of ``frame`` are the MAC of the bytes before."""
        if len(frame) < MAC_SIZE:
            return False
        return hmac.compare_digest(self.tag(frame[:-MAC_SIZE]), frame[-MAC_SIZE:])

    def __repr__(self) -> str:
        return 'FrameMac(<key hidden>)'
