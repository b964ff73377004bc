# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The composed container's command-line options and environment switches.

Shared by :mod:`ehs_bringup.container`, which reads them, and ``ehs_launch``, which sets them;
importing this module needs no ROS.
"""

from __future__ import annotations

__all__ = [
    'CONTROL_OPTION',
    'DIRECT_LOOP_ENV',
    'DRIVER_OPTION',
    'INTRA_PROCESS_ENV',
    'RECORD_FEED_ENV',
    'RECORD_FEED_OPTION',
]

#: Environment variable: ``0`` sends the loop topics between the composed nodes through DDS
#: as between processes (for comparison, ``bench/bench_realtime.py``); default: in-process.
INTRA_PROCESS_ENV = 'EHS_INTRA_PROCESS'
#: The option that selects the control nodes only (``container.CONTROL_FACTORIES``).
CONTROL_OPTION = '--control'
#: With :data:`CONTROL_OPTION`: the valve driver too, first (the actuator on a board).
DRIVER_OPTION = '--driver'
#: Environment variable: ``0`` runs the composed driver and control nodes on the spin loop,
#: the driver reading the board in a thread of its own (for comparison,
#: ``bench/bench_realtime.py``); default: the direct loop (:mod:`~ehs_runtime.direct_loop`).
DIRECT_LOOP_ENV = 'EHS_DIRECT_LOOP'
#: Environment variable: ``0`` makes ``ehs_launch`` record the composed process's topics
#: from their own DDS publications (for comparison, ``bench/bench_realtime.py``); default:
#: from ``record_feed`` (:data:`RECORD_FEED_OPTION`).
RECORD_FEED_ENV = 'EHS_RECORD_FEED'
#: Publish the nodes' loop messages on ``record_feed`` too, for a recorder that takes them
#: from there (:mod:`~ehs_runtime.record_feed`; ``ehs_launch`` sets it when it records).
RECORD_FEED_OPTION = '--record-feed'
