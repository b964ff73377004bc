# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The driver's side of the UDP link to the I/O board (ROS-free).

:class:`BoardLink` sends command frames and receives sensor frames. It hands out only *new*
sensor frames of the current boot, newest first; everything else is counted in
:class:`LinkCounters` and dropped, so no lost, duplicated, reordered or corrupt frame, no
frame of a previous boot, can ever be answered with a command:

- undecodable datagrams: by reason (length, magic, version, CRC);
- same sequence again: ``duplicates``; an older one: ``reordered`` (if it was counted lost
  before, it is taken off ``lost``: it was late, not lost);
- a gap in the sequence: ``lost`` (the missing ones);
- a new boot id, a sequence far behind (more than ``reorder_window``) or a newer sequence
  with an older board time: ``reboots`` (the board restarted; tracking starts over); a late
  frame of a boot already left behind: ``stale_boot`` (it does not switch back);
- several new frames waiting at once: all but the newest are ``superseded``;
- no frame for ``silence_timeout``: :attr:`BoardLink.silent`, ``silences`` counts the
  transitions; a HELLO is sent every ``hello_interval`` while silent, so the board (which
  forgets its peer when it reboots) finds the driver again.

Sequence arithmetic is :func:`~ehs_hardware.board.protocol.seq_diff` (wrap-around safe).
"""

from __future__ import annotations

import selectors
import socket
import time
from collections import OrderedDict, deque
from collections.abc import Callable
from dataclasses import asdict, dataclass

from ehs_hardware.board.protocol import (
    COUNTER_MODULUS,
    HELLO_BOOT_ID,
    CommandFrame,
    Rejected,
    SensorFrame,
    decode_sensor,
    encode_command,
    seq_add,
    seq_diff,
)

__all__ = ['Answer', 'BoardLink', 'LinkCounters']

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
    duplicates: int = 0
    reordered: int = 0
    lost: int = 0
    superseded: int = 0
    reboots: int = 0
    stale_boot: int = 0
    silences: int = 0
    unreachable: int = 0  # ICMP port unreachable: nothing listens at the board's address
    commands_sent: int = 0
    hellos_sent: int = 0
    send_errors: int = 0
    board_commands_rejected: int = 0  # the board's own counter, summed over boots

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


class BoardLink:
    """UDP client of one board.

    Parameters
    ----------
    host, port : the board's address.
    silence_timeout : no new frame for this long [s] → :attr:`silent`.
    hello_interval : period of HELLOs while silent [s].
    reorder_window : a sequence this far behind the newest is a reboot, not a late frame.
    """

    def __init__(
        self,
        host: str,
        port: int,
        *,
        silence_timeout: float = 0.05,
        hello_interval: float = 0.1,
        reorder_window: int = 1000,
    ) -> None:
        if not silence_timeout > 0.0 or not hello_interval > 0.0:
            raise ValueError('silence_timeout and hello_interval must be > 0')
        self.address = (host, port)
        self.silence_timeout = silence_timeout
        self.hello_interval = hello_interval
        self.reorder_window = reorder_window
        self.counters = LinkCounters()
        self.last: SensorFrame | None = None
        self.last_received_ns: int | None = None  # host monotonic time of the last new frame
        self._sock: socket.socket | None = None
        self._selector: selectors.BaseSelector | None = None
        self._missing: OrderedDict[int, None] = OrderedDict()
        self._retired: deque[int] = deque(maxlen=8)  # boot ids left behind
        self._seq = 0
        self._was_silent = True
        self._hello_ns = 0

    # -- lifetime -------------------------------------------------------------------------
    def open(self) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.connect(self.address)  # only the board's datagrams are received
        sock.setblocking(False)
        self._sock = sock
        self._selector = selectors.DefaultSelector()
        self._selector.register(sock, selectors.EVENT_READ)
        self.send_hello()

    def close(self) -> None:
        if self._selector is not None:
            self._selector.close()
            self._selector = None
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def __enter__(self) -> BoardLink:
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
        """Register this driver as the board's peer (a HELLO is never a command)."""
        self._hello_ns = time.monotonic_ns()
        if self._send(encode_command(CommandFrame(HELLO_BOOT_ID, 0, 0, 0, False))):
            self.counters.hellos_sent += 1

    def send_command(self, dac: int, arm: bool, boot_id: int, answers_seq: int) -> CommandFrame:
        """Send a command answering sample ``answers_seq`` of boot ``boot_id``; returns it."""
        self._seq = seq_add(self._seq, 1)
        cmd = CommandFrame(boot_id, self._seq, answers_seq, int(dac), bool(arm))
        if self._send(encode_command(cmd)):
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
        """The newest new sensor frame, waiting up to ``timeout`` [s] for one; else None."""
        if self._selector is None:
            raise RuntimeError('link is not open')
        deadline = time.monotonic_ns() + round(max(0.0, timeout) * 1e9)
        newest: SensorFrame | None = None
        while True:
            for frame in self._drain():
                if newest is not None:
                    self.counters.superseded += 1
                newest = frame
            now = time.monotonic_ns()
            if newest is not None or now >= deadline:
                break
            self._selector.select((deadline - now) / 1e9)
        self._watch_silence()
        return newest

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
            frame = decode_sensor(data)
            if isinstance(frame, Rejected):
                name = f'rejected_{frame.reason.value}'
                setattr(self.counters, name, getattr(self.counters, name) + 1)
                continue
            if self._accept(frame):
                out.append(frame)

    def _accept(self, f: SensorFrame) -> bool:
        c = self.counters
        last = self.last
        if last is not None and f.boot_id == last.boot_id:
            d = seq_diff(f.seq, last.seq)
            if d == 0:
                c.duplicates += 1
                return False
            if -self.reorder_window <= d < 0:
                c.reordered += 1
                if self._missing.pop(f.seq, 'absent') is None:
                    c.lost -= 1
                return False
            if d > 0 and f.board_time_us > last.board_time_us:
                self._note_gap(last.seq, d)
                self._note_board_counters(f, last)
                return self._take(f)
        if last is not None:
            if f.boot_id != last.boot_id and f.boot_id in self._retired:
                c.stale_boot += 1
                return False
            c.reboots += 1  # new boot id, sequence reset or board time gone back
            if f.boot_id != last.boot_id:
                self._retired.append(last.boot_id)
            self._missing.clear()
        self._note_board_counters(f, None)
        return self._take(f)

    def _take(self, f: SensorFrame) -> bool:
        self.last = f
        self.last_received_ns = time.monotonic_ns()
        self.counters.frames += 1
        return True

    def _note_gap(self, last_seq: int, d: int) -> None:
        if d <= 1:
            return
        self.counters.lost += d - 1
        for i in range(1, min(d, self.reorder_window + 1)):
            self._missing[seq_add(last_seq, i)] = None
        while len(self._missing) > self.reorder_window:
            self._missing.popitem(last=False)

    def _note_board_counters(self, f: SensorFrame, last: SensorFrame | None) -> None:
        if last is not None:
            delta = (f.commands_rejected - last.commands_rejected) % COUNTER_MODULUS
            self.counters.board_commands_rejected += delta
        else:
            self.counters.board_commands_rejected += f.commands_rejected
