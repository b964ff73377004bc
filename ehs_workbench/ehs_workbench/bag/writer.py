# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Write a rosbag2 (Jazzy, version 9) MCAP bag from serialized CDR messages.

The MCAP stream is written by the ``mcap`` package's writer, because it lets the bag carry
exactly what rosbag2 writes (:mod:`ehs_workbench.bag.format`): ``ros_distro: jazzy``, the
``topic_type_hash`` channel metadata, the ``rosbag2`` metadata record, compressed chunks with
CRCs, and an explicit :meth:`BagWriter.flush` that bounds what a SIGKILL can lose.

Crash safety: the run's ``custom_data`` goes into an MCAP Metadata record named
``ehs_ppc`` as soon as the bag is opened, and every :meth:`~BagWriter.flush` ends the chunk
in progress and hands it to the OS, so after a SIGKILL the file holds everything up to the
last flush (``ehs_bag_recover`` turns it into a complete bag). :meth:`~BagWriter.close`
writes the summary, the ``rosbag2`` record and ``metadata.yaml`` (atomically, last).

Example::

    from ehs_workbench.bag.format import LOOP_QOS_OFFER
    from ehs_workbench.bag.writer import BagWriter

    with BagWriter('bags/demo', custom_data={'scenario': 'case1'}) as bag:
        clock = bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [LOOP_QOS_OFFER])
        bag.write(clock, 1_000_000, cdr_bytes)  # log time [ns], serialized message
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import mcap
from mcap.writer import CompressionType, Writer
from rosbags.interfaces import Qos

from ehs_workbench.bag.errors import BagExistsError, BagStateError
from ehs_workbench.bag.format import (
    CUSTOM_RECORD,
    MCAP_PROFILE,
    MESSAGE_ENCODING,
    METADATA_FILE,
    ROS_DISTRO,
    SCHEMA_ENCODING,
    bag_info,
    dump_yaml,
    message_definition,
    qos_to_yaml,
    qos_yaml_form,
)

__all__ = ['COMPRESSIONS', 'BagWriter', 'TopicInfo']

#: Chunk compression choices (Foxglove, rosbag2 and rosbags read all three).
COMPRESSIONS = {
    'none': CompressionType.NONE,
    'lz4': CompressionType.LZ4,
    'zstd': CompressionType.ZSTD,
}

_LIBRARY = f'ehs_ppc bag_writer (mcap-python {getattr(mcap, "__version__", "?")})'


@dataclass(slots=True)
class TopicInfo:
    """A topic of an open bag: name, type, offered QoS, hash, channel id and count."""

    name: str
    type: str
    offered_qos_profiles: list[dict[str, Any]]
    type_hash: str
    channel_id: int
    message_count: int = 0

    def metadata(self) -> dict[str, Any]:
        """The ``topics_with_message_count`` entry of this topic (see :func:`bag_info`)."""
        return {
            'name': self.name,
            'type': self.type,
            'offered_qos_profiles': self.offered_qos_profiles,
            'type_description_hash': self.type_hash,
            'message_count': self.message_count,
        }


