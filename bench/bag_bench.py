# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Per-message cost of the MCAP writers a recorder can use, and of reading a bag back.

Writers. The workload is one lockstep sample's ten messages (the CDR bytes of the loop
topics, 52-156 B each), repeated for ``--samples`` samples, written with log time = stamp.
Measured (CPU time, best of ``--repeat``):

- ``rosbags``: ``rosbags.rosbag2.Writer`` (version 9, MCAP storage, chunks uncompressed);
- ``mcap-none`` / ``mcap-zstd`` / ``mcap-lz4``: ``mcap.writer.Writer`` with that chunk
  compression;
- ``bag_writer``: :class:`ehs_workbench.bag.writer.BagWriter` (mcap, zstd), through the
  recorder's path :meth:`~ehs_workbench.bag.writer.BagWriter.write_many`.

Reader. The bag of an offline run of case 1 with the proposed controller (10 s, ~100 000
messages, :func:`ehs_workbench.bag.offline.write_offline_bag`), read by
:func:`ehs_workbench.bag.run.load_run` (CPU time, best of ``--repeat``), beside its parts:
iterating the raw messages with rosbags, and decoding the loop topics with rosbags'
deserializer or with :mod:`ehs_runtime.wire` (what ``load_run`` uses).

Run ``.venv/bin/python bench/bag_bench.py``; docs/recording.md quotes a run.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from ehs_runtime.contract import TOPIC_TYPES, resolve
from ehs_workbench.bag.format import LOOP_QOS_OFFER, typestore

__all__ = ['WRITERS', 'main', 'measure', 'measure_reader', 'workload']


def workload() -> list[tuple[str, str, bytes]]:
    """``(topic, type, CDR bytes)`` of one sample's loop messages (rosbags-serialized)."""
    store = typestore()
    t = store.types
    stamp = t['builtin_interfaces/msg/Time'](sec=3, nanosec=4_000_000)
    header = t['std_msgs/msg/Header'](stamp=stamp, frame_id='')
    empty = np.empty(0)

    def joint(names: list[str], position: Sequence[float] = (), effort: Sequence[float] = ()):
        return t['sensor_msgs/msg/JointState'](
            header=header,
            name=names,
            position=np.array(position, dtype=float),
            velocity=empty,
            effort=np.array(effort, dtype=float),
        )

    point = t['trajectory_msgs/msg/JointTrajectoryPoint'](
        positions=np.array([0.1]),
        velocities=np.array([0.2]),
        accelerations=np.array([0.3]),
        effort=empty,
        time_from_start=t['builtin_interfaces/msg/Duration'](sec=0, nanosec=0),
    )
    traj = t['trajectory_msgs/msg/JointTrajectory'](
        header=header, joint_names=['hra_joint'], points=[point]
    )
    pressure = t['sensor_msgs/msg/FluidPressure'](
        header=header, fluid_pressure=5.0e6, variance=0.0
    )
    msgs = {
        'encoder': joint(['hra_joint'], [0.1]),
        'pressure/a': pressure,
        'pressure/b': pressure,
        'sim/truth': joint(['x1', 'x2', 'x3', 'd1', 'd2'], [1.0] * 5),
        '/clock': t['rosgraph_msgs/msg/Clock'](clock=stamp),
        'valve/applied': joint(['servo_valve'], effort=[1.0]),
        'reference/raw': traj,
        'reference/planned': traj,
        'estimate': joint(['x1', 'x3', 'x2_hat', 'd1_hat', 'x3_hat', 'd2_hat'], [1.0] * 6),
        'valve/command': joint(['servo_valve'], effort=[1.0]),
    }
    return [
        (resolve(topic), TOPIC_TYPES[topic], store.serialize_cdr(msg, TOPIC_TYPES[topic]))
        for topic, msg in msgs.items()
    ]


