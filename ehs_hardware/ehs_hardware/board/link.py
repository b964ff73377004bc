# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The driver's side of the UDP link to the I/O board (ROS-free).

:class:`BoardLink` claims the board, sends command frames and receives sensor frames. With
the rig key (protocol version 2, the default) it claims the board with a fresh nonce
(:mod:`ehs_hardware.board.claim`), keeps the session key of the board's answer, signs every
command with it, drops every datagram whose MAC does not verify (``rejected_mac``) and
releases the board on a clean stop (:meth:`BoardLink.release`); a refusal naming another
owner is :attr:`BoardLink.refused`. Without a key (``key=None``, the insecure mode) it
speaks the unauthenticated version 1. It hands out only *new*
sensor frames of the current boot, newest first; everything else is counted in
:class:`LinkCounters` and dropped, so no lost, duplicated, reordered or corrupt frame, no
frame of a previous boot, can ever be answered with a command:

- undecodable datagrams: by reason (length, magic, version, CRC, MAC, reserved bits set);
- same sequence again: ``duplicates``; an older one: ``reordered`` (if it was counted lost
  before, it is taken off ``lost``: it was late, not lost);
- a gap in the sequence: ``lost`` (the missing ones);
- a new boot id, a sequence far behind (more than ``reorder_window``) or a newer sequence
  with an older board time: ``reboots`` (the board restarted; tracking starts over); a late
  frame of a boot already left behind: ``stale_boot`` (it does not switch back);
- several new frames waiting at once: all but the newest are ``superseded``;
- no frame for ``silence_timeout``: :attr:`BoardLink.silent`, ``silences`` counts the
  transitions; a claim (version 1: a HELLO) is sent every ``hello_interval`` while silent,
  so the board (which forgets its owner when it reboots) is claimed again. A refusal
  because the board still holds this link's own session (``Refusal.SAME_PEER``) is
  ``claims_deferred``, not an error;
- the board's own counters of refused claims and unauthenticated datagrams, summed over
  boots (``board_claims_refused``, ``board_unauthenticated``), and the intruder's address
  it reports (:attr:`BoardLink.intruder`).

Sequence arithmetic is :func:`~ehs_hardware.board.protocol.seq_diff` (wrap-around safe).
"""

from __future__ import annotations

import secrets
import selectors
import socket
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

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
from ehs_hardware.board.frame_tracker import FrameTracker
from ehs_hardware.board.mac import NONCE_SIZE, FrameMac
from ehs_hardware.board.protocol import (
    HELLO_BOOT_ID,
    CommandFrame,
    Rejected,
    SensorFrame,
    decode_sensor,
    encode_command,
    seq_add,
)
from ehs_runtime.errors import EhsError

__all__ = ['Answer', 'BoardLink', 'BoardOwnedError', 'LinkCounters']

#: What to answer a sensor frame with: ``(dac, arm)``, or None to send nothing.
Answer = Callable[[SensorFrame], 'tuple[int, bool] | None']


@dataclass
class LinkCounters:
    """What the link saw since it opened (diagnostics values)."""

    datagrams: int = 0
    frames: int = 0  # new frames of the current boot (returned or superseded)
    rejected_length: int = 0
    rejected_magic: int = 0
    rejected_version: int = 0
    rejected_crc: int = 0
    rejected_mac: int = 0  # version 2: forged, corrupt, of another session
    rejected_reserved: int = 0  # valid, but a reserved bit set: another protocol revision
    duplicates: int = 0
    reordered: int = 0
    lost: int = 0
    superseded: int = 0
    reboots: int = 0
    stale_boot: int = 0
    silences: int = 0
    unreachable: int = 0  # ICMP port unreachable: nothing listens at the board's address
    commands_sent: int = 0
    commands_unsent: int = 0  # version 2: no session to sign them with
    hellos_sent: int = 0  # claims (version 1: HELLOs)
    claims_accepted: int = 0
    claims_deferred: int = 0  # refused: the board still holds this link's session
    claims_refused: int = 0  # refused: the board belongs to another session
    releases_sent: int = 0
    send_errors: int = 0
    board_commands_rejected: int = 0  # the board's own counter, summed over boots
    board_claims_refused: int = 0  # the board's, summed over boots (version 2)
    board_unauthenticated: int = 0  # the board's, summed over boots (version 2)

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


class BoardOwnedError(EhsError):
    """The board refused this driver's claim: it belongs to another driver session."""


