# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The composed process's loop messages for the recorder, a batch every few milliseconds.

Why (docs/realtime.md item 16, docs/performance.md): a raw ``publish`` with a reader in
another process is far dearer to the publishing process than one with no reader (Fast DDS
copies the sample, wakes the reader and keeps the GIL meanwhile). The recorder reads every
loop topic, so the composed control process spent a large part of each period publishing
for it, and the recorder a take and a wake-up per message. With the feed the process publishes
every loop message it sends on ``record_feed`` as well, in one ``std_msgs/UInt8MultiArray``
per :data:`FEED_PERIOD` (after the sample's command, as the held DDS publications), and the
recorder takes those topics from the feed instead of subscribing to them: their own DDS
publications then have no reader from the recorder. The bag is the same: the
recorder records each message under its own topic, with its own stamp.

A node's loop publications are :class:`~ehs_runtime.intra_process.RawPublication`
objects; :class:`RecordFeed` tees each one's DDS send, so the feed holds exactly what went to
DDS, in the order it went (the in-process bus holds a sample's publications until its
command has left; the feed receives them when they go). ROS-free except for the ``send``
callable it is given (the feed publisher's ``publish_raw``).

Wire format of ``record_feed`` (plain little-endian CDR of ``std_msgs/msg/UInt8MultiArray``
with an empty layout; ``data`` is the batch)::

    b'EHF1'                                   magic and format version
    u8 topic count, then per topic: u16 length, the fully qualified name (UTF-8)
    u32 entry count, then per entry: u8 topic index, u32 length, the message's CDR bytes

All integers little-endian. :func:`encode_batch` writes it, :func:`decode_batch` reads it
and raises :class:`~ehs_runtime.wire.MalformedMessageError` on anything else.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable, Sequence
from typing import Any

from ehs_runtime.wire import MalformedMessageError

__all__ = [
    'FEED_PERIOD',
    'FEED_TYPE',
    'RecordFeed',
    'decode_batch',
    'encode_batch',
]

#: The feed's message type.
FEED_TYPE = 'std_msgs/msg/UInt8MultiArray'
#: How long [s] the feed collects messages before it publishes them (10 samples at 1 kHz):
#: long enough that its one publication is a small part of the loop's time per sample,
#: short enough that the recorder and a hosted live view stay within 10 ms of the loop.
FEED_PERIOD = 0.01
#: A batch is sent early once it holds this many bytes (a burst must not make one huge).
FEED_MAX_BYTES = 256 * 1024

_MAGIC = b'EHF1'
_CDR_HEAD = struct.Struct('<4sIII')  # encapsulation, layout.dim count, data_offset, data count
_CDR_LE = b'\x00\x01\x00\x00'
_NAME = struct.Struct('<H')
_COUNT = struct.Struct('<I')
_ENTRY = struct.Struct('<BI')


def encode_batch(topics: Sequence[str], entries: Sequence[tuple[int, bytes]]) -> bytes:
    """The serialized ``UInt8MultiArray`` of one batch: ``entries`` are ``(index into
    topics, CDR bytes)`` in publication order."""
    if len(topics) > 255:
        raise ValueError(f'a feed carries at most 255 topics, not {len(topics)}')
    parts = [_MAGIC, bytes((len(topics),))]
    for name in topics:
        encoded = name.encode()
        parts += (_NAME.pack(len(encoded)), encoded)
    parts.append(_COUNT.pack(len(entries)))
    pack = _ENTRY.pack
    for index, buf in entries:
        parts += (pack(index, len(buf)), buf)
    data = b''.join(parts)
    return _CDR_HEAD.pack(_CDR_LE, 0, 0, len(data)) + data


def decode_batch(buf: bytes) -> list[tuple[str, bytes]]:
    """``(topic, CDR bytes)`` of every message of a serialized batch, in order."""
    n = len(buf)
    if n < _CDR_HEAD.size:
        raise MalformedMessageError(f'record_feed message of {n} bytes')
    head, dims, _offset, size = _CDR_HEAD.unpack_from(buf, 0)
    if head[:2] != b'\x00\x01' or dims != 0:
        raise MalformedMessageError('record_feed: not a plain-CDR UInt8MultiArray batch')
    o = _CDR_HEAD.size
    end = o + size
    if end > n or buf[o : o + 4] != _MAGIC:
        raise MalformedMessageError('record_feed: not a batch of format EHF1')
    try:
        o += 4
        count = buf[o]
        o += 1
        topics = []
        for _ in range(count):
            (length,) = _NAME.unpack_from(buf, o)
            o += 2
            topics.append(bytes(buf[o : o + length]).decode())
            o += length
        (entries,) = _COUNT.unpack_from(buf, o)
        o += 4
        out = []
        unpack = _ENTRY.unpack_from
        for _ in range(entries):
            index, length = unpack(buf, o)
            o += 5
            if o + length > end:
                raise MalformedMessageError('record_feed: an entry runs past the batch')
            out.append((topics[index], bytes(buf[o : o + length])))
            o += length
    except (struct.error, IndexError, UnicodeDecodeError) as exc:
        raise MalformedMessageError(f'record_feed: truncated or corrupt batch ({exc})') from None
    if o != end:
        raise MalformedMessageError(f'record_feed: {end - o} bytes after the last entry')
    return out


class RecordFeed:
    """Collects what ``publications`` send to DDS and publishes it through ``send`` in
    batches (:func:`encode_batch`), every ``period`` [s] at most (:meth:`tick`) and on
    :meth:`flush`.

    Build it after the nodes and before an
    :class:`~ehs_runtime.intra_process.IntraProcessBus` (which keeps each publication's
    DDS send as it finds it).

    Attributes
    ----------
    topics : the fed topics (fully qualified), in index order.
    messages : messages published in batches so far.
    batches : batches published so far.
    """

    def __init__(
        self,
        publications: Sequence[Any],
        send: Callable[[bytes], None],
        period: float = FEED_PERIOD,
    ) -> None:
        topics: list[str] = []
        for p in publications:
            if p.topic not in topics:
                topics.append(p.topic)
        self.topics = tuple(topics)
        self._send = send
        self._period_ns = int(period * 1e9)
        self._entries: list[tuple[int, bytes]] = []
        self._bytes = 0
        self._next_ns = 0
        self.messages = 0
        self.batches = 0
        for p in publications:
            p.tee(self._collector(self.topics.index(p.topic)))

    def _collector(self, index: int) -> Callable[[bytes], None]:
        append = self._entries.append

        def collect(buf: bytes) -> None:
            append((index, buf))
            self._bytes += len(buf)
            if self._bytes >= FEED_MAX_BYTES:
                self.flush()

        return collect

    @property
    def pending(self) -> int:
        """Messages waiting for the next batch."""
        return len(self._entries)

    def tick(self, now_ns: int | None = None) -> bool:
        """Publish the waiting messages if ``period`` has passed since the last batch;
        whether a batch went out."""
        if not self._entries:
            return False
        now = time.monotonic_ns() if now_ns is None else now_ns
        if now < self._next_ns:
            return False
        self.flush()
        self._next_ns = now + self._period_ns
        return True

    def flush(self) -> None:
        """Publish the waiting messages now (at exit: before the readers are waited for)."""
        entries = self._entries
        if not entries:
            return
        batch = encode_batch(self.topics, entries)
        self.messages += len(entries)
        self.batches += 1
        entries.clear()
        self._bytes = 0
        self._send(batch)
