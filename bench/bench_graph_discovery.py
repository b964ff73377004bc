# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""How long a new process takes to see a running node in the ROS graph (localhost discovery).

The figure behind ``graph_guard.DUPLICATE_WAIT``: a node is kept running in a child process;
then, ``--runs`` times, a new process imports rclpy, initialises it, creates a node and
polls ``get_node_names_and_namespaces()`` until the child's node is listed, and prints the
times from the process's start (after Python's own start-up) and from the node's creation
(min / median / max). Its own ROS domain (domain_coordinator),
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``.

Example::

    .venv/bin/python bench/bench_graph_discovery.py --runs 20
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))

from ros_harness import ManagedProcess, RosEnv, cleanup_shm, shm_files  # noqa: E402

_HOLDER = (
    'import rclpy, rclpy.node; rclpy.init(); n = rclpy.node.Node("holder", namespace="/ehs"); '
    'print("up", flush=True); rclpy.spin(n)'
)


_PROBE = """
import sys, time
t0 = time.monotonic()
import rclpy, rclpy.node
rclpy.init()
node = rclpy.node.Node('probe', namespace='/ehs')
t1 = time.monotonic()
while ('holder', '/ehs') not in [tuple(e) for e in node.get_node_names_and_namespaces()]:
    if time.monotonic() - t1 > float(sys.argv[1]):
        print('probe inf inf', flush=True)
        sys.exit(0)
    time.sleep(0.002)
t2 = time.monotonic()
print(f'probe {t2 - t0} {t2 - t1}', flush=True)
"""


def _measure(env: dict[str, str], timeout: float) -> tuple[float, float]:
    """A new process (import, init, node) polls the graph until the holder is listed."""
    probe = ManagedProcess([sys.executable, '-c', _PROBE, str(timeout)], env, name='probe')
    try:
        found = probe.wait_for_line(r'^probe (\S+) (\S+)$', timeout=timeout + 60.0)
    finally:
        probe.stop()
    return float(found.group(1)), float(found.group(2))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=20)
    parser.add_argument('--timeout', type=float, default=5.0)
    args = parser.parse_args()
    import domain_coordinator

    before = shm_files()
    with domain_coordinator.domain_id() as domain_id:
        env = RosEnv.create(domain_id, Path('/tmp') / f'bench_graph_{os.getpid()}')
        holder = ManagedProcess([sys.executable, '-c', _HOLDER], env.env, name='holder')
        try:
            holder.wait_for_line('^up$', timeout=30.0)
            results = [_measure(env.env, args.timeout) for _ in range(args.runs)]
        finally:
            holder.stop()
    cleanup_shm(before)
    print('from the node [ms]:', ' '.join(f'{r[1] * 1e3:.0f}' for r in results))
    for label, values in (
        ('from the start', [r[0] for r in results]),
        ('from the node', [r[1] for r in results]),
    ):
        ms = sorted(v * 1e3 for v in values)
        print(
            f'{label:>16}: min {ms[0]:.1f} ms, median {statistics.median(ms):.1f} ms, '
            f'max {ms[-1]:.1f} ms over {len(ms)} runs; '
            + ', '.join(f'{sum(v <= w for v in ms)} within {w:g} ms' for w in (250, 500, 1000))
        )
    return 0


if __name__ == '__main__':
    sys.exit(main())
