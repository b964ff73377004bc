# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Read ehs_ppc bags back into per-topic series (no ROS needed).

- :func:`find_bags`, :func:`bag_mcap_file`: the bags a path names and their MCAP file;
- :func:`read_metadata`: the bag's ``metadata.yaml`` (its ``custom_data`` says what was run),
  :func:`topic_counts` the messages per topic it lists;
- :func:`read_topics`: the loop topics, each as ``{header stamp: value}``, and the last
  counters the nodes reported on ``/diagnostics`` (:class:`BagTopics`).

Rebuilding the run itself (its scenario, the tracked reference, the aligned per-sample
signals) is :func:`ehs_workbench.bag.run.load_run`'s, a layer above.

rosbags reads the MCAP file; the loop topics are decoded with the nodes' own CDR readers
(:mod:`ehs_runtime.wire`), and ``/diagnostics`` with the rosbags Jazzy typestore.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ehs_runtime import contract, wire
from ehs_workbench.bag.errors import BagFormatError
from ehs_workbench.bag.format import METADATA_FILE, typestore

__all__ = [
    'COUNTER_KEYS',
    'BagTopics',
    'bag_mcap_file',
    'find_bags',
    'raw_messages',
    'read_metadata',
    'read_topics',
    'topic_counts',
]

#: Diagnostics keys the analysis reports, as ``{diagnostics key: result key}``.
COUNTER_KEYS = {
    'funnel_violations': 'funnel_violations',
    'sqrt_clamps': 'plant_sqrt_clamps',
    'valve_saturations': 'valve_saturations',
}


def bag_mcap_file(path: str | Path) -> Path:
    """The MCAP file of a bag folder (or the file itself)."""
    path = Path(path)
    if path.is_file():
        return path
    files = sorted(path.glob('*.mcap'))
    if not files:
        raise BagFormatError(f'{path}: no .mcap file (not a rosbag2 MCAP bag)')
    return files[0]


def find_bags(paths: Iterable[str | Path]) -> list[Path]:
    """Bag folders named by ``paths``: bags themselves, or folders holding bags.

    A bag is a folder with an ``.mcap`` file; a folder without one is searched one level
    down (``ehs_analyze bags/`` reads every bag in ``bags/``).
    """
    out: list[Path] = []
    for raw in paths:
        path = Path(raw)
        if not path.exists():
            raise BagFormatError(f'{path}: no such bag or folder')
        if path.is_file() and path.suffix != '.mcap':
            raise BagFormatError(f'{path}: a file, not a bag (a bag is a folder with .mcap)')
        if path.is_file() or any(path.glob('*.mcap')):
            found = [path]
        else:
            found = sorted(p for p in path.iterdir() if p.is_dir() and any(p.glob('*.mcap')))
            if not found:
                raise BagFormatError(f'{path}: no bag here (no .mcap file in it or below it)')
        for bag in found:
            if bag not in out:
                out.append(bag)
    return out


