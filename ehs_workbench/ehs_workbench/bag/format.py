# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The rosbag2 (Jazzy, metadata version 9) MCAP layout that ehs_ppc bags follow.

What ``ros2 bag record -s mcap`` writes on Jazzy, and therefore what ``ros2 bag info``,
``ros2 bag play``, Foxglove, rosbags and the mcap readers expect:

- a bag is a folder ``<name>/`` holding ``<name>_0.mcap`` and ``metadata.yaml``;
- the MCAP header has profile ``ros2``; one schema per message type, encoding ``ros2msg``,
  whose data is the full message definition (the type's fields followed by every nested
  type after a ``====`` separator line and ``MSG: <type>``); one channel per topic with
  message encoding ``cdr`` and the channel metadata ``offered_qos_profiles`` (the publishers'
  QoS as a YAML sequence, policies by name) and ``topic_type_hash`` (``RIHS01_…``);
- a Metadata record named ``rosbag2`` with ``serialized_metadata`` (the YAML of the
  bag information below, without its top-level key) and ``ROS_DISTRO``;
- ``metadata.yaml``: ``rosbag2_bagfile_information`` with ``version: 9``,
  ``storage_identifier: mcap``, ``duration``, ``starting_time``, ``message_count``,
  ``topics_with_message_count`` (``topic_metadata``: ``name``, ``type``,
  ``serialization_format``, ``offered_qos_profiles`` as a list, ``type_description_hash``),
  ``compression_format``, ``compression_mode``, ``relative_file_paths``, ``files``,
  ``custom_data`` (string → string) and ``ros_distro: jazzy``.

This module is ROS-free (the analysis and recovery tools need no rclpy). Topic names, types
and QoS are :mod:`ehs_runtime.contract`'s; the message definitions and type hashes come
from the rosbags Jazzy typestore (a test checks them against what the ROS graph advertises);
offered QoS are rosbags ``Qos`` values, written and parsed in rosbag2's version-9 form by
rosbags (``dump_qos_v9``, ``parse_qos``).
"""

from __future__ import annotations

import datetime as _dt
import functools
import re
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import yaml
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2.errors import ReaderError
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos

from ehs_runtime.contract import DIAGNOSTICS_QOS_POLICY, LOOP_QOS_POLICY, QosPolicy
from ehs_workbench.provenance import git_revision

__all__ = [
    'BAG_VERSION',
    'CUSTOM_RECORD',
    'DIAGNOSTICS_QOS_OFFER',
    'LOOP_QOS_OFFER',
    'MCAP_PROFILE',
    'MESSAGE_ENCODING',
    'METADATA_FILE',
    'ROS_DISTRO',
    'SCHEMA_ENCODING',
    'STORAGE_ID',
    'bag_info',
    'bag_name',
    'dump_yaml',
    'message_definition',
    'node_parameters_in',
    'offer',
    'plant_parameters',
    'qos_from_yaml',
    'qos_profile',
    'qos_to_yaml',
    'qos_yaml_form',
    'run_custom_data',
    'typestore',
]

#: rosbag2 metadata version of ROS 2 Jazzy.
BAG_VERSION = 9
ROS_DISTRO = 'jazzy'
STORAGE_ID = 'mcap'
MCAP_PROFILE = 'ros2'
SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
METADATA_FILE = 'metadata.yaml'
#: Name of the MCAP Metadata record written when the bag is opened (the run's custom_data,
#: so that a bag cut short by SIGKILL still says what it recorded).
CUSTOM_RECORD = 'ehs_ppc'

_NAME_RE = re.compile(r'[^A-Za-z0-9_.-]+')


def bag_name(scenario: str, controller: str, when: _dt.datetime | None = None) -> str:
    """``<scenario>_<controller>_<YYYYmmdd-HHMMSS>`` (local time), safe as a folder name."""
    stamp = (when or _dt.datetime.now()).strftime('%Y%m%d-%H%M%S')
    parts = [_NAME_RE.sub('-', p).strip('-') or 'run' for p in (scenario, controller)]
    return f'{parts[0]}_{parts[1]}_{stamp}'


def run_custom_data(
    *,
    scenario: str,
    controller: str,
    source: str,
    scenario_file: str = '',
    scenario_yaml: str = '',
    params_file: str = '',
    params_yaml: str = '',
    git: str | None = None,
    command: str = '',
    **extra: str,
) -> dict[str, str]:
    """The ``custom_data`` of a run's bag: what is needed to repeat the run.

    Keys: ``scenario`` (name), ``controller``, ``git`` (``git describe`` of the code;
    by default of this checkout, :func:`ehs_workbench.provenance.git_revision`),
    ``source`` ('node_graph' or 'offline'), ``scenario_file`` and ``scenario_yaml`` (its
    text, so a scenario of your own travels with the bag), ``params_file`` and ``params``
    (the nodes' ``--params-file`` text), ``repeat`` (the command that runs it again: a
    checkout of ``git``, then ``command``, else ``ehs_launch`` with the scenario and
    controller), and any ``extra`` string entries.
    """
    if git is None:
        git = git_revision()
    data = {
        'scenario': scenario,
        'controller': controller,
        'git': git,
        'source': source,
        'scenario_file': scenario_file,
        'scenario_yaml': scenario_yaml,
        'params_file': params_file,
        'params': params_yaml,
        'repeat': f'git checkout {git.removesuffix("-dirty")} && '
        + (
            command
            or f'ehs_launch --scenario {scenario_file or scenario} --controller {controller}'
        ),
    }
    for key, value in extra.items():
        data[key] = str(value)
    return data


def plant_parameters(params_yaml: str) -> dict[str, Any]:
    """The plant node's ``ros__parameters`` in a ``--params-file`` text ({} if absent)."""
    return node_parameters_in(params_yaml, 'plant') or {}