class BoardLink:
    """UDP client of one board.

    Parameters
    ----------
    host, port : the board's address.
    key : the rig's 32-byte key (protocol version 2); None: version 1, unauthenticated
        (the insecure mode; say so explicitly).
    silence_timeout : no new frame for this long [s] → :attr:`silent`.
    hello_interval : period of claims (version 1: HELLOs) while silent [s].
    reorder_window : a sequence this far behind the newest is a reboot, not a late frame.
    """

    def __init__(
        self,
        host: str,
        port: int,
        *,
        key: bytes | None,
        silence_timeout: float = 0.05,
        hello_interval: float = 0.1,
        reorder_window: int = 1000,
    ) -> None:
        if not silence_timeout > 0.0 or not hello_interval > 0.0:
            raise ValueError('silence_timeout and hello_interval must be > 0')
        self.address = (host, port)
        self.rig = None if key is None else FrameMac(key)
        self.session: FrameMac | None = None  # version 2: the current session's key
        #: The latest refusal of this link's claim by a board owned by another session.
        self.refused: ClaimRefused | None = None
        self._nonce: bytes | None = None  # the pending claim's
        self._session_boot = 0  # the boot id of the board that accepted the session
        self.silence_timeout = silence_timeout
        self.hello_interval = hello_interval
        self.counters = LinkCounters()
        self._tracker = FrameTracker(self.counters, reorder_window)
        self._sock: socket.socket | None = None
        self._selector: selectors.BaseSelector | None = None
        self._seq = 0
        self._was_silent = True
        self._hello_ns = 0

    # -- lifetime -------------------------------------------------------------------------
    @property
    def last(self) -> SensorFrame | None:
        """The newest new frame (None: none yet)."""
        return self._tracker.last

    @property
    def last_received_ns(self) -> int | None:
        """Host monotonic time when :attr:`last` arrived [ns]."""
        return self._tracker.last_received_ns

    @property
    def intruder(self) -> str | None:
        """``'HOST:PORT'`` of the latest intruder the board reported (None: none)."""
        return self._tracker.intruder

    @property
    def insecure(self) -> bool:
        """Version 1: nothing is authenticated."""
        return self.rig is None

    @property
    def local_address(self) -> str | None:
        """``'HOST:PORT'`` this link sends from, as the board sees it on a direct link
        (None: not open)."""
        if self._sock is None:
            return None
        host, port = self._sock.getsockname()[:2]
        return f'{host}:{port}'

    def open(self) -> None:
        """Open the socket and claim the board (version 1: send a HELLO)."""
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.connect(self.address)  # only the board's datagrams are received
        sock.setblocking(False)
        self._sock = sock
        self._selector = selectors.DefaultSelector()
        self._selector.register(sock, selectors.EVENT_READ)
        self.send_hello()

    def claim(self, timeout: float) -> bool:
        """Open (if not yet) and wait up to ``timeout`` [s] for the board's answer to the
        claim: True once the board is this link's (version 1: at once), False when nothing
        answered (claims go on while the link is silent). Raises :class:`BoardOwnedError` when
        the board refused it for another owner."""
        if self._sock is None:
            self.open()
        deadline = time.monotonic() + timeout
        assert self._selector is not None
        while self.session is None and self.rig is not None:
            self._drain()
            if self.refused is not None:
                raise BoardOwnedError(self.owned_message())
            left = deadline - time.monotonic()
            if left <= 0.0:
                return False
            self._selector.select(min(left, self.hello_interval))
            self._watch_silence()
        return True

    def owned_message(self) -> str:
        """What a refusal by another owner means, in one line."""
        r = self.refused
        host, port = self.address
        if r is None:
            return f'board udp://{host}:{port} is not owned by another driver'
        why = ' and '.join(
            text
            for bit, text in ((Refusal.ARMED, 'armed'), (Refusal.OWNER_LIVE, 'live'))
            if bit in r.reasons
        )
        return (
            f'board udp://{host}:{port} is owned by {r.owner} ({why or "owned"}): '
            'refusing to take it over (stop that driver, or wait until it has released the '
            'board or been silent for the board watchdog time)'
        )

    def release(self) -> None:
        """Give the board up (a clean stop, after the safe state): version 2 sends a release
        under the session key; the board forgets this session and may be claimed at once."""
        if self.session is None or self._sock is None:
            return
        self._seq = seq_add(self._seq, 1)
        data = encode_release(Release(self._session_boot, self._seq), self.session)
        self.session = None
        if self._send(data):
            self.counters.releases_sent += 1

    def close(self) -> None:
        if self._selector is not None:
            self._selector.close()
            self._selector = None
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def __enter__(self) -> BoardLink:
        if self._sock is None:  # a link opened by claim() stays as it is
            self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- sending --------------------------------------------------------------------------
    def _send(self, data: bytes) -> bool:
        if self._sock is None:
            raise RuntimeError('link is not open')
        try:
            self._sock.send(data)
            return True
        except OSError:
            self.counters.send_errors += 1
            return False

    def send_hello(self) -> None:
        """Claim the board (version 1: a HELLO; neither is ever a command). A claim keeps
        its nonce until the board answers it."""
        self._hello_ns = time.monotonic_ns()
        if self.rig is None:
            data = encode_command(CommandFrame(HELLO_BOOT_ID, 0, 0, 0, False))
        else:
            if self._nonce is None:
                self._nonce = secrets.token_bytes(NONCE_SIZE)
            data = encode_claim(Claim(self._nonce), self.rig)
        if self._send(data):
            self.counters.hellos_sent += 1

    def send_command(self, dac: int, arm: bool, boot_id: int, answers_seq: int) -> CommandFrame:
        """Send a command answering sample ``answers_seq`` of boot ``boot_id``; returns it
        (version 2 without a session: not sent, counted ``commands_unsent``)."""
        self._seq = seq_add(self._seq, 1)
        cmd = CommandFrame(boot_id, self._seq, answers_seq, int(dac), bool(arm))
        if self.rig is not None and self.session is None:
            self.counters.commands_unsent += 1
        elif self._send(encode_command(cmd, self.session)):
            self.counters.commands_sent += 1
        return cmd

    # -- receiving ------------------------------------------------------------------------
    @property
    def silent(self) -> bool:
        """No new frame for ``silence_timeout`` (or none yet)."""
        if self.last_received_ns is None:
            return True
        return time.monotonic_ns() - self.last_received_ns > self.silence_timeout * 1e9

    def poll(self, timeout: float) -> SensorFrame | None:
        """The newest new sensor frame, waiting up to ``timeout`` [s] for one; else None
        (the older new ones are counted as superseded)."""
        frames = self.poll_all(timeout)
        if not frames:
            return None
        self.counters.superseded += len(frames) - 1
        return frames[-1]

    def poll_all(self, timeout: float) -> list[SensorFrame]:
        """Every new sensor frame, oldest first, waiting up to ``timeout`` [s] for the
        first; none is counted as superseded (the caller sees them all)."""
        if self._selector is None:
            raise RuntimeError('link is not open')
        deadline = time.monotonic_ns() + round(max(0.0, timeout) * 1e9)
        frames: list[SensorFrame] = []
        while True:
            frames += self._drain()
            now = time.monotonic_ns()
            if frames or now >= deadline:
                break
            self._selector.select((deadline - now) / 1e9)
        self._watch_silence()
        return frames

    def serve(
        self,
        answer: Answer | None,
        timeout: float,
        until: Callable[[SensorFrame], bool] | None = None,
    ) -> list[SensorFrame]:
        """Answer every new frame with ``answer(frame)`` for ``timeout`` [s], or until a
        frame satisfies ``until`` (that frame is the last one returned and is not answered);
        returns the frames seen. With ``until`` given, not meeting it is a TimeoutError."""
        frames: list[SensorFrame] = []
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            f = self.poll(min(0.01, max(0.0, end - time.monotonic())))
            if f is None:
                continue
            frames.append(f)
            if until is not None and until(f):
                return frames
            if answer is not None and (cmd := answer(f)) is not None:
                self.send_command(cmd[0], cmd[1], f.boot_id, f.seq)
        if until is not None:
            raise TimeoutError(f'no sensor frame met the condition within {timeout} s')
        return frames

    def _watch_silence(self) -> None:
        silent = self.silent
        if silent and not self._was_silent and self.last is not None:
            self.counters.silences += 1
        self._was_silent = silent
        if silent and time.monotonic_ns() - self._hello_ns > self.hello_interval * 1e9:
            self.send_hello()

    def _drain(self) -> list[SensorFrame]:
        assert self._sock is not None
        out: list[SensorFrame] = []
        while True:
            try:
                data = self._sock.recv(2048)
            except (BlockingIOError, InterruptedError):
                return out
            except ConnectionRefusedError:
                self.counters.unreachable += 1
                continue
            self.counters.datagrams += 1
            frame: SensorFrame | ClaimAccepted | ClaimRefused | Rejected
            if self.rig is None:
                frame = decode_sensor(data)
            else:
                frame = decode_board_frame(data, self.rig, self.session)
            if isinstance(frame, SensorFrame):
                if self._tracker.accept(frame):
                    out.append(frame)
            elif isinstance(frame, Rejected):
                name = f'rejected_{frame.reason.value}'
                setattr(self.counters, name, getattr(self.counters, name) + 1)
            else:
                self._on_reply(frame)

    def _on_reply(self, reply: ClaimAccepted | ClaimRefused) -> None:
        """The board's answer to a claim; one to another nonce than the pending claim's (an
        old answer, a replay) changes nothing."""
        assert self.rig is not None
        if self._nonce is None or reply.driver_nonce != self._nonce:
            return
        if isinstance(reply, ClaimAccepted):
            self.session = FrameMac.session(self.rig.key, self._nonce, reply.board_nonce)
            self._session_boot = reply.boot_id
            self._nonce = None
            self.refused = None
            self.counters.claims_accepted += 1
        elif Refusal.SAME_PEER in reply.reasons:
            self.counters.claims_deferred += 1  # the board still holds our session
        else:
            self.refused = reply
            self.counters.claims_refused += 1
