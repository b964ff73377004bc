# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""BagWriter round trips: write, read back with rosbags and mcap, compare (no ROS needed).

Also: metadata.yaml and the in-file rosbag2 record follow rosbag2's version-9 layout, state
errors are precise, a bag cut short is salvaged by ehs_bag_recover, and the Python examples of
docs/recording.md run as written.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from bag_check import INFO_KEYS, validate
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader

from ehs_runtime.contract import TOPIC_TYPES, resolve
from ehs_workbench.bag.errors import BagExistsError, BagFormatError, BagStateError
from ehs_workbench.bag.format import (
    LOOP_QOS_OFFER,
    message_definition,
    qos_from_yaml,
    qos_profile,
    qos_to_yaml,
    typestore,
)
from ehs_workbench.bag.reader import read_metadata
from ehs_workbench.bag.recover import main as recover_main
from ehs_workbench.bag.recover import recover, salvage
from ehs_workbench.bag.writer import COMPRESSIONS, BagWriter

DOC = Path(__file__).resolve().parents[2] / 'docs' / 'recording.md'
RMW_DURATION_INFINITE = {'sec': 9223372036, 'nsec': 854775807}
#: What rosbag2 v9 writes for a publisher of the loop QoS (docs/topic_contract.md: reliable,
#: volatile, keep-last 10 000, default durations).
LOOP_OFFER_V9 = {
    'history': 'keep_last',
    'depth': 10000,
    'reliability': 'reliable',
    'durability': 'volatile',
    'deadline': RMW_DURATION_INFINITE,
    'lifespan': RMW_DURATION_INFINITE,
    'liveliness': 'automatic',
    'liveliness_lease_duration': RMW_DURATION_INFINITE,
    'avoid_ros_namespace_conventions': False,
}
T_NS = 1_000_000
MULTILINE = 'scenario:\n  name: demo\n  duration: 1.0\n'


