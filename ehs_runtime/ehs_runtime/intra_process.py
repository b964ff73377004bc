# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""In-process delivery of the loop topics between composed nodes, DDS after the sample.

What rclcpp's intra-process communication does for C++ components, for the raw loop
messages of the composed container (``ehs_launch --compose``, docs/realtime.md): a message
that a node of the process publishes on a topic that another node of the process takes is
handed to that node's callback directly, in publication order, and the DDS publication
(for the recorder, the monitor, the live view and any tool) is held back until the sample
has gone through the whole pipeline. In a real-time run the valve command is thus written
to the board before any of the sample's eight messages is serialised into DDS: the
sensor-to-valve latency is the cores' time, not the middleware's.

Why (docs/realtime.md item 13, docs/performance.md): a raw ``publish`` to a DDS reader, even
one in the same process, is far dearer than to none (Fast DDS copies into its history and wakes
the reader's wait set), and each ``take`` adds to it. A reader that is never taken is no way
out: its history fills, and each publication then gets dearer still. So the bus takes the
routed topics' DDS subscriptions of the nodes out of the graph (``destroy_subscription``) and
hands their callbacks the messages itself; the publishers stay, for the other processes. The
graph differs from the separate processes' only there: ``ehs_launch``'s monitor expects no DDS
reader of a topic from a node composed beside its publisher (``Monitor(composed=...)``, with
:data:`~ehs_runtime.contract.LOOP_PUBLISHER`), and :meth:`RawPublication.subscription_count`
counts the in-process readers too. A message that another *process* publishes on a routed topic
is not taken (a second source of a loop topic is a misconfiguration in any form).

A node publishes through a :class:`RawPublication` (``raw_publication(node, publisher)``),
which is the publisher's ``publish_raw`` until an :class:`IntraProcessBus` routes it. As
rclcpp hands a composed node the message rather than its serialization, a message published
with :meth:`RawPublication.message` (an encoder of :mod:`ehs_runtime.wire` and its values)
reaches each in-process callback that decodes it with the encoder's reader (a
:class:`~ehs_runtime.wire.Decoded`) as its fields, not as bytes to read again: the encoder
checked once that the two agree bit for bit. The bytes still go to DDS and the record feed.
The bus is ROS-light: it touches only the rclpy objects the nodes give it.
"""

from __future__ import annotations

import time
import weakref
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

__all__ = ['IntraProcessBus', 'RawPublication', 'publications_of', 'raw_publication']

Deliver = Callable[[bytes], Any]
#: ``send(buf, reader, fields)``: a message, the reader that decodes it and its fields.
SendFields = Callable[[bytes, Any, Any], None]
#: An in-process reader: its callback, and the callback's reader and fields callback (both
#: None unless it is a :class:`~ehs_runtime.wire.Decoded`).
Reader = tuple[Deliver, Any, Any]

#: The publications each node made with :func:`raw_publication` (the bus finds them here).
_PUBLICATIONS: weakref.WeakKeyDictionary[Any, list[RawPublication]] = weakref.WeakKeyDictionary()


class RawPublication:
    """A node's raw publication on one topic: call it with the serialized message.

    Attributes
    ----------
    publisher : the rclpy publisher.
    topic : its fully qualified topic name.
    """

    __slots__ = (
        '_send', '_send_fields', 'also', 'in_process_readers', 'off_path', 'publisher',
        'send_dds', 'topic',
    )  # fmt: skip

    def __init__(self, publisher: Any, off_path: bool = False) -> None:
        self.publisher = publisher
        #: A tool's publication that no loop node reads: a bus holds it until after the
        #: write even without readers in the process (:class:`IntraProcessBus`).
        self.off_path = off_path
        self.topic: str = publisher.topic_name
        self.send_dds: Deliver = publisher.handle.publish_raw
        self._send: Deliver = self.send_dds
        #: What :meth:`tee` added to each DDS send (None: nothing): it gets every message,
        #: also those whose DDS publication a busy loop skips (:meth:`IntraProcessBus.flush`).
        self.also: Deliver | None = None
        self.in_process_readers = 0
        #: The bus's send of a message with its fields (None: not routed to a reader here).
        self._send_fields: SendFields | None = None

    def __call__(self, buf: bytes) -> None:
        self._send(buf)

    def message(self, encoder: Any, t_ns: int, *values: float) -> bytes:
        """Publish ``encoder.encode(t_ns, *values)`` (returned); the in-process readers that
        decode it with ``encoder.reader`` get ``encoder.fields(t_ns, *values)`` instead."""
        buf: bytes = encoder.encode(t_ns, *values)
        send_fields = self._send_fields
        if send_fields is None:
            self._send(buf)
        elif encoder.fast_fields:
            send_fields(buf, encoder.reader, encoder.fields(t_ns, *values))
        else:  # the encoder's fields are its reader's: read these bytes, not new ones
            send_fields(buf, encoder.reader, encoder.reader(buf))
        return buf

    def tee(self, also: Deliver) -> None:
        """Hand every DDS send to ``also`` as well, after it (a
        :class:`~ehs_runtime.record_feed.RecordFeed`). Before any :meth:`route`: the
        bus keeps the DDS send it finds."""
        send = self.send_dds

        def both(buf: bytes) -> None:
            send(buf)
            also(buf)

        self.also = also
        self.send_dds = both
        if self._send is send:
            self._send = both

    def route(self, send: Deliver, readers: int, send_fields: SendFields | None = None) -> None:
        """Send through ``send`` (the bus) to ``readers`` callbacks in the process; a message
        with its fields through ``send_fields``."""
        self._send = send
        self._send_fields = send_fields
        self.in_process_readers = readers

    def subscription_count(self) -> int:
        """The topic's readers: DDS subscriptions and the bus's callbacks."""
        return int(self.publisher.get_subscription_count()) + self.in_process_readers


def raw_publication(node: Any, publisher: Any, off_path: bool = False) -> RawPublication:
    """The :class:`RawPublication` of ``node``'s ``publisher`` (registered for a bus);
    ``off_path``: see :attr:`RawPublication.off_path`."""
    publication = RawPublication(publisher, off_path)
    _PUBLICATIONS.setdefault(node, []).append(publication)
    return publication


def publications_of(nodes: Sequence[Any]) -> list[RawPublication]:
    """Every :class:`RawPublication` that ``nodes`` made, in node order."""
    return [p for n in nodes for p in _PUBLICATIONS.get(n, ())]


class IntraProcessBus:
    """Routes the topics that ``nodes`` both publish and take (raw) through the process.

    Built after the nodes, before their spin loop (:class:`~ehs_runtime.spinner.
    Spinner` ``bus=``); it destroys the DDS subscriptions it stands in for. While
    :attr:`holding` (the spin loop sets it around the callbacks it runs) a routed
    publication is queued for the nodes of the process and its DDS publication is held until
    :meth:`flush`; outside the spin loop (a node's ``safe_state()`` at exit) the DDS
    publication goes out at once.

    Attributes
    ----------
    topics : the routed topics (fully qualified).
    delivered : messages handed to a callback here.
    holding : whether DDS publications are held (set by the spin loop).
    """

    def __init__(self, nodes: Sequence[Any]) -> None:
        publications = publications_of(nodes)
        produced = {p.topic for p in publications}
        callbacks: dict[str, list[Reader]] = {}
        for node in nodes:
            for sub in list(node.subscriptions):
                if sub.raw and sub.topic_name in produced and not _with_info(sub):
                    callbacks.setdefault(sub.topic_name, []).append(_reader(sub.callback))
                    node.destroy_subscription(sub)
        self.topics = tuple(sorted(callbacks))
        self._queue: deque[tuple[tuple[Reader, ...], bytes, Any, Any]] = deque()
        self._held: list[tuple[RawPublication, bytes]] = []
        self.holding = False
        self.delivered = 0
        #: DDS publications :meth:`flush` skipped (``skip_dds``).
        self.skipped = 0
        for p in publications:
            if p.topic in callbacks:
                readers = tuple(callbacks[p.topic])
                send, send_fields = self._senders(readers, p)
                # fields only where a reader here takes them (a wire.Decoded)
                decoding = any(read is not None for _callback, read, _on_fields in readers)
                p.route(send, len(readers), send_fields if decoding else None)
            elif p.off_path:
                p.route(self._holder(p), 0)

    def _senders(
        self, readers: tuple[Reader, ...], publication: RawPublication
    ) -> tuple[Deliver, SendFields]:
        """A routed publication's sends, of bytes and of a message with its fields (and
        their reader): queued for ``readers``, the DDS publication held while
        :attr:`holding`."""
        enqueue, hold = self._queue.append, self._held.append
        send_dds = publication.send_dds

        def publish(buf: bytes, reader: Any, fields: Any) -> None:
            enqueue((readers, buf, reader, fields))
            if self.holding:
                hold((publication, buf))
            else:
                send_dds(buf)

        def publish_bytes(buf: bytes) -> None:
            publish(buf, None, None)

        return publish_bytes, publish

    def _holder(self, publication: RawPublication) -> Deliver:
        """An off-path publication's send: held like a routed one, with no reader here."""
        hold = self._held.append
        send_dds = publication.send_dds

        def publish(buf: bytes) -> None:
            if self.holding:
                hold((publication, buf))
            else:
                send_dds(buf)

        return publish

    @property
    def pending(self) -> bool:
        """Whether messages wait for their callbacks."""
        return bool(self._queue)

    def deliver(self, deadline_ns: int) -> int:
        """Hand the queued messages (and those their callbacks publish) to their callbacks,
        in publication order, until none is left or ``deadline_ns`` (``time.monotonic_ns``)
        has passed; the number of callbacks run."""
        queue = self._queue
        ran = 0
        while queue:
            readers, buf, reader, fields = queue.popleft()
            for callback, read, on_fields in readers:
                if reader is not None and read is reader:
                    on_fields(fields)  # a Decoded of the publisher's reader: no decoding
                else:
                    callback(buf)
            ran += len(readers)
            if time.monotonic_ns() >= deadline_ns:
                break
        self.delivered += ran
        return ran

    def flush(self, skip_dds: bool = False) -> None:
        """Send the held DDS publications, in order; with ``skip_dds`` (a loop that is
        late) only to what :meth:`RawPublication.tee` added (the record feed: nothing of
        the record is lost), their DDS publications counted in :attr:`skipped`."""
        held = self._held
        if not held:
            return
        if skip_dds:
            for publication, buf in held:
                if publication.also is not None:
                    publication.also(buf)
            self.skipped += len(held)
        else:
            for publication, buf in held:
                publication.send_dds(buf)
        held.clear()


def _reader(callback: Deliver) -> Reader:
    from ehs_runtime.wire import Decoded

    if isinstance(callback, Decoded):
        return callback, callback.read, callback.on_fields
    return callback, None, None


def _with_info(sub: Any) -> bool:
    from rclpy.subscription import Subscription

    return bool(sub._callback_type is Subscription.CallbackType.WithMessageInfo)
