# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Per-message cost of the MCAP writers a recorder can use, on the recorder's workload.

The workload is one lockstep sample's ten messages (the CDR bytes of the loop topics,
52-156 B each), repeated for ``--samples`` samples, written with log time = stamp. Measured
(CPU time, best of ``--repeat``):

- ``rosbags``: ``rosbags.rosbag2.Writer`` (version 9, MCAP storage, chunks uncompressed);
- ``mcap-none`` / ``mcap-zstd`` / ``mcap-lz4``: ``mcap.writer.Writer`` with that chunk
  compression;
- ``bag_writer``: :class:`ehs_bringup.bag_writer.BagWriter` (mcap, zstd), through the
  recorder's path :meth:`~ehs_bringup.bag_writer.BagWriter.write_many`.

Run ``python -m ehs_bringup.bag_bench``; docs/recording.md quotes a run.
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

from ehs_bringup.bag_format import LOOP_QOS_OFFER, TOPIC_TYPES, resolve, typestore

__all__ = ['WRITERS', 'main', 'measure', 'workload']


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
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )
    from rosbags.rosbag2 import StoragePlugin, Writer

    inf = QosTime(9223372036, 854775807)
    qos = Qos(
        QosHistory.KEEP_LAST,
        1000,
        QosReliability.RELIABLE,
        QosDurability.VOLATILE,
        inf,
        inf,
        QosLiveliness.AUTOMATIC,
        inf,
        False,
    )
    writer = Writer(folder / 'rosbags', version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    store = typestore()
    conns = [
        (writer.add_connection(topic, msgtype, typestore=store, offered_qos_profiles=[qos]), d)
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

        from ehs_bringup.bag_writer import COMPRESSIONS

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
    from ehs_bringup.bag_writer import BagWriter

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


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='python -m ehs_bringup.bag_bench', description=__doc__.split('\n\n')[0]
    )
    parser.add_argument('--samples', type=int, default=10_000, help='lockstep samples')
    parser.add_argument('--repeat', type=int, default=5, help='best of this many runs')
    args = parser.parse_args(argv)
    sizes = [len(d) for _, _, d in workload()]
    print(f'{args.samples} samples x {len(sizes)} messages ({min(sizes)}-{max(sizes)} B)')
    for name, us in measure(args.samples, args.repeat).items():
        print(f'{name:<12} {us:6.2f} us/message')
    return 0


if __name__ == '__main__':
    sys.exit(main())