class BagWriter:
    """A new rosbag2 MCAP bag folder (never overwrites one).

    Parameters
    ----------
    path : the bag folder to create (``<path>/<name>_0.mcap`` and ``metadata.yaml``).
    compression : chunk compression: 'zstd' (default), 'lz4' or 'none'.
    chunk_size : uncompressed bytes per chunk before it is written out.
    custom_data : string key/values stored in ``metadata.yaml`` (and at once in the MCAP
        file, record ``ehs_ppc``); more can be set until :meth:`close`.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        compression: str = 'zstd',
        chunk_size: int = 1 << 20,
        custom_data: Mapping[str, str] | None = None,
    ) -> None:
        if compression not in COMPRESSIONS:
            raise ValueError(
                f'compression must be one of {", ".join(COMPRESSIONS)}, got {compression!r}'
            )
        if chunk_size < 1024:
            raise ValueError(f'chunk_size must be at least 1024 bytes, got {chunk_size}')
        self.path = Path(path)
        self.file_name = f'{self.path.name}_0.mcap'
        self.compression = compression
        self.chunk_size = int(chunk_size)
        self.custom_data: dict[str, str] = {}
        for key, value in (custom_data or {}).items():
            self.set_custom_data(key, value)
        self.topics: dict[str, TopicInfo] = {}
        self._by_channel: dict[int, TopicInfo] = {}
        self._schemas: dict[str, int] = {}
        self._stream: Any = None
        self._mcap: Writer | None = None
        self._start = 2**63 - 1
        self._end = 0
        self._count = 0
        self.closed = False

    # -- lifecycle ----------------------------------------------------------------------

    @property
    def mcap_path(self) -> Path:
        return self.path / self.file_name

    def open(self) -> BagWriter:
        """Create the folder and the MCAP file, and write the header and ``ehs_ppc`` record."""
        if self._mcap is not None or self.closed:
            raise BagStateError(f'bag {self.path} was already opened')
        try:
            self.path.mkdir(parents=True, exist_ok=False)
        except FileExistsError:
            raise BagExistsError(
                f'{self.path} exists already; bags are never overwritten'
            ) from None
        self._stream = open(self.mcap_path, 'xb')
        writer = Writer(
            self._stream,
            chunk_size=self.chunk_size,
            compression=COMPRESSIONS[self.compression],
            enable_crcs=True,
        )
        writer.start(profile=MCAP_PROFILE, library=_LIBRARY)
        if self.custom_data:
            writer.add_metadata(CUSTOM_RECORD, dict(self.custom_data))
        self._stream.flush()
        self._mcap = writer
        return self

    def set_custom_data(self, key: str, value: str) -> None:
        """Set one ``custom_data`` entry (strings only, as in rosbag2)."""
        if not isinstance(key, str) or not isinstance(value, str):
            raise TypeError(f'custom_data takes strings, got {key!r}: {type(value).__name__}')
        self.custom_data[key] = value

    def add_topic(
        self,
        name: str,
        msgtype: str,
        offered_qos_profiles: Sequence[Qos] = (),
        *,
        type_hash: str | None = None,
        msgdef: str | None = None,
    ) -> int:
        """Register a topic (schema once per type, one channel); return its channel id.

        ``msgdef`` and ``type_hash`` default to the rosbags Jazzy typestore's.
        """
        writer = self._require_open()
        if name in self.topics:
            raise BagStateError(f'topic {name!r} is already in bag {self.path}')
        if msgdef is None or type_hash is None:
            text, digest = message_definition(msgtype)
            msgdef = text if msgdef is None else msgdef
            type_hash = digest if type_hash is None else type_hash
        schema_id = self._schemas.get(msgtype)
        if schema_id is None:
            schema_id = writer.register_schema(msgtype, SCHEMA_ENCODING, msgdef.encode())
            self._schemas[msgtype] = schema_id
        channel_id = writer.register_channel(
            name,
            MESSAGE_ENCODING,
            schema_id,
            {
                'offered_qos_profiles': qos_to_yaml(offered_qos_profiles),
                'topic_type_hash': type_hash,
            },
        )
        info = TopicInfo(name, msgtype, qos_yaml_form(offered_qos_profiles), type_hash, channel_id)
        self.topics[name] = info
        self._by_channel[channel_id] = info
        return channel_id

    # -- writing ------------------------------------------------------------------------

    def write(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int | None = None
    ) -> None:
        """Write one serialized message at ``log_time`` [ns] (publish time defaults to it)."""
        writer = self._require_open()
        info = self._by_channel.get(channel_id)
        if info is None:
            raise BagStateError(f'channel {channel_id} is not a topic of bag {self.path}')
        writer.add_message(
            channel_id, log_time, data, log_time if publish_time is None else publish_time
        )
        info.message_count += 1
        self._count += 1
        if log_time < self._start:
            self._start = log_time
        if log_time > self._end:
            self._end = log_time

    def write_many(self, items: Iterable[tuple[int, int, bytes]]) -> int:
        """Write ``(log_time, channel_id, data)`` tuples in order; return how many.

        The recorder's path: one call per batch of messages, publish time = log time.
        """
        writer = self._require_open()
        add = writer.add_message
        by_channel = self._by_channel
        start, end, n = self._start, self._end, 0
        try:
            for log_time, channel_id, data in items:
                info = by_channel[channel_id]
                add(channel_id, log_time, data, log_time)
                info.message_count += 1
                n += 1
                if log_time < start:
                    start = log_time
                if log_time > end:
                    end = log_time
        except KeyError as exc:
            raise BagStateError(
                f'channel {exc.args[0]} is not a topic of bag {self.path}'
            ) from None
        finally:
            self._start, self._end = start, end
            self._count += n
        return n

    def flush(self) -> None:
        """End the chunk in progress and hand everything to the OS (bounds a crash's loss)."""
        self._require_open().flush()

    @property
    def message_count(self) -> int:
        return self._count

    @property
    def bytes_written(self) -> int:
        """Bytes in the MCAP file so far (the chunk in progress is not counted)."""
        return 0 if self._stream is None else self._stream.tell()

    def info(self) -> dict[str, Any]:
        """The ``rosbag2_bagfile_information`` mapping as it stands now."""
        return bag_info(
            files=[self.file_name],
            topics=[t.metadata() for t in self.topics.values()],
            start_ns=self._start,
            end_ns=self._end,
            message_count=self._count,
            custom_data=self.custom_data,
        )

    def close(self) -> dict[str, Any]:
        """Finish the MCAP file and write ``metadata.yaml``; return the bag information."""
        writer = self._require_open()
        info = self.info()
        writer.add_metadata(
            'rosbag2', {'serialized_metadata': dump_yaml(info), 'ROS_DISTRO': ROS_DISTRO}
        )
        writer.finish()
        self._stream.flush()
        os.fsync(self._stream.fileno())
        self._stream.close()
        self._mcap = None
        self._stream = None
        self.closed = True
        meta = self.path / METADATA_FILE
        tmp = meta.with_suffix('.yaml.tmp')
        tmp.write_text(dump_yaml({'rosbag2_bagfile_information': info}), encoding='utf-8')
        tmp.replace(meta)
        return info

    def abort(self) -> None:
        """Close the file as it is, without summary or ``metadata.yaml`` (like a crash)."""
        if self._stream is not None:
            self._stream.close()
        self._stream = None
        self._mcap = None
        self.closed = True

    def _require_open(self) -> Writer:
        if self._mcap is None:
            state = 'closed' if self.closed else 'not open'
            raise BagStateError(f'bag {self.path} is {state}')
        return self._mcap

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._mcap is None:
            return
        if exc_type is None:
            self.close()
        else:
            self.abort()