def read_metadata(path: str | Path) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` of a bag folder's ``metadata.yaml``."""
    meta = Path(path) / METADATA_FILE
    if not meta.is_file():
        raise BagFormatError(
            f'{path}: no {METADATA_FILE} (the recording did not finish; '
            f'run `ehs_bag_recover {path}` to salvage it)'
        )
    try:
        data = yaml.safe_load(meta.read_text(encoding='utf-8'))
        info = data['rosbag2_bagfile_information']
    except (yaml.YAMLError, KeyError, TypeError, ValueError, RecursionError, OSError) as exc:
        why = ' '.join(str(exc).split()) or type(exc).__name__
        raise BagFormatError(f'{meta}: not a rosbag2 metadata file ({why:.200})') from None
    if not isinstance(info, dict):
        raise BagFormatError(f'{meta}: rosbag2_bagfile_information is not a mapping')
    out = dict(info)
    if 'custom_data' in info:
        out['custom_data'] = _custom_data(info['custom_data'], meta)
    return out


def _custom_data(custom: Any, meta: Path) -> dict[str, str]:
    """``custom_data`` as strings (YAML reads an unquoted ``200`` as a number)."""
    if custom is None:
        return {}
    scalar = (str, int, float)
    if not isinstance(custom, dict) or not all(
        isinstance(k, scalar) and isinstance(v, (*scalar, type(None))) for k, v in custom.items()
    ):
        raise BagFormatError(f'{meta}: custom_data must map strings to strings')
    return {str(k): '' if v is None else str(v) for k, v in custom.items()}


def raw_messages(path: Path, topics: Sequence[str]) -> Iterator[tuple[str, str, bytes]]:
    """``(topic, type, CDR bytes)`` of ``topics`` (absolute names) in log-time order."""
    from rosbags.rosbag2 import Reader

    try:
        with Reader(path) as reader:
            conns = [c for c in reader.connections if c.topic in topics]
            for conn, _t, raw in reader.messages(connections=conns):
                yield conn.topic, conn.msgtype, raw
    except FileNotFoundError as exc:
        raise BagFormatError(f'{path}: {exc}') from None
    # A file cut short or not MCAP (ReaderError, OSError, EOFError, ValueError), and what
    # rosbags raises on a metadata.yaml or an MCAP summary holding values of the wrong type
    # or size (TypeError, AttributeError, KeyError, IndexError, struct.error, zstd errors).
    except Exception as exc:  # noqa: BLE001 - every one of them is a damaged bag
        raise BagFormatError(
            f'{path}: cannot be read ({" ".join(str(exc).split())}); if the recording was cut '
            f'short, `ehs_bag_recover {path}` salvages what it holds'
        ) from None


_JOINT = contract.JOINT_NAME.encode()
_VALVE = contract.VALVE_NAME.encode()
_ESTIMATE = [name.encode() for name in contract.ESTIMATE_NAMES]
_TRUTH = [name.encode() for name in contract.TRUTH_NAMES]


def _by_name(names: list[bytes], values: tuple[float, ...], labels: list[bytes]) -> tuple:
    """``values`` in the order of ``labels`` (NaN for a label the message lacks)."""
    if names == labels and len(values) == len(labels):
        return values
    lookup = dict(zip(names, values, strict=False))
    return tuple(lookup.get(label, np.nan) for label in labels)


def _first(values: tuple[float, ...]) -> float:
    return values[0] if values else np.nan


def _encoder(buf: bytes) -> tuple[int, Any]:
    t_ns, names, position, _v, _e = wire.read_joint_state(buf)
    return t_ns, wire.labelled(names, position, _JOINT)


def _valve(buf: bytes) -> tuple[int, Any]:
    t_ns, names, _p, _v, effort = wire.read_joint_state(buf)
    return t_ns, wire.labelled(names, effort, _VALVE)


def _reference(buf: bytes) -> tuple[int, Any]:
    t_ns, _names, p, v, a = wire.read_trajectory_point(buf)
    return t_ns, (_first(p), _first(v), _first(a))


def _estimate(buf: bytes) -> tuple[int, Any]:
    t_ns, names, position, _v, _e = wire.read_joint_state(buf)
    return t_ns, _by_name(names, position, _ESTIMATE)


def _truth(buf: bytes) -> tuple[int, Any]:
    t_ns, names, position, _v, _e = wire.read_joint_state(buf)
    return t_ns, _by_name(names, position, _TRUTH)


#: How each loop topic the analysis reads is decoded: ``buf -> (stamp [ns], value)``.
_DECODERS: dict[str, Callable[[bytes], tuple[int, Any]]] = {
    contract.TOPIC_ENCODER: _encoder,
    contract.TOPIC_REFERENCE_RAW: _reference,
    contract.TOPIC_REFERENCE_PLANNED: _reference,
    contract.TOPIC_VALVE_COMMAND: _valve,
    contract.TOPIC_VALVE_APPLIED: _valve,
    contract.TOPIC_ESTIMATE: _estimate,
    contract.TOPIC_SIM_TRUTH: _truth,
}


@dataclass
class BagTopics:
    """The loop topics and the last diagnostics counters of one bag, as recorded.

    Attributes
    ----------
    series : ``{topic key: {header stamp [ns]: value}}`` for every loop topic the analysis
        reads (the keys of :data:`ehs_runtime.contract.TOPIC_TYPES`, unresolved); a value is
        the joint's position (``encoder``), the valve's effort (``valve/*``),
        ``(position, velocity, acceleration)`` (``reference/*``) or the named entries in
        contract order (``estimate``, ``sim/truth``; NaN for a name the message lacks).
    counters : last values reported on ``/diagnostics`` (see :data:`COUNTER_KEYS`).
    counts : messages read per topic (absolute names; those series and ``/diagnostics``).
    """

    series: dict[str, dict[int, Any]]
    counters: dict[str, int] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)


def read_topics(path: str | Path, namespace: str = contract.NAMESPACE) -> BagTopics:
    """Decode the loop topics and ``/diagnostics`` of one bag (raises :class:`BagFormatError`).

    A message recorded twice with one header stamp keeps the last value.
    """
    path = Path(path)
    by_topic = {contract.resolve(key, namespace): key for key in _DECODERS}
    series: dict[str, dict[int, Any]] = {key: {} for key in _DECODERS}
    counters: dict[str, int] = {}
    diag = contract.resolve(contract.TOPIC_DIAGNOSTICS, namespace)
    counts = dict.fromkeys([*by_topic, diag], 0)
    store = typestore()
    for topic, msgtype, raw in raw_messages(path, [*by_topic, diag]):
        counts[topic] += 1
        try:
            if topic == diag:
                _count(store.deserialize_cdr(raw, msgtype), counters)
                continue
            key = by_topic[topic]
            if not wire.is_plain_cdr(raw):  # big-endian or XCDR2: re-encode for the reader
                raw = bytes(store.serialize_cdr(store.deserialize_cdr(raw, msgtype), msgtype))
            t_ns, value = _DECODERS[key](raw)
        except Exception as exc:  # noqa: BLE001 - rosbags' CDR reader, wire's MalformedMessageError
            why = ' '.join(str(exc).split()) or type(exc).__name__
            raise BagFormatError(f'{path}: a {topic} message is malformed: {why}') from None
        series[key][t_ns] = value
    return BagTopics(series, counters, counts)


def topic_counts(meta: dict[str, Any]) -> dict[str, int]:
    """Messages per topic (absolute names) in a bag's :func:`read_metadata`.

    Raises :class:`BagFormatError` when ``topics_with_message_count`` is not a list of
    topics with a name and a count.
    """
    try:
        return {
            str(t['topic_metadata']['name']): int(t['message_count'])
            for t in meta.get('topics_with_message_count') or []
        }
    except (KeyError, TypeError, ValueError, OverflowError) as exc:
        raise BagFormatError(f'metadata: topics_with_message_count is malformed ({exc})') from None


def _count(array: Any, counters: dict[str, int]) -> None:
    """Update ``counters`` with the :data:`COUNTER_KEYS` of a DiagnosticArray."""
    for status in array.status:
        for kv in status.values:
            if kv.key in COUNTER_KEYS:
                try:
                    counters[COUNTER_KEYS[kv.key]] = int(float(kv.value))
                except ValueError:
                    continue