def _message(msgtype: str, t_ns: int, k: int) -> object:
    """One message of ``msgtype`` at ``t_ns`` whose payload depends on ``k``."""
    t = typestore().types
    sec, nsec = divmod(t_ns, 1_000_000_000)
    stamp = t['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec)
    header = t['std_msgs/msg/Header'](stamp=stamp, frame_id='chamber_a')
    empty = np.empty(0)
    if msgtype == 'sensor_msgs/msg/JointState':
        return t[msgtype](
            header=header,
            name=['hra_joint'],
            position=np.array([0.001 * k]),
            velocity=empty,
            effort=np.array([-0.5 * k]),
        )
    if msgtype == 'sensor_msgs/msg/FluidPressure':
        return t[msgtype](header=header, fluid_pressure=5e6 + k, variance=0.0)
    if msgtype == 'trajectory_msgs/msg/JointTrajectory':
        point = t['trajectory_msgs/msg/JointTrajectoryPoint'](
            positions=np.array([0.1 * k]),
            velocities=np.array([0.2]),
            accelerations=np.array([0.3]),
            effort=empty,
            time_from_start=t['builtin_interfaces/msg/Duration'](sec=0, nanosec=0),
        )
        return t[msgtype](header=header, joint_names=['hra_joint'], points=[point])
    if msgtype == 'std_msgs/msg/Float64':
        return t[msgtype](data=0.25 * k)
    if msgtype == 'rosgraph_msgs/msg/Clock':
        return t[msgtype](clock=stamp)
    status = t['diagnostic_msgs/msg/DiagnosticStatus'](
        level=1,
        name='plant: plant loop',
        message='running',
        hardware_id='ehs_sim',
        values=[t['diagnostic_msgs/msg/KeyValue'](key='sample', value=str(k))],
    )
    return t[msgtype](header=header, status=[status])


def _write_bag(path: Path, samples: int, compression: str = 'zstd', **kwargs) -> dict:
    """Every topic type, ``samples`` samples, written out of order within each sample."""
    store = typestore()
    expected: dict[str, list[tuple[int, bytes]]] = {}
    with BagWriter(
        path,
        compression=compression,
        custom_data={'scenario': 'demo', 'scenario_yaml': MULTILINE},
        **kwargs,
    ) as bag:
        channels = {
            resolve(topic): (bag.add_topic(resolve(topic), msgtype, [LOOP_QOS_OFFER]), msgtype)
            for topic, msgtype in TOPIC_TYPES.items()
        }
        for k in range(samples):
            for name, (channel, msgtype) in reversed(list(channels.items())):
                t_ns = k * T_NS
                data = store.serialize_cdr(_message(msgtype, t_ns, k), msgtype)
                bag.write(channel, t_ns, data)
                expected.setdefault(name, []).append((t_ns, data))
        bag.set_custom_data('samples', str(samples))
    return expected


@pytest.mark.parametrize('compression', sorted(COMPRESSIONS))
def test_round_trip_keeps_types_counts_stamps_and_bytes(tmp_path: Path, compression: str):
    bag = tmp_path / 'demo'
    expected = _write_bag(bag, 300, compression)
    assert validate(bag) == []
    store = typestore()
    # rosbags: every message back, on its topic, with its type, log time and bytes.
    got: dict[str, list[tuple[int, bytes]]] = {}
    with Reader(bag) as reader:
        assert reader.message_count == 300 * len(TOPIC_TYPES)
        for conn in reader.connections:
            assert conn.msgtype == TOPIC_TYPES[conn.topic.removeprefix('/ehs/')]
            assert conn.msgcount == 300
            assert conn.digest == message_definition(conn.msgtype)[1]
        last = -1
        for conn, t_ns, raw in reader.messages():
            assert t_ns >= last  # log-time order across chunks and topics
            last = t_ns
            got.setdefault(conn.topic, []).append((t_ns, bytes(raw)))
            msg = store.deserialize_cdr(raw, conn.msgtype)
            if hasattr(msg, 'header'):
                assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == t_ns
    assert got == expected
    # mcap: the same messages, schemas with the full definitions, QoS and hash metadata.
    with open(bag / 'demo_0.mcap', 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary.statistics.message_count == 300 * len(TOPIC_TYPES)
        assert {c.compression for c in summary.chunk_indexes} == {
            '' if compression == 'none' else compression
        }
        for schema in summary.schemas.values():
            assert schema.encoding == 'ros2msg'
            assert schema.data.decode() == message_definition(schema.name)[0]
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            assert qos_from_yaml(channel.metadata['offered_qos_profiles']) == [LOOP_QOS_OFFER]
            assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
        via_mcap: dict[str, list[tuple[int, bytes]]] = {}
        for _schema, channel, message in reader.iter_messages(log_time_order=True):
            assert message.publish_time == message.log_time
            via_mcap.setdefault(channel.topic, []).append((message.log_time, message.data))
    assert via_mcap == expected


def test_metadata_yaml_and_in_file_record_follow_rosbag2_version_9(tmp_path: Path):
    bag = tmp_path / 'demo'
    _write_bag(bag, 50)
    text = (bag / 'metadata.yaml').read_text()
    assert '&id' not in text
    assert '*id' not in text
    info = yaml.safe_load(text)['rosbag2_bagfile_information']
    assert tuple(info) == INFO_KEYS
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy'
    assert info['relative_file_paths'] == ['demo_0.mcap']
    assert info['message_count'] == 50 * len(TOPIC_TYPES)
    assert info['starting_time'] == {'nanoseconds_since_epoch': 0}
    assert info['duration'] == {'nanoseconds': 49 * T_NS}
    assert info['files'] == [
        {
            'path': 'demo_0.mcap',
            'starting_time': {'nanoseconds_since_epoch': 0},
            'duration': {'nanoseconds': 49 * T_NS},
            'message_count': 50 * len(TOPIC_TYPES),
        }
    ]
    assert info['compression_format'] == ''
    assert info['compression_mode'] == ''
    assert info['custom_data'] == {'scenario': 'demo', 'scenario_yaml': MULTILINE, 'samples': '50'}
    for entry in info['topics_with_message_count']:
        meta = entry['topic_metadata']
        assert tuple(meta) == (
            'name',
            'type',
            'serialization_format',
            'offered_qos_profiles',
            'type_description_hash',
        )
        assert meta['serialization_format'] == 'cdr'
        assert meta['offered_qos_profiles'] == [LOOP_OFFER_V9]
        assert re.fullmatch(r'RIHS01_[0-9a-f]{64}', meta['type_description_hash'])
        assert entry['message_count'] == 50
    with open(bag / 'demo_0.mcap', 'rb') as stream:
        records = {m.name: m.metadata for m in make_reader(stream).iter_metadata()}
    assert records['rosbag2']['ROS_DISTRO'] == 'jazzy'
    assert yaml.safe_load(records['rosbag2']['serialized_metadata']) == info
    assert records['ehs_ppc'] == {'scenario': 'demo', 'scenario_yaml': MULTILINE}


def test_channel_qos_text_round_trips_finite_and_unknown_policies():
    profiles = [
        LOOP_QOS_OFFER,
        qos_profile(history='unknown', depth=0, deadline_ns=1_500_000_000, lifespan_ns=7),
    ]
    text = qos_to_yaml(profiles)
    assert yaml.safe_load(text)[1]['deadline'] == {'sec': 1, 'nsec': 500_000_000}
    assert yaml.safe_load(text)[1]['lifespan'] == {'sec': 0, 'nsec': 7}
    assert qos_from_yaml(text) == profiles
    assert qos_to_yaml([]) == ''
    assert qos_from_yaml('') == []
    with pytest.raises(ValueError, match='offered_qos_profiles'):
        qos_from_yaml('just a string')


def test_offline_bags_offer_what_the_loop_publishers_offer():
    """The offer the offline bag writes is what the recorder makes of the nodes' profile."""
    pytest.importorskip('rclpy')
    from ehs_bringup.recorder_capture import MSG_CLASSES, offered_qos
    from ehs_runtime import contract

    # History, depth, reliability, durability (an rclpy profile's own durations are 0 =
    # "default"; the graph reports them as infinite).
    assert offered_qos(contract.LOOP_QOS)[:4] == LOOP_QOS_OFFER[:4]
    # The recorder can subscribe to every topic of the contract with its message class.
    assert set(MSG_CLASSES) == set(TOPIC_TYPES.values())
    for msgtype, cls in MSG_CLASSES.items():
        package = cls.__module__.split('.')[0]
        assert msgtype == f'{package}/msg/{cls.__name__}'


def test_writer_never_overwrites_and_names_state_errors(tmp_path: Path):
    bag = BagWriter(tmp_path / 'b').open()
    channel = bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    with pytest.raises(BagStateError, match='already'):
        bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    with pytest.raises(BagStateError, match='channel 99'):
        bag.write(99, 0, b'')
    with pytest.raises(BagStateError, match='channel 42'):
        bag.write_many([(0, 42, b'')])
    with pytest.raises(KeyError, match='not in the ROS 2 Jazzy typestore'):
        bag.add_topic('/x', 'no_msgs/msg/Nothing')
    bag.write(
        channel,
        0,
        typestore().serialize_cdr(
            _message('rosgraph_msgs/msg/Clock', 0, 0), 'rosgraph_msgs/msg/Clock'
        ),
    )
    bag.close()
    with pytest.raises(BagStateError, match='closed'):
        bag.write(channel, 1, b'')
    with pytest.raises(BagExistsError, match='never overwritten'):
        BagWriter(tmp_path / 'b').open()
    with pytest.raises(ValueError, match='compression'):
        BagWriter(tmp_path / 'c', compression='gzip')
    with pytest.raises(TypeError, match='strings'):
        BagWriter(tmp_path / 'd', custom_data={'n': 1})
    assert validate(tmp_path / 'b') == []


def test_empty_bag_is_valid(tmp_path: Path):
    with BagWriter(tmp_path / 'empty') as bag:
        bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [LOOP_QOS_OFFER])
    info = read_metadata(tmp_path / 'empty')
    assert info['message_count'] == 0
    assert info['duration'] == {'nanoseconds': 0}
    assert validate(tmp_path / 'empty') == []


def test_bag_cut_short_is_salvaged_up_to_the_last_flush(tmp_path: Path, capsys):
    store = typestore()
    bag = BagWriter(tmp_path / 'cut', custom_data={'scenario': 'demo'}, chunk_size=4096).open()
    channel = bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [LOOP_QOS_OFFER])
    clock = 'rosgraph_msgs/msg/Clock'
    for k in range(2000):
        bag.write(channel, k * T_NS, store.serialize_cdr(_message(clock, k * T_NS, k), clock))
        if k == 1499:
            bag.flush()
    bag.abort()  # like SIGKILL: no summary, no metadata.yaml, the open chunk never written
    mcap_file = tmp_path / 'cut' / 'cut_0.mcap'
    with open(mcap_file, 'r+b') as stream:  # and a record cut in the middle
        stream.truncate(mcap_file.stat().st_size - 7)
    with pytest.raises(BagFormatError, match='ehs_bag_recover'):
        read_metadata(tmp_path / 'cut')
    found = salvage(tmp_path / 'cut')
    assert not found.complete
    assert 'cut short' in found.stop_reason
    assert found.custom_data == {'scenario': 'demo'}
    kept = len(found.messages)
    assert 1000 < kept < 2000  # everything up to the last complete chunk
    assert recover_main([str(tmp_path / 'cut')]) == 0
    report = capsys.readouterr().out
    assert f'saved {kept} messages on 1 topics' in report
    out = tmp_path / 'cut_recovered'
    assert validate(out) == []
    info = read_metadata(out)
    assert info['message_count'] == kept
    assert info['custom_data']['scenario'] == 'demo'
    assert info['custom_data']['recovered_from'].endswith('cut_0.mcap')
    with Reader(out) as reader:
        stamps = [t for _, t, _ in reader.messages()]
    assert stamps == [k * T_NS for k in range(kept)]
    # A complete bag: nothing to recover, unless forced.
    assert recover_main([str(out)]) == 0
    assert 'nothing to recover' in capsys.readouterr().out
    again, info2 = recover(out, tmp_path / 'again')
    assert again.complete
    assert info2['message_count'] == kept


