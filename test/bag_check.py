# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Check a bag against rosbag2's Jazzy MCAP layout, and print what ``ros2 bag info`` shows.

No rosbag2 runs here, so this stands in for it: :func:`validate` reads the bag back with both
independent readers (rosbags, which deserializes every message with its Jazzy typestore, and
the ``mcap`` package, which checks the chunk CRCs) and compares ``metadata.yaml``, the MCAP
summary and the in-file ``rosbag2`` record with the version-9 layout of
:mod:`ehs_workbench.bag.format`. It returns the problems found (none for a good bag). The tests
import it (``test/`` is on their path); by hand::

    .venv/bin/python test/bag_check.py bags/case1_proposed_20260102-030405
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml
from rosbags.typesys import Stores, get_typestore

from ehs_workbench.bag.errors import BagError
from ehs_workbench.bag.reader import read_metadata

__all__ = ['INFO_KEYS', 'QOS_KEYS', 'bag_summary', 'main', 'validate']

# What ``ros2 bag record -s mcap`` writes on Jazzy (restated here, not imported from the code
# under test).
BAG_VERSION = 9
STORAGE_ID = 'mcap'
ROS_DISTRO = 'jazzy'
MCAP_PROFILE = 'ros2'
SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'

#: The keys of ``rosbag2_bagfile_information`` in version 9, in rosbag2's order.
INFO_KEYS = (
    'version',
    'storage_identifier',
    'duration',
    'starting_time',
    'message_count',
    'topics_with_message_count',
    'compression_format',
    'compression_mode',
    'relative_file_paths',
    'files',
    'custom_data',
    'ros_distro',
)
#: The keys of one offered QoS profile (version 9: policies by name).
QOS_KEYS = (
    'history',
    'depth',
    'reliability',
    'durability',
    'deadline',
    'lifespan',
    'liveliness',
    'liveliness_lease_duration',
    'avoid_ros_namespace_conventions',
)
_POLICIES = {
    'history': {'system_default', 'keep_last', 'keep_all', 'unknown'},
    'reliability': {'system_default', 'reliable', 'best_effort', 'unknown', 'best_available'},
    'durability': {'system_default', 'transient_local', 'volatile', 'unknown', 'best_available'},
    'liveliness': {'system_default', 'automatic', 'manual_by_topic', 'unknown', 'best_available'},
}
_HASH = re.compile(r'RIHS01_[0-9a-f]{64}')


def _check_qos(where: str, profiles: Any) -> list[str]:
    if not isinstance(profiles, list):
        return [f'{where}: offered_qos_profiles is not a list']
    problems = []
    for i, p in enumerate(profiles):
        if not isinstance(p, dict) or tuple(p) != QOS_KEYS:
            problems.append(f'{where}: QoS profile {i} keys are not {QOS_KEYS}')
            continue
        for key, allowed in _POLICIES.items():
            if p[key] not in allowed:
                problems.append(f'{where}: QoS {key} {p[key]!r} is not a policy name')
        for key in ('deadline', 'lifespan', 'liveliness_lease_duration'):
            if not isinstance(p[key], dict) or set(p[key]) != {'sec', 'nsec'}:
                problems.append(f'{where}: QoS {key} is not {{sec, nsec}}')
    return problems


