# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""``ehs_bag_recover``: salvage a bag whose recorder was killed (SIGKILL, power loss).

Such a bag has no ``metadata.yaml`` and its MCAP file stops mid-stream: no summary, no
footer, usually a chunk cut short. This tool reads the file record by record with the
``mcap`` package's stream reader, keeps every complete record (the header, the run's
``ehs_ppc`` metadata record, and every chunk that is complete and whose CRC checks out, with
the schemas, channels and messages inside), stops at the first damaged or missing byte, and
writes what it found as a new, complete bag (:class:`~ehs_workbench.bag.writer.BagWriter`)::

    ehs_bag_recover bags/case1_proposed_20260102-030405
    # -> bags/case1_proposed_20260102-030405_recovered, and a report of what was saved

What can be lost is what the recorder had not yet flushed: at most its ``flush_period`` of
wall time (1 s by default) before the kill. ``custom_data`` gains ``recovered_from``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, cast

from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from ehs_runtime.version import add_version_argument, pipe_safe
from ehs_workbench.bag.errors import BagError, BagFormatError
from ehs_workbench.bag.format import CUSTOM_RECORD, MCAP_PROFILE, qos_from_yaml
from ehs_workbench.bag.reader import bag_mcap_file
from ehs_workbench.bag.writer import BagWriter

__all__ = ['Salvage', 'default_output', 'main', 'recover', 'salvage']

_MAGIC = b'\x89MCAP0\r\n'


@dataclass
class Salvage:
    """What a damaged MCAP file still holds.

    Attributes
    ----------
    path : the MCAP file.
    size : its size [B].
    good_bytes : bytes up to the end of the last complete record.
    complete : the file has its footer (nothing to recover).
    stop_reason : why reading stopped (end of data, a cut record, a bad CRC …).
    profile : the MCAP header's profile.
    custom_data : the ``ehs_ppc`` metadata record (or the ``rosbag2`` record's).
    schemas, channels : by id.
    messages : ``(channel id, log time, publish time, data)`` in file order.
    """

    path: Path
    size: int = 0
    good_bytes: int = 0
    complete: bool = False
    stop_reason: str = ''
    profile: str = ''
    custom_data: dict[str, str] = field(default_factory=dict)
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[tuple[int, int, int, bytes]] = field(default_factory=list)
    chunks: int = 0

    def per_topic(self) -> dict[str, int]:
        counts: dict[str, int] = {c.topic: 0 for c in self.channels.values()}
        for channel_id, *_ in self.messages:
            channel = self.channels.get(channel_id)
            if channel is not None:
                counts[channel.topic] += 1
        return counts


class _CutShortError(McapError):
    """The file ends inside a record."""


class _Exact:
    """The file's bytes for :class:`~mcap.stream_reader.StreamReader`, read exactly.

    A read past the end raises :class:`_CutShortError` (a plain file would return fewer bytes,
    which the mcap record parsers take for a short field); :attr:`pos` is where reading is.
    """

    def __init__(self, data: bytes) -> None:
        self._data = memoryview(data)
        self.pos = 0

    def read(self, n: int = -1) -> bytes:
        end = len(self._data) if n < 0 else self.pos + n
        if end > len(self._data):
            raise _CutShortError(f'record cut short (the file ends at byte {len(self._data)})')
        out = bytes(self._data[self.pos : end])
        self.pos = end
        return out


def salvage(path: str | Path) -> Salvage:
    """Read every complete record of an MCAP file (see the module docstring)."""
    path = bag_mcap_file(path)
    data = path.read_bytes()
    out = Salvage(path=path, size=len(data))
    if data[:8] != _MAGIC:
        raise BagFormatError(f'{path}: not an MCAP file (bad magic)')
    source = _Exact(data)
    out.good_bytes = len(_MAGIC)
    # Chunks are taken whole and checked here, so a damaged one is dropped with all it holds.
    # _Exact has the one method StreamReader calls on a file object (read).
    reader = StreamReader(cast(IO[bytes], source), emit_chunks=True, validate_crcs=True)
    records = iter(reader.records)
    while True:
        try:
            record = next(records)
            chunk = isinstance(record, Chunk)
            items = (
                breakup_chunk(record, validate_crc=True) if isinstance(record, Chunk) else [record]
            )
        except Exception as exc:  # noqa: BLE001 - what damaged bytes raise: mcap, struct, zstd, lz4
            at_end = out.good_bytes == out.size
            out.stop_reason = 'end of data' if at_end else f'after byte {out.good_bytes}: {exc}'
            return out
        out.chunks += chunk
        for item in items:
            _keep(item, out)
        out.good_bytes = source.pos
        if isinstance(record, (DataEnd, Footer)):
            out.complete = True
            out.stop_reason = 'complete file (summary and footer present)'
            return out


