# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Who owns the emulated board: the firmware's ownership rules, without I/O
(docs/hardware.md §1.11).

The board belongs to one driver session at a time. A claim is accepted only while the board
is free: no owner, or an owner that has been silent for the watchdog time (no valid command
and no claim of its own within it) with the board disarmed and the amplifier off. Any other
claim is refused; in version 2 a refused claim with a valid MAC is answered with claim
refused naming the owner. The owner's release frees the board at once; a board reboot
forgets the owner. Protocol version 2 authenticates every frame: a datagram without a valid
MAC of the rig key (claims) or of the sender's session key (commands, releases) is dropped,
counted and never answered. Version 1 (the insecure mode) has no MACs: a HELLO, or any
command from another address, is a claim.

While the board is owned, a refused claim or an unauthenticated datagram from another
address than the owner's is an **intrusion**: counted in the sensor frames
(``claims_refused``, ``unauthenticated``) with the intruder's address, so the owner sees it.
The owner's own claims while it holds the board are deferrals, not intrusions.
"""

from __future__ import annotations

import secrets
import socket
from collections.abc import Callable
from dataclasses import dataclass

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
from ehs_hardware.board.mac import NONCE_SIZE, FrameMac
from ehs_hardware.board.protocol import (
    COUNTER_MODULUS,
    CommandFrame,
    Reject,
    Rejected,
    SensorFrame,
    decode_command,
    encode_sensor,
    seq_diff,
)
from ehs_plant.emulator.board_state import BoardState

__all__ = ['Admission', 'Owner', 'Ownership']

Address = tuple[str, int]
_NO_IP = bytes(4)


@dataclass(frozen=True)
class Owner:
    """The driver session that owns the board."""

    peer: Address
    since_us: int  # when its claim was accepted [board µs]
    mac: FrameMac | None = None  # its session key (None: version 1)
    driver_nonce: bytes = b''
    accepted: bytes = b''  # the claim-accepted frame, sent again for a repeated claim


@dataclass(frozen=True)
class Admission:
    """What one datagram is: the command to judge (None: nothing to judge), the board
    counter it counts in, and the reply to send its sender (None: no reply)."""

    command: CommandFrame | None
    counter: str
    reply: bytes | None = None


def _ip(address: Address) -> bytes:
    try:
        return socket.inet_aton(address[0])
    except OSError:
        return _NO_IP


class Ownership:
    """The board's owner and its claim counters, for one boot (:meth:`reset` at a reboot).

    Parameters
    ----------
    key : the rig key (version 2); None: version 1 (insecure).
    watchdog_us : the board's watchdog time [µs].
    nonces : a source of random bytes for the board's nonces.
    """

    def __init__(
        self,
        key: bytes | None,
        watchdog_us: int,
        nonces: Callable[[int], bytes] = secrets.token_bytes,
    ) -> None:
        self.rig = None if key is None else FrameMac(key)
        self.watchdog_us = watchdog_us
        self._nonces = nonces
        self.reset()

    def reset(self) -> None:
        """A board (re)boot: no owner, counters from 0."""
        self.owner: Owner | None = None
        self.claims_refused = 0
        self.unauthenticated = 0
        self.intruder: Address | None = None
        self._intruder_ip = _NO_IP

    @property
    def peer(self) -> Address | None:
        """Where the sensor frames go: the owner's address (None: nobody's)."""
        return None if self.owner is None else self.owner.peer

    @property
    def session(self) -> FrameMac | None:
        """The owner's session key (None: no owner, or version 1)."""
        return None if self.owner is None else self.owner.mac

    def live(self, state: BoardState, now_us: int) -> bool:
        """The owner claimed or sent a valid command within the watchdog time."""
        o = self.owner
        if o is None:
            return False
        last = o.since_us if state.last_valid_us is None else max(o.since_us, state.last_valid_us)
        return now_us - last <= self.watchdog_us

    def encode_sensor(self, frame: SensorFrame) -> bytes | None:
        """The sensor frame's wire bytes for the owner: version 2 under its session key
        (None: no owner to send it to), version 1 in the insecure mode."""
        if self.rig is None:
            return encode_sensor(frame)
        session = self.session
        return None if session is None else encode_sensor(frame, session)

    def report(self) -> tuple[int, int, bytes, int]:
        """The sensor frame's claims_refused, unauthenticated, intruder_ip, intruder_port."""
        port = 0 if self.intruder is None else self.intruder[1]
        return (
            self.claims_refused % COUNTER_MODULUS,
            self.unauthenticated % COUNTER_MODULUS,
            self._intruder_ip,
            port,
        )

    # -- one datagram --------------------------------------------------------------------
    def admit(self, data: bytes, addr: Address, state: BoardState, now_us: int) -> Admission:
        """Decode one datagram from ``addr`` and apply the ownership rules to it."""
        if self.rig is None:
            return self._admit_v1(data, addr, state, now_us)
        session = self.session if addr == self.peer else None
        frame = decode_driver_frame(data, self.rig, session)
        if isinstance(frame, Rejected):
            return self._rejected(frame, addr, state)
        if isinstance(frame, Claim):
            return self._claim(frame.driver_nonce, addr, state, now_us)
        if isinstance(frame, Release):
            return self._release(frame, state, now_us)
        return Admission(frame, 'commands')

    def _admit_v1(self, data: bytes, addr: Address, state: BoardState, now_us: int) -> Admission:
        """Version 1: a HELLO or a command from another address than the owner's claims
        the board first (a command is judged once its claim was accepted)."""
        cmd = decode_command(data)
        if isinstance(cmd, Rejected):
            return self._rejected(cmd, addr, state)
        if addr != self.peer or cmd.is_hello:
            claimed = self._claim(b'', addr, state, now_us)
            if claimed.counter != 'claims_accepted' or cmd.is_hello:
                return claimed
        return Admission(cmd, 'commands')

    def _rejected(self, bad: Rejected, addr: Address, state: BoardState) -> Admission:
        """A datagram that is no frame: counted in ``commands_rejected``; in version 2 it is
        also unauthenticated (whatever else is wrong with it, it has no valid MAC): an
        intrusion when it comes from another address than the owner's. One with a valid MAC
        but a reserved bit set (another protocol revision) is only rejected."""
        state.rejected += 1
        if self.rig is None or bad.reason is Reject.RESERVED:
            return Admission(None, 'datagrams_rejected')
        if self._intrusion(addr):
            self.unauthenticated += 1
        return Admission(None, 'unauthenticated')

    def _intrusion(self, addr: Address) -> bool:
        """Whether a datagram from ``addr`` is an intrusion (the board is owned, and not by
        ``addr``); the sender of one is the intruder the sensor frames report."""
        if self.owner is None or addr == self.owner.peer:
            return False
        if addr != self.intruder:
            self.intruder = addr
            self._intruder_ip = _ip(addr)
        return True

    def _claim(self, nonce: bytes, addr: Address, state: BoardState, now_us: int) -> Admission:
        o = self.owner
        if o is not None and addr == o.peer and nonce == o.driver_nonce:
            # the owner's own claim again (its answer was lost; version 1: a HELLO)
            return Admission(None, 'claims_repeated', o.accepted or None)
        busy = Refusal(0)
        if self.live(state, now_us):
            busy |= Refusal.OWNER_LIVE
        if state.armed or state.amp:
            busy |= Refusal.ARMED
        if busy:
            return self._refuse(busy, nonce, addr, state)
        state.new_session(now_us)
        mac, accepted = None, b''
        if self.rig is not None:
            board_nonce = self._nonces(NONCE_SIZE)
            mac = FrameMac.session(self.rig.key, nonce, board_nonce)
            accepted = encode_accepted(ClaimAccepted(state.boot_id, nonce, board_nonce), self.rig)
        self.owner = Owner(addr, now_us, mac, nonce, accepted)
        return Admission(None, 'claims_accepted', accepted or None)

    def _refuse(self, busy: Refusal, nonce: bytes, addr: Address, state: BoardState) -> Admission:
        """Refuse a claim: from the owner's own address a deferral (it holds the board
        already), from another an intrusion, counted in the sensor frames."""
        o = self.owner
        counter = 'claims_refused'
        if o is not None and addr == o.peer:
            busy |= Refusal.SAME_PEER
            counter = 'claims_deferred'
        elif self._intrusion(addr):
            self.claims_refused += 1
        if self.rig is None or o is None:
            return Admission(None, counter)
        refusal = ClaimRefused(state.boot_id, _ip(o.peer), o.peer[1], busy, nonce)
        return Admission(None, counter, encode_refused(refusal, self.rig))

    def _release(self, release: Release, state: BoardState, now_us: int) -> Admission:
        """The owner's release (it came under the owner's session key): a current one frees
        the board in the safe state; an old or foreign one changes nothing."""
        last = state.last_cmd_seq
        if release.boot_id != state.boot_id or (
            last is not None and seq_diff(release.seq, last) <= 0
        ):
            state.rejected += 1
            return Admission(None, 'datagrams_rejected')
        state.new_session(now_us)
        self.owner = None
        return Admission(None, 'releases')