def _check_info(info: dict[str, Any], bag: Path) -> list[str]:
    problems = []
    if tuple(info) != INFO_KEYS:
        problems.append(f'metadata keys {tuple(info)} are not the version-9 keys {INFO_KEYS}')
    expect = {'version': BAG_VERSION, 'storage_identifier': STORAGE_ID, 'ros_distro': ROS_DISTRO}
    for key, value in expect.items():
        if info.get(key) != value:
            problems.append(f'metadata {key} is {info.get(key)!r}, not {value!r}')
    for key in ('compression_format', 'compression_mode'):
        if not isinstance(info.get(key), str):
            problems.append(f'metadata {key} is not a string')
    custom = info.get('custom_data')
    if not isinstance(custom, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in custom.items()
    ):
        problems.append('custom_data is not a string → string mapping')
    topics = info.get('topics_with_message_count', [])
    total = 0
    for entry in topics:
        meta = entry.get('topic_metadata', {})
        name = meta.get('name', '?')
        keys = ('name', 'type', 'serialization_format', 'offered_qos_profiles')
        if tuple(meta) != (*keys, 'type_description_hash'):
            problems.append(f'{name}: topic_metadata keys are {tuple(meta)}')
        if meta.get('serialization_format') != MESSAGE_ENCODING:
            problems.append(f'{name}: serialization_format is not cdr')
        if not _HASH.fullmatch(str(meta.get('type_description_hash', ''))):
            problems.append(f'{name}: type_description_hash is not RIHS01_<64 hex>')
        problems += _check_qos(name, meta.get('offered_qos_profiles'))
        total += int(entry.get('message_count', 0))
    if total != info.get('message_count'):
        problems.append(f'message_count {info.get("message_count")} != sum of topics {total}')
    paths = info.get('relative_file_paths', [])
    files = info.get('files', [])
    if [f.get('path') for f in files] != paths:
        problems.append('files[].path does not list relative_file_paths')
    for p in paths:
        if not (bag / p).is_file():
            problems.append(f'relative file {p} is missing')
    for f in files:
        for key, sub in (
            ('starting_time', 'nanoseconds_since_epoch'),
            ('duration', 'nanoseconds'),
        ):
            if f.get(key) != info.get(key) or set(f.get(key) or {}) != {sub}:
                problems.append(f'files[{f.get("path")}].{key} differs from the bag')
        if f.get('message_count') != info.get('message_count'):
            problems.append(f'files[{f.get("path")}].message_count differs from the bag')
    return problems


def _check_mcap(info: dict[str, Any], mcap_path: Path) -> list[str]:
    from mcap.reader import make_reader

    problems = []
    topics = {t['topic_metadata']['name']: t for t in info.get('topics_with_message_count', [])}
    with open(mcap_path, 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True)
        header = reader.get_header()
        if header.profile != MCAP_PROFILE:
            problems.append(f'MCAP profile {header.profile!r} is not {MCAP_PROFILE!r}')
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            return [*problems, 'MCAP file has no summary/statistics (recording cut short?)']
        stats = summary.statistics
        for channel in summary.channels.values():
            name = channel.topic
            schema = summary.schemas.get(channel.schema_id)
            entry = topics.get(name)
            if entry is None:
                problems.append(f'MCAP channel {name} is not in metadata.yaml')
                continue
            meta = entry['topic_metadata']
            if schema is None or schema.encoding != SCHEMA_ENCODING or schema.name != meta['type']:
                problems.append(f'{name}: schema is not {SCHEMA_ENCODING} {meta["type"]}')
            elif not schema.data:
                problems.append(f'{name}: empty message definition')
            if channel.message_encoding != MESSAGE_ENCODING:
                problems.append(f'{name}: message encoding {channel.message_encoding!r}')
            text = channel.metadata.get('offered_qos_profiles', '')
            try:
                offered = yaml.safe_load(text) if text.strip() else []
            except yaml.YAMLError as exc:
                problems.append(f'{name}: offered_qos_profiles channel metadata: {exc}')
                offered = None
            if offered is not None and offered != meta['offered_qos_profiles']:
                problems.append(f'{name}: channel QoS differs from metadata.yaml')
            if channel.metadata.get('topic_type_hash') != meta['type_description_hash']:
                problems.append(f'{name}: channel topic_type_hash differs from metadata.yaml')
            count = stats.channel_message_counts.get(channel.id, 0)
            if count != entry['message_count']:
                problems.append(
                    f'{name}: {count} messages in MCAP, {entry["message_count"]} in yaml'
                )
        if len(summary.channels) != len(topics):
            problems.append(f'{len(summary.channels)} MCAP channels, {len(topics)} yaml topics')
        if stats.message_count != info['message_count']:
            problems.append('MCAP statistics message_count differs from metadata.yaml')
        if stats.message_count:
            start = info['starting_time']['nanoseconds_since_epoch']
            if stats.message_start_time != start:
                problems.append('MCAP message_start_time differs from starting_time')
            if (
                stats.message_end_time - stats.message_start_time
                != info['duration']['nanoseconds']
            ):
                problems.append('MCAP time span differs from duration')
        records = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
        if len(records) != 1:
            problems.append(f'{len(records)} rosbag2 metadata records (expected 1)')
        else:
            record = records[0].metadata
            if record.get('ROS_DISTRO') != ROS_DISTRO:
                problems.append('rosbag2 record ROS_DISTRO is not jazzy')
            if yaml.safe_load(record.get('serialized_metadata', '')) != info:
                problems.append('rosbag2 record serialized_metadata differs from metadata.yaml')
        n, last = 0, -1
        for _schema, _channel, message in reader.iter_messages(log_time_order=True):
            if message.log_time < last:
                problems.append('mcap reader: messages not in log-time order')
                break
            last = message.log_time
            n += 1
        if n != info['message_count']:
            problems.append(
                f'mcap reader read {n} messages, metadata says {info["message_count"]}'
            )
    return problems


