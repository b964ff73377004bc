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

This module is ROS-free (the analysis and recovery tools need no rclpy). The topic names
restate :mod:`ehs_plant.runtime.contract` (a test checks that they agree); the message definitions
and type hashes come from the rosbags Jazzy typestore (a test checks them against what
the ROS graph advertises).
"""

from __future__ import annotations

import datetime as _dt
import functools
import re
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import yaml

__all__ = [
    'BAG_VERSION',
    'CUSTOM_RECORD',
    'DURATION_INFINITE_NS',
    'LOOP_QOS_OFFER',
    'MCAP_PROFILE',
    'MESSAGE_ENCODING',
    'METADATA_FILE',
    'NAMESPACE',
    'ROS_DISTRO',
    'SCHEMA_ENCODING',
    'STORAGE_ID',
    'TOPIC_TYPES',
    'bag_info',
    'bag_name',
    'dump_yaml',
    'message_definition',
    'plant_parameters',
    'qos_from_yaml',
    'qos_profile',
    'qos_to_yaml',
    'resolve',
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

#: RMW_DURATION_INFINITE as rosbag2 writes it (sec 9223372036, nsec 854775807).
DURATION_INFINITE_NS = 2**63 - 1

NAMESPACE = '/ehs'

#: Every topic of docs/spec.md §6 (relative names resolve under :data:`NAMESPACE`) and its type.
TOPIC_TYPES: Mapping[str, str] = {
    'encoder': 'sensor_msgs/msg/JointState',
    'pressure/a': 'sensor_msgs/msg/FluidPressure',
    'pressure/b': 'sensor_msgs/msg/FluidPressure',
    'valve/command': 'sensor_msgs/msg/JointState',
    'valve/applied': 'sensor_msgs/msg/JointState',
    'reference/raw': 'trajectory_msgs/msg/JointTrajectory',
    'reference/planned': 'trajectory_msgs/msg/JointTrajectory',
    'setpoint': 'std_msgs/msg/Float64',
    'estimate': 'sensor_msgs/msg/JointState',
    'sim/truth': 'sensor_msgs/msg/JointState',
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}

_NAME_RE = re.compile(r'[^A-Za-z0-9_.-]+')


def resolve(topic: str, namespace: str = NAMESPACE) -> str:
    """The absolute name of ``topic`` (relative names go under ``namespace``)."""
    if topic.startswith('/'):
        return topic
    return f'{namespace.rstrip("/")}/{topic}'


def bag_name(scenario: str, controller: str, when: _dt.datetime | None = None) -> str:
    """``<scenario>_<controller>_<YYYYmmdd-HHMMSS>`` (local time), safe as a folder name."""
    stamp = (when or _dt.datetime.now()).strftime('%Y%m%d-%H%M%S')
    parts = [_NAME_RE.sub('-', p).strip('-') or 'run' for p in (scenario, controller)]
    return f'{parts[0]}_{parts[1]}_{stamp}'


def run_custom_data(
    *,
    scenario: str,
    controller: str,
    git: str,
    source: str,
    scenario_file: str = '',
    scenario_yaml: str = '',
    params_file: str = '',
    params_yaml: str = '',
    **extra: str,
) -> dict[str, str]:
    """The ``custom_data`` of a run's bag: what is needed to repeat the run.

    Keys: ``scenario`` (name), ``controller``, ``git`` (``git describe`` of the code),
    ``source`` ('node_graph' or 'offline'), ``scenario_file`` and ``scenario_yaml`` (its
    text, so a scenario of your own travels with the bag), ``params_file`` and ``params``
    (the nodes' ``--params-file`` text), ``repeat`` (the command that runs it again), and
    any ``extra`` string entries.
    """
    data = {
        'scenario': scenario,
        'controller': controller,
        'git': git,
        'source': source,
        'scenario_file': scenario_file,
        'scenario_yaml': scenario_yaml,
        'params_file': params_file,
        'params': params_yaml,
        'repeat': f'git checkout {git.removesuffix("-dirty")} && ehs_launch --scenario '
        f'{scenario_file or scenario} --controller {controller}',
    }
    for key, value in extra.items():
        data[key] = str(value)
    return data


def plant_parameters(params_yaml: str) -> dict[str, Any]:
    """The plant node's ``ros__parameters`` in a ``--params-file`` text ({} if absent)."""
    try:
        doc = yaml.safe_load(params_yaml) if params_yaml else None
    except yaml.YAMLError:
        return {}
    if not isinstance(doc, dict):
        return {}
    for node, section in doc.items():
        if str(node).rstrip('/').endswith('plant') and isinstance(section, dict):
            params = section.get('ros__parameters')
            if isinstance(params, dict):
                return params
    return {}


# -- QoS in rosbag2's YAML form ---------------------------------------------------------


def _time(ns: int | None) -> dict[str, int]:
    value = DURATION_INFINITE_NS if ns is None else int(ns)
    sec, nsec = divmod(value, 1_000_000_000)
    return {'sec': sec, 'nsec': nsec}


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
) -> dict[str, Any]:
    """One offered QoS profile as rosbag2 v9 writes it (policies by name, ``None`` = ∞).

    Policy names are rmw's: history ``keep_last``/``keep_all``/``system_default``/
    ``unknown``, reliability ``reliable``/``best_effort``/…, durability ``volatile``/
    ``transient_local``/…, liveliness ``automatic``/``manual_by_topic``/….
    """
    return {
        'history': history,
        'depth': int(depth),
        'reliability': reliability,
        'durability': durability,
        'deadline': _time(deadline_ns),
        'lifespan': _time(lifespan_ns),
        'liveliness': liveliness,
        'liveliness_lease_duration': _time(liveliness_lease_duration_ns),
        'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions),
    }


#: What the ehs_ppc loop publishers offer (``ehs_plant.runtime.contract.LOOP_QOS``: reliable,
#: volatile, keep-last 1000, default = infinite durations). A recorder records what the
#: graph reports instead, like rosbag2 (Fast DDS does not propagate history and depth:
#: ``unknown``, 0).
LOOP_QOS_OFFER = qos_profile(depth=1000)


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


def qos_to_yaml(profiles: Sequence[Mapping[str, Any]]) -> str:
    """The ``offered_qos_profiles`` channel metadata: the profiles as one YAML string."""
    if not profiles:
        return ''
    return dump_yaml([dict(p) for p in profiles]).rstrip('\n')


def qos_from_yaml(text: str) -> list[dict[str, Any]]:
    """Parse ``offered_qos_profiles`` channel metadata (empty string = no profiles)."""
    if not text.strip():
        return []
    data = yaml.safe_load(text)
    if not isinstance(data, list):
        raise ValueError('offered_qos_profiles must be a YAML sequence')
    return data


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