def test_salvage_stops_at_a_chunk_whose_crc_is_wrong(tmp_path: Path):
    store = typestore()
    clock = 'rosgraph_msgs/msg/Clock'
    with BagWriter(tmp_path / 'bad', compression='none', chunk_size=4096) as bag:
        channel = bag.add_topic('/clock', clock, [LOOP_QOS_OFFER])
        for k in range(1000):
            bag.write(channel, k * T_NS, store.serialize_cdr(_message(clock, k * T_NS, k), clock))
    mcap_file = tmp_path / 'bad' / 'bad_0.mcap'
    with open(mcap_file, 'rb') as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    assert len(chunks) > 3
    second = chunks[1]
    data = bytearray(mcap_file.read_bytes())
    data[second.chunk_start_offset + second.chunk_length - 10] ^= 0xFF  # a message's bytes
    mcap_file.write_bytes(bytes(data))
    found = salvage(tmp_path / 'bad')
    assert not found.complete
    assert 'crc' in found.stop_reason
    assert found.chunks == 1
    assert found.good_bytes == second.chunk_start_offset
    assert [m[1] for m in found.messages] == [
        k * T_NS for k in range(chunks[0].message_end_time // T_NS + 1)
    ]


def test_recover_rejects_what_is_not_mcap(tmp_path: Path):
    (tmp_path / 'x').mkdir()
    (tmp_path / 'x' / 'x_0.mcap').write_bytes(b'not an mcap file at all')
    with pytest.raises(BagFormatError, match='bad magic'):
        salvage(tmp_path / 'x')
    assert recover_main([str(tmp_path / 'x')]) == 2


def test_reader_takes_big_endian_cdr_and_names_a_malformed_message(tmp_path: Path):
    """The bag reader decodes with the nodes' little-endian CDR readers; other encodings
    (a big-endian publisher) give the same signals, and a truncated message is an error."""
    from dataclasses import replace

    from ehs_workbench.bag.offline import write_offline_bag
    from ehs_workbench.bag.run import load_run
    from ehs_workbench.offline import run_offline
    from ehs_workbench.scenario import load_scenario

    scenario = replace(load_scenario('case1'), duration=0.05)
    little = tmp_path / 'little'
    write_offline_bag(run_offline(scenario, 'seso_bc'), scenario, little)
    store = typestore()

    def rewrite(target: Path, change) -> Path:
        custom = read_metadata(little)['custom_data']
        with BagWriter(target, custom_data=custom) as bag, Reader(little) as reader:
            ids = {c.id: bag.add_topic(c.topic, c.msgtype) for c in reader.connections}
            for conn, t_ns, raw in reader.messages():
                bag.write(ids[conn.id], t_ns, change(conn, t_ns, raw))
        return target

    def big_endian(conn, _t_ns, raw):
        msg = store.deserialize_cdr(raw, conn.msgtype)
        return store.serialize_cdr(msg, conn.msgtype, little_endian=False)

    big = rewrite(tmp_path / 'big', big_endian)
    with Reader(big) as reader:
        assert all(raw[1] == 0 for _c, _t, raw in reader.messages())  # CDR_BE headers
    expected, got = load_run(little).signals, load_run(big).signals
    assert set(got) == set(expected)
    for name, values in expected.items():
        assert got[name].tobytes() == values.tobytes(), name

    def cut_encoder(conn, t_ns, raw):
        return raw[:-5] if conn.topic == '/ehs/encoder' and t_ns == 3_000_000 else raw

    with pytest.raises(BagFormatError, match='/ehs/encoder message is malformed'):
        load_run(rewrite(tmp_path / 'cut', cut_encoder))


def test_recording_doc_examples_run(tmp_path: Path):
    from dataclasses import replace

    from ehs_workbench.bag.offline import write_offline_bag
    from ehs_workbench.offline import run_offline
    from ehs_workbench.scenario import load_scenario

    scenario = replace(load_scenario('case1'), duration=0.2)
    bag = tmp_path / 'case1_proposed_20260102-030405'
    write_offline_bag(run_offline(scenario, 'proposed'), scenario, bag)
    blocks = re.findall(r'```python\n(.*?)```', DOC.read_text(encoding='utf-8'), re.S)
    assert len(blocks) >= 4
    namespace: dict = {'BAG': str(bag)}
    for block in blocks:  # in order: later examples use names of earlier ones
        exec(compile(block, str(DOC), 'exec'), namespace)
    assert namespace['info']['version'] == 9
    assert namespace['counts']['/ehs/encoder'] == 200
    assert 'case1' in namespace['doc']
