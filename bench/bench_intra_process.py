# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""What a raw publication costs in rclpy + Fast DDS, by where its readers are
(why ``ehs_runtime.intra_process`` exists; docs/notes/2026-realtime-notebook.md item 13).

One sensor_msgs/JointState of one joint, published raw (``publish_raw``) in a loop, µs per
publication (best of ``--repeat`` blocks of ``--count``):

- no reader;
- one reader in the same process, taken after each block (and the take, µs per message);
- one reader in the same process that is never taken, block after block as its history
  (KEEP_LAST, depth 10 000 as the loop topics) fills;
- one reader in another process (spun by it), paced at one publication per 0.5 ms as the
  loop's messages are (the pacing sleep measured alone and taken off).

Each runs in its own ROS domain, localhost only::

    .venv/bin/python bench/bench_intra_process.py [--count 2500] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

_QOS_DEPTH = 10_000
_PACE_S = 0.0005


def _setup(name: str):
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node(name)
    qos = QoSProfile(
        depth=_QOS_DEPTH, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
    )
    msg = JointState()
    msg.name = ['hra_joint']
    msg.position = [0.1]
    return rclpy, node, qos, JointState, serialize_message(msg)


def _per_call_us(fn, count: int) -> float:
    t0 = time.perf_counter()
    for _ in range(count):
        fn()
    return (time.perf_counter() - t0) / count * 1e6


def _wait_matched(pub, n: int, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while pub.get_subscription_count() < n:
        if time.monotonic() > deadline:
            raise SystemExit('the reader never matched')
        time.sleep(0.01)


def _reader(seconds: float) -> int:
    """The other process: take everything on the topic for ``seconds``."""
    rclpy, node, qos, msg_type, _buf = _setup('bench_reader')
    got = [0]
    node.create_subscription(
        msg_type, 'bench_topic', lambda _b: got.__setitem__(0, got[0] + 1), qos, raw=True
    )
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(f'reader took {got[0]}', file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--count', type=int, default=2500, help='publications per block')
    parser.add_argument('--repeat', type=int, default=3, help='blocks (the best is shown)')
    parser.add_argument('--reader', type=float, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.reader is not None:
        return _reader(args.reader)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', '87')
    print(f'load average {os.getloadavg()[0]:.2f}; compare with bench/bench_offline.py')
    rclpy, node, qos, msg_type, buf = _setup('bench_writer')
    pub = node.create_publisher(msg_type, 'bench_topic', qos)
    publish = pub.handle.publish_raw
    n, reps = args.count, args.repeat

    alone = min(_per_call_us(lambda: publish(buf), n) for _ in range(reps))
    print(f'{"no reader:":31}{alone:6.1f} µs per publish')

    sub = node.create_subscription(msg_type, 'bench_topic', lambda _b: None, qos, raw=True)
    _wait_matched(pub, 1)
    best_pub, best_take = [], []
    for _ in range(reps):
        best_pub.append(_per_call_us(lambda: publish(buf), n))
        t0 = time.perf_counter()
        taken = 0
        while sub.handle.take_message(msg_type, True) is not None:
            taken += 1
        best_take.append((time.perf_counter() - t0) / max(taken, 1) * 1e6)
    take = min(best_take)
    print(
        f'{"one reader in the process:":31}{min(best_pub):6.1f} µs per publish, take {take:.1f} µs'
    )

    line = []
    for block in range(1, 9):
        line.append(f'{block * n}: {_per_call_us(lambda: publish(buf), n):.0f}')
    print(f'{"the same reader never taken:":31}µs per publish as its history fills')
    print(f'{"(publications so far: µs)":31}' + ', '.join(line))
    node.destroy_subscription(sub)

    seconds = reps * n * _PACE_S * 1.6 + 8.0
    other = subprocess.Popen(
        [sys.executable, __file__, '--reader', str(seconds)], stderr=subprocess.PIPE, text=True
    )
    _wait_matched(pub, 1, timeout=20.0)
    time.sleep(0.5)
    pace = min(_per_call_us(lambda: time.sleep(_PACE_S), n) for _ in range(reps))

    def paced() -> None:
        publish(buf)
        time.sleep(_PACE_S)

    remote = min(_per_call_us(paced, n) for _ in range(reps)) - pace
    print(
        f'{"one reader in another process:":31}{remote:6.1f} µs per publish '
        f'(paced: the sleep alone, {pace:.0f} µs, taken off)'
    )
    other.wait(timeout=seconds + 30)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