def _rosbags(folder: Path, items: list[tuple[str, str, bytes]], samples: int) -> float:
    from rosbags.rosbag2 import StoragePlugin, Writer

    writer = Writer(folder / 'rosbags', version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    store = typestore()
    conns = [
        (
            writer.add_connection(
                topic, msgtype, typestore=store, offered_qos_profiles=[LOOP_QOS_OFFER]
            ),
            d,
        )
        for topic, msgtype, d in items
    ]
    write = writer.write
    t0 = time.process_time()
    for k in range(samples):
        t_ns = k * 1_000_000
        for conn, data in conns:
            write(conn, t_ns, data)
    writer.close()
    return time.process_time() - t0


def _mcap(compression: str) -> Callable[[Path, list, int], float]:
    def run(folder: Path, items: list[tuple[str, str, bytes]], samples: int) -> float:
        from mcap.writer import Writer

        from ehs_workbench.bag.writer import COMPRESSIONS

        with open(folder / f'mcap_{compression}.mcap', 'wb') as stream:
            writer = Writer(stream, compression=COMPRESSIONS[compression])
            writer.start('ros2', 'bench')
            schemas: dict[str, int] = {}
            chans = []
            for topic, msgtype, data in items:
                if msgtype not in schemas:
                    schemas[msgtype] = writer.register_schema(msgtype, 'ros2msg', b'')
                chans.append((writer.register_channel(topic, 'cdr', schemas[msgtype]), data))
            add = writer.add_message
            t0 = time.process_time()
            for k in range(samples):
                t_ns = k * 1_000_000
                for channel, data in chans:
                    add(channel, t_ns, data, t_ns)
            writer.finish()
            return time.process_time() - t0

    return run


def _bag_writer(folder: Path, items: list[tuple[str, str, bytes]], samples: int) -> float:
    from ehs_workbench.bag.writer import BagWriter

    bag = BagWriter(folder / 'bag_writer', custom_data={'bench': 'yes'}).open()
    chans = [(bag.add_topic(topic, msgtype, [LOOP_QOS_OFFER]), d) for topic, msgtype, d in items]
    t0 = time.process_time()
    for k in range(0, samples, 10):  # batches of 10 samples, as the recorder takes them
        batch = [
            ((k + j) * 1_000_000, channel, data) for j in range(10) for channel, data in chans
        ]
        bag.write_many(batch)
    bag.close()
    return time.process_time() - t0


#: The writers measured, by name.
WRITERS: dict[str, Callable[[Path, list, int], float]] = {
    'rosbags': _rosbags,
    'mcap-none': _mcap('none'),
    'mcap-zstd': _mcap('zstd'),
    'mcap-lz4': _mcap('lz4'),
    'bag_writer': _bag_writer,
}


def measure(samples: int = 10_000, repeat: int = 5) -> dict[str, float]:
    """Best-of-``repeat`` CPU µs per message of each writer (including close)."""
    items = workload()
    out: dict[str, float] = {}
    for name, run in WRITERS.items():
        best = float('inf')
        for _ in range(repeat):
            folder = Path(tempfile.mkdtemp(prefix='ehs_bag_bench_'))
            try:
                best = min(best, run(folder, items, samples))
            finally:
                shutil.rmtree(folder, ignore_errors=True)
        out[name] = 1e6 * best / (samples * len(items))
    return out


def _best(run: Callable[[], object], repeat: int) -> float:
    best = float('inf')
    for _ in range(repeat):
        t0 = time.process_time()
        run()
        best = min(best, time.process_time() - t0)
    return best


def measure_reader(repeat: int = 3) -> tuple[int, dict[str, float]]:
    """Messages of the case-1 bag and the best-of-``repeat`` CPU µs per message of reading it."""
    from rosbags.rosbag2 import Reader

    from ehs_runtime import wire
    from ehs_workbench.bag.offline import write_offline_bag
    from ehs_workbench.bag.run import load_run
    from ehs_workbench.offline import run_offline
    from ehs_workbench.scenario import load_scenario

    scenario = load_scenario('case1')
    folder = Path(tempfile.mkdtemp(prefix='ehs_bag_bench_'))
    try:
        bag = folder / 'case1_proposed'
        n = write_offline_bag(run_offline(scenario, 'proposed'), scenario, bag)['message_count']
        store = typestore()
        wire_readers = {
            'sensor_msgs/msg/JointState': wire.read_joint_state,
            'sensor_msgs/msg/FluidPressure': wire.read_fluid_pressure,
            'trajectory_msgs/msg/JointTrajectory': wire.read_trajectory_point,
            'rosgraph_msgs/msg/Clock': wire.read_clock,
        }

        def iterate() -> None:
            with Reader(bag) as reader:
                for _conn, _t, _raw in reader.messages():
                    pass

        def rosbags_decode() -> None:
            with Reader(bag) as reader:
                for conn, _t, raw in reader.messages():
                    if conn.msgtype in wire_readers:
                        store.deserialize_cdr(raw, conn.msgtype)

        def wire_decode() -> None:
            with Reader(bag) as reader:
                for conn, _t, raw in reader.messages():
                    read = wire_readers.get(conn.msgtype)
                    if read is not None:
                        read(raw)

        runs = {
            'load_run': lambda: load_run(bag),
            'rosbags iterate': iterate,
            '+ rosbags decode': rosbags_decode,
            '+ wire decode': wire_decode,
        }
        return n, {name: 1e6 * _best(run, repeat) / n for name, run in runs.items()}
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='bench/bag_bench.py', description=__doc__.split('\n\n')[0]
    )
    parser.add_argument('--samples', type=int, default=10_000, help='lockstep samples')
    parser.add_argument('--repeat', type=int, default=5, help='best of this many runs')
    parser.add_argument('--no-write', action='store_true', help='skip the writers')
    parser.add_argument('--no-read', action='store_true', help='skip the reader')
    args = parser.parse_args(argv)
    if not args.no_write:
        sizes = [len(d) for _, _, d in workload()]
        mix = f'{len(sizes)} messages ({min(sizes)}-{max(sizes)} B)'
        print(f'writers: {args.samples} samples x {mix}')
        for name, us in measure(args.samples, args.repeat).items():
            print(f'  {name:<16} {us:6.2f} us/message')
    if not args.no_read:
        n, figures = measure_reader(max(1, min(args.repeat, 3)))
        print(f'reader: offline bag of case1 / proposed, {n} messages')
        for name, us in figures.items():
            print(f'  {name:<16} {us:6.2f} us/message')
    return 0


if __name__ == '__main__':
    sys.exit(main())
