# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Cost of a suppressed log message: rclpy's ``throttle_duration_sec`` against
:class:`ehs_runtime.throttled_log.ThrottledLog` (docs/realtime.md).

rclpy inspects the caller's frame on every call, also when its throttle then suppresses the
message; a node that logs once per 1 ms sample pays that every period::

    .venv/bin/python bench/bench_log_throttle.py [--calls 300]
"""

from __future__ import annotations

import argparse
import os
import time

import rclpy
from rclpy.node import Node

from ehs_runtime.throttled_log import ThrottledLog


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--calls', type=int, default=300)
    n = parser.parse_args().calls
    rclpy.init()
    try:
        node = Node('bench_log_throttle')
        logger = node.get_logger()
        logger.error('bench: first message (let through by both)', throttle_duration_sec=60.0)
        t0 = time.perf_counter()
        for i in range(n):
            logger.error(f'bench: suppressed {i}', throttle_duration_sec=60.0)
        rclpy_us = (time.perf_counter() - t0) / n * 1e6
        ours = ThrottledLog(logger, period=60.0)
        ours.error('bench: first message (ThrottledLog)')
        t0 = time.perf_counter()
        for i in range(n):
            ours.error(f'bench: suppressed {i}')
        ours_us = (time.perf_counter() - t0) / n * 1e6
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
    load = ' '.join(f'{x:.2f}' for x in os.getloadavg())
    print(f'load average {load}; compare with bench/bench_offline.py on the same machine')
    print(f'suppressed message, rclpy throttle_duration_sec: {rclpy_us:8.1f} us per call')
    print(f'suppressed message, ThrottledLog:                {ours_us:8.2f} us per call')
    print(f'ratio {rclpy_us / ours_us:.0f}x')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