def _check_rosbags(info: dict[str, Any], bag: Path) -> list[str]:
    from rosbags.rosbag2 import Reader

    problems = []
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        if reader.message_count != info['message_count']:
            problems.append('rosbags: message count differs from metadata.yaml')
        for conn in reader.connections:
            text, _ = store.generate_msgdef(conn.msgtype, ros_version=2)
            digest = store.hash_rihs01(conn.msgtype)
            if conn.digest != digest:
                problems.append(f'{conn.topic}: type hash is not the Jazzy {conn.msgtype}')
            if conn.msgdef.data != text:
                problems.append(f'{conn.topic}: definition is not the Jazzy {conn.msgtype}')
        n = 0
        for conn, _t, raw in reader.messages():
            try:
                store.deserialize_cdr(raw, conn.msgtype)
            except Exception as exc:  # noqa: BLE001 - report any decode failure
                problems.append(f'{conn.topic}: message {n} does not deserialize: {exc}')
                break
            n += 1
        if n != info['message_count']:
            problems.append(f'rosbags read {n} messages, metadata says {info["message_count"]}')
    return problems


def validate(path: str | Path) -> list[str]:
    """Problems of a bag folder against the rosbag2 v9 MCAP layout (empty: a good bag)."""
    bag = Path(path)
    try:
        info = read_metadata(bag)
    except BagError as exc:
        return [str(exc)]
    problems = _check_info(info, bag)
    paths = info.get('relative_file_paths', [])
    if len(paths) != 1 or not (bag / paths[0]).is_file():
        return [*problems, 'expected exactly one MCAP file']
    problems += _check_mcap(info, bag / paths[0])
    problems += _check_rosbags(info, bag)
    return problems


def bag_summary(path: str | Path) -> str:
    """What ``ros2 bag info`` prints for a bag (from its ``metadata.yaml``)."""
    bag = Path(path)
    info = read_metadata(bag)
    start = info['starting_time']['nanoseconds_since_epoch'] * 1e-9
    duration = info['duration']['nanoseconds'] * 1e-9
    size = sum((bag / p).stat().st_size for p in info['relative_file_paths'])
    lines = [
        f'Files:             {", ".join(info["relative_file_paths"])}',
        f'Bag size:          {size / 2**20:.1f} MiB',
        f'Storage id:        {info["storage_identifier"]}',
        f'ROS Distro:        {info["ros_distro"]}',
        f'Duration:          {duration:.9f}s',
        f'Start:             {start:.9f}',
        f'End:               {start + duration:.9f}',
        f'Messages:          {info["message_count"]}',
        'Topic information:',
    ]
    for t in info['topics_with_message_count']:
        m = t['topic_metadata']
        lines.append(
            f'  Topic: {m["name"]} | Type: {m["type"]} | Count: {t["message_count"]} | '
            f'Serialization Format: {m["serialization_format"]}'
        )
    custom = info.get('custom_data') or {}
    short = {k: v for k, v in custom.items() if '\n' not in v}
    if short:
        lines.append('Custom data:')
        lines += [f'  {k}: {v}' for k, v in short.items()]
    return '\n'.join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('bags', nargs='+', help='bag folders')
    args = parser.parse_args(argv)
    bad = 0
    for bag in args.bags:
        try:
            print(bag_summary(bag))
        except BagError as exc:
            print(f'{bag}: {exc}')
        problems = validate(bag)
        print('layout: OK' if not problems else 'layout problems:')
        for problem in problems:
            print(f'  - {problem}')
        bad += bool(problems)
    return 1 if bad else 0


if __name__ == '__main__':
    sys.exit(main())