def _keep(item: Any, out: Salvage) -> None:
    if isinstance(item, Header):
        out.profile = item.profile
    elif isinstance(item, Schema):
        out.schemas[item.id] = item
    elif isinstance(item, Channel):
        out.channels[item.id] = item
    elif isinstance(item, Message):
        out.messages.append((item.channel_id, item.log_time, item.publish_time, item.data))
    elif isinstance(item, Metadata):
        if item.name == CUSTOM_RECORD or (item.name == 'rosbag2' and not out.custom_data):
            out.custom_data.update(_custom_of(item))


def _custom_of(record: Metadata) -> dict[str, str]:
    if record.name == CUSTOM_RECORD:
        return dict(record.metadata)
    import yaml

    try:
        info = yaml.safe_load(record.metadata.get('serialized_metadata', '')) or {}
        return {str(k): str(v) for k, v in (info.get('custom_data') or {}).items()}
    except yaml.YAMLError:
        return {}


def default_output(source: str | Path, found: Salvage) -> Path:
    """``<bag>_recovered`` beside the bag folder."""
    bag_dir = Path(source) if Path(source).is_dir() else found.path.parent
    return bag_dir.with_name(bag_dir.name + '_recovered')


def recover(
    source: str | Path, output: str | Path | None = None, found: Salvage | None = None
) -> tuple[Salvage, dict[str, Any]]:
    """Salvage ``source`` (a bag folder or MCAP file) into the new bag ``output``.

    ``found``: a :func:`salvage` of ``source`` already made. Returns the
    :class:`Salvage` and the new bag's information. Messages whose channel or schema was
    lost are dropped (a channel is written before its first message, so this only happens
    to a file damaged in the middle).
    """
    found = found or salvage(source)
    if found.profile and found.profile != MCAP_PROFILE:
        raise BagFormatError(f'{found.path}: MCAP profile {found.profile!r}, not a ROS 2 bag')
    target = Path(output) if output else default_output(source, found)
    custom = dict(found.custom_data)
    custom['recovered_from'] = str(found.path)
    custom['recovered_bytes'] = f'{found.good_bytes} of {found.size}'
    with BagWriter(target, custom_data=custom) as bag:
        ids: dict[int, int] = {}
        for channel in sorted(found.channels.values(), key=lambda c: c.id):
            schema = found.schemas.get(channel.schema_id)
            if schema is None:
                continue
            meta = channel.metadata
            try:
                offered = qos_from_yaml(meta.get('offered_qos_profiles', ''))
            except ValueError:
                offered = []  # a damaged QoS text: the topic is kept without it
            ids[channel.id] = bag.add_topic(
                channel.topic,
                schema.name,
                offered,
                type_hash=meta.get('topic_type_hash', ''),
                msgdef=schema.data.decode(),
            )
        bag.write_many(
            (log_time, ids[channel_id], data)
            for channel_id, log_time, _pub, data in sorted(found.messages, key=lambda m: m[1])
            if channel_id in ids
        )
    return found, bag.info()


def _report(found: Salvage, info: dict[str, Any], target: Path) -> str:
    n = info['message_count']
    start = info['starting_time']['nanoseconds_since_epoch'] * 1e-9
    duration = info['duration']['nanoseconds'] * 1e-9
    lost = found.size - found.good_bytes
    lines = [
        f'{found.path}: read {found.good_bytes} of {found.size} bytes '
        f'({found.chunks} complete chunks); stopped: {found.stop_reason}',
        f'saved {n} messages on {len(info["topics_with_message_count"])} topics, '
        f't = {start:.3f} … {start + duration:.3f} s, into {target}',
    ]
    if lost:
        lines.append(f'lost: the last {lost} bytes (the chunk in progress when it stopped)')
    for topic in info['topics_with_message_count']:
        lines.append(f'  {topic["topic_metadata"]["name"]:<28} {topic["message_count"]:>8}')
    return '\n'.join(lines)


@pipe_safe
def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='ehs_bag_recover',
        description='Salvage a bag whose recording was cut short (no metadata.yaml, MCAP '
        'file without summary) into a new, complete bag.',
        epilog='exit status: 0 recovered (or the bag is complete already); 1 nothing could '
        'be salvaged (no whole message); 2 bad input (not a bag, unreadable)',
    )
    parser.add_argument('bag', help='the bag folder (or its .mcap file)')
    parser.add_argument(
        '-o', '--output', help='folder of the recovered bag (default: <bag>_recovered)'
    )
    parser.add_argument(
        '--force', action='store_true', help='rewrite a complete bag too (default: leave it)'
    )
    add_version_argument(parser, 'ehs_workbench')
    args = parser.parse_args(argv)
    try:
        found = salvage(args.bag)
        if found.complete and not args.force:
            print(f'{found.path}: complete ({len(found.messages)} messages); nothing to recover')
            return 0
        target = Path(args.output) if args.output else default_output(args.bag, found)
        found, info = recover(args.bag, target, found)
    except (BagError, OSError) as exc:
        print(f'ehs_bag_recover: error: {exc}', file=sys.stderr)
        return 2
    print(_report(found, info, target))
    return 0 if info['message_count'] else 1


if __name__ == '__main__':
    sys.exit(main())
