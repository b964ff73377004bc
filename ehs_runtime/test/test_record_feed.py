# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""record_feed: the batch format byte for byte, its CDR envelope, and what the feed sends.

The expected bytes are written out from the format in the module docstring, not produced by
the encoder; the envelope is checked by rclpy's own deserialization of the message type.
"""

from __future__ import annotations

import struct
from types import SimpleNamespace

import pytest

from ehs_runtime.intra_process import RawPublication
from ehs_runtime.record_feed import (
    FEED_MAX_BYTES,
    RecordFeed,
    decode_batch,
    encode_batch,
)
from ehs_runtime.wire import MalformedMessageError

TOPICS = ('/ehs/encoder', '/ehs/valve/command')


def _publication(topic: str, sent: list[tuple[str, bytes]]) -> RawPublication:
    """A RawPublication over a stand-in publisher whose DDS send appends to ``sent``."""
    publisher = SimpleNamespace(
        topic_name=topic,
        handle=SimpleNamespace(publish_raw=lambda buf: sent.append((topic, buf))),
        get_subscription_count=lambda: 0,
    )
    return RawPublication(publisher)


def test_a_batch_is_the_documented_bytes():
    data = encode_batch(TOPICS, [(0, b'\x00\x01\x00\x00AB'), (1, b'C')])
    payload = (
        b'EHF1'
        + bytes([2])
        + struct.pack('<H', 12)
        + b'/ehs/encoder'
        + struct.pack('<H', 18)
        + b'/ehs/valve/command'
        + struct.pack('<I', 2)
        + bytes([0])
        + struct.pack('<I', 6)
        + b'\x00\x01\x00\x00AB'
        + bytes([1])
        + struct.pack('<I', 1)
        + b'C'
    )
    # plain little-endian CDR of std_msgs/UInt8MultiArray: no dims, data_offset 0, data
    assert data == b'\x00\x01\x00\x00' + struct.pack('<III', 0, 0, len(payload)) + payload
    assert decode_batch(data) == [(TOPICS[0], b'\x00\x01\x00\x00AB'), (TOPICS[1], b'C')]


def test_the_envelope_is_a_uint8_multi_array_to_rclpy():
    serialization = pytest.importorskip('rclpy.serialization')
    from std_msgs.msg import UInt8MultiArray

    data = encode_batch(TOPICS, [(1, b'xyz')])
    msg = serialization.deserialize_message(data, UInt8MultiArray)
    assert list(msg.layout.dim) == []
    assert msg.layout.data_offset == 0
    assert bytes(msg.data) == data[16:]
    assert serialization.serialize_message(msg) == data


@pytest.mark.parametrize(
    'mangle',
    [
        lambda d: d[:10],  # shorter than the CDR head
        lambda d: d[:-1],  # data count larger than the buffer
        lambda d: d[:16] + b'XXXX' + d[20:],  # not EHF1
        lambda d: b'\x00\x00' + d[2:],  # big-endian encapsulation
        lambda d: d[:-10] + struct.pack('<I', 100) + d[-6:],  # an entry longer than the batch
    ],
    ids=['short', 'truncated', 'magic', 'endianness', 'entry'],
)
def test_a_malformed_batch_raises(mangle):
    data = encode_batch(TOPICS, [(0, b'abcdef')])
    with pytest.raises(MalformedMessageError):
        decode_batch(mangle(data))


def test_trailing_bytes_are_refused():
    data = encode_batch(TOPICS, [(0, b'abc')])
    payload = data[16:] + b'!'
    with pytest.raises(MalformedMessageError, match='after the last entry'):
        decode_batch(data[:4] + struct.pack('<III', 0, 0, len(payload)) + payload)


def test_the_feed_sends_what_went_to_dds_in_order_once_the_period_passed():
    dds: list[tuple[str, bytes]] = []
    batches: list[bytes] = []
    encoder, command = (_publication(t, dds) for t in TOPICS)
    feed = RecordFeed([encoder, command], batches.append, period=0.01)
    assert feed.topics == TOPICS

    encoder(b'e0')
    command(b'c0')
    assert dds == [(TOPICS[0], b'e0'), (TOPICS[1], b'c0')]  # DDS unchanged, at once
    assert feed.tick(now_ns=1_000_000_000)  # the first batch goes at the first tick
    assert decode_batch(batches[0]) == [(TOPICS[0], b'e0'), (TOPICS[1], b'c0')]

    encoder(b'e1')
    assert not feed.tick(now_ns=1_009_999_999)  # 10 ms not over yet
    command(b'c1')
    assert feed.tick(now_ns=1_010_000_000)
    assert decode_batch(batches[1]) == [(TOPICS[0], b'e1'), (TOPICS[1], b'c1')]
    assert not feed.tick(now_ns=2_000_000_000)  # nothing waiting: nothing sent
    encoder(b'e2')
    feed.flush()  # at exit, whatever the time
    assert decode_batch(batches[2]) == [(TOPICS[0], b'e2')]
    assert (feed.batches, feed.messages, feed.pending) == (3, 5, 0)


def test_a_routed_publication_feeds_what_the_bus_finally_sends():
    dds: list[tuple[str, bytes]] = []
    batches: list[bytes] = []
    command = _publication(TOPICS[1], dds)
    feed = RecordFeed([command], batches.append)
    held: list[bytes] = []
    send_dds = command.send_dds  # what a bus keeps when it routes the topic
    command.route(held.append, readers=1)
    command(b'c0')
    assert (dds, feed.pending) == ([], 0)  # held: neither DDS nor the feed has it yet
    for buf in held:
        send_dds(buf)
    assert dds == [(TOPICS[1], b'c0')]
    feed.flush()
    assert decode_batch(batches[0]) == [(TOPICS[1], b'c0')]


def test_a_burst_is_sent_before_it_grows_past_the_byte_limit():
    batches: list[bytes] = []
    encoder = _publication(TOPICS[0], [])
    feed = RecordFeed([encoder], batches.append)
    chunk = bytes(1000)
    sent = FEED_MAX_BYTES // len(chunk) + 1
    for _ in range(sent):
        encoder(chunk)
    assert len(batches) == 1
    assert len(decode_batch(batches[0])) == sent
    assert feed.pending == 0