def node_parameters_in(params_yaml: str, node: str) -> dict[str, Any] | None:
    """The ``ros__parameters`` of the node named ``node`` (any namespace) in a
    ``--params-file`` text (None: the node is not in it)."""
    try:
        doc = yaml.safe_load(params_yaml) if isinstance(params_yaml, str) and params_yaml else None
    except (yaml.YAMLError, RecursionError):
        return None
    if not isinstance(doc, dict):
        return None
    for name, section in doc.items():
        if str(name).rstrip('/').endswith(node) and isinstance(section, dict):
            params = section.get('ros__parameters')
            return params if isinstance(params, dict) else {}
    return None


# -- offered QoS ------------------------------------------------------------------------

#: RMW_DURATION_INFINITE as rosbag2 writes it (sec 9223372036, nsec 854775807).
_INFINITE = QosTime(*divmod(2**63 - 1, 1_000_000_000))


def _time(ns: int | None) -> QosTime:
    return _INFINITE if ns is None else QosTime(*divmod(int(ns), 1_000_000_000))


def qos_profile(
    *,
    history: str = 'keep_last',
    depth: int = 0,
    reliability: str = 'reliable',
    durability: str = 'volatile',
    deadline_ns: int | None = None,
    lifespan_ns: int | None = None,
    liveliness: str = 'automatic',
    liveliness_lease_duration_ns: int | None = None,
    avoid_ros_namespace_conventions: bool = False,
) -> Qos:
    """One offered QoS profile (policies by rmw name, ``None`` = infinite duration).

    History ``keep_last``/``keep_all``/``system_default``/``unknown``, reliability
    ``reliable``/``best_effort``/…, durability ``volatile``/``transient_local``/…, liveliness
    ``automatic``/``manual_by_topic``/…; a name rosbag2 does not know becomes ``unknown``.
    """

    def policy(kind: Any, name: str) -> Any:
        return kind.__members__.get(name.upper(), kind.UNKNOWN)

    return Qos(
        policy(QosHistory, history),
        int(depth),
        policy(QosReliability, reliability),
        policy(QosDurability, durability),
        _time(deadline_ns),
        _time(lifespan_ns),
        policy(QosLiveliness, liveliness),
        _time(liveliness_lease_duration_ns),
        bool(avoid_ros_namespace_conventions),
    )


def offer(policy: QosPolicy) -> Qos:
    """What a publisher created with the contract's ``policy`` offers."""
    return qos_profile(
        history=policy.history,
        depth=policy.depth,
        reliability=policy.reliability,
        durability=policy.durability,
    )


#: What the ehs_ppc loop publishers offer (:data:`ehs_runtime.contract.LOOP_QOS`). A
#: recorder records what the graph reports instead, like rosbag2 (Fast DDS does not
#: propagate history and depth: ``unknown``, 0).
LOOP_QOS_OFFER = offer(LOOP_QOS_POLICY)
#: What the ``/diagnostics`` publishers offer.
DIAGNOSTICS_QOS_OFFER = offer(DIAGNOSTICS_QOS_POLICY)


def qos_yaml_form(profiles: Sequence[Qos]) -> list[dict[str, Any]]:
    """The profiles as ``metadata.yaml`` lists them (version 9: policies by name)."""
    return [dict(p) for p in dump_qos_v9(list(profiles))]


class _Dumper(yaml.SafeDumper):
    """Block YAML as yaml-cpp writes it: indented sequences, no anchors, ``|`` for text."""

    def ignore_aliases(self, data: Any) -> bool:
        return True

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        super().increase_indent(flow, False)


def _represent_str(dumper: yaml.SafeDumper, value: str) -> yaml.Node:
    style = '|' if '\n' in value else None
    return dumper.represent_scalar('tag:yaml.org,2002:str', value, style=style)


_Dumper.add_representer(str, _represent_str)


def dump_yaml(data: Any) -> str:
    """Block-style YAML, keys in insertion order (how rosbag2's yaml-cpp output reads)."""
    return yaml.dump(
        data,
        Dumper=_Dumper,
        sort_keys=False,
        default_flow_style=False,
        allow_unicode=True,
        width=4096,
    )


def qos_to_yaml(profiles: Sequence[Qos]) -> str:
    """The ``offered_qos_profiles`` channel metadata: the profiles as one YAML string."""
    if not profiles:
        return ''
    return dump_yaml(qos_yaml_form(profiles)).rstrip('\n')


def qos_from_yaml(text: str) -> list[Qos]:
    """Parse ``offered_qos_profiles`` channel metadata (empty string = no profiles).

    Raises ``ValueError`` when it is not a YAML sequence of QoS profiles.
    """
    if not text.strip():
        return []
    try:
        profiles = parse_qos(text)
    except (ReaderError, TypeError, KeyError) as exc:
        raise ValueError(f'offered_qos_profiles is not a list of QoS profiles ({exc})') from None
    return profiles


# -- message definitions ----------------------------------------------------------------


@functools.lru_cache(maxsize=1)
def typestore() -> Any:
    """The rosbags typestore of ROS 2 Jazzy (message definitions, hashes, CDR)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


@functools.cache
def message_definition(msgtype: str) -> tuple[str, str]:
    """``(ros2msg text, RIHS01 hash)`` of a message type such as ``sensor_msgs/msg/JointState``.

    The text lists the type's fields, then each nested type after a line of 80 ``=`` and
    ``MSG: <package>/<Type>``: the form rosbag2 stores as MCAP schema data.
    """
    store = typestore()
    if msgtype not in store.fielddefs:
        raise KeyError(f'message type {msgtype!r} is not in the ROS 2 Jazzy typestore')
    text, _ = store.generate_msgdef(msgtype, ros_version=2)
    return text, store.hash_rihs01(msgtype)


# -- metadata.yaml ----------------------------------------------------------------------


def bag_info(
    *,
    files: Iterable[str],
    topics: Iterable[Mapping[str, Any]],
    start_ns: int,
    end_ns: int,
    message_count: int,
    custom_data: Mapping[str, str] | None = None,
    compression_format: str = '',
    compression_mode: str = '',
) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping (version 9) of a one-file bag.

    ``topics``: dicts with ``name``, ``type``, ``offered_qos_profiles`` (list),
    ``type_description_hash`` and ``message_count``. An empty bag has start and duration 0.
    """
    paths = list(files)
    if message_count == 0:
        start_ns = end_ns = 0
    duration = max(0, end_ns - start_ns)
    return {
        'version': BAG_VERSION,
        'storage_identifier': STORAGE_ID,
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start_ns},
        'message_count': message_count,
        'topics_with_message_count': [
            {
                'topic_metadata': {
                    'name': t['name'],
                    'type': t['type'],
                    'serialization_format': MESSAGE_ENCODING,
                    'offered_qos_profiles': [dict(q) for q in t['offered_qos_profiles']],
                    'type_description_hash': t['type_description_hash'],
                },
                'message_count': int(t['message_count']),
            }
            for t in topics
        ],
        'compression_format': compression_format,
        'compression_mode': compression_mode,
        'relative_file_paths': paths,
        'files': [
            {
                'path': p,
                'starting_time': {'nanoseconds_since_epoch': start_ns},
                'duration': {'nanoseconds': duration},
                'message_count': message_count,
            }
            for p in paths
        ],
        'custom_data': dict(custom_data) if custom_data else {},
        'ros_distro': ROS_DISTRO,
    }
