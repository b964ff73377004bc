# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The live view's CPU priority: it takes only the CPU the loop leaves (parameter ``nice``).

:func:`lower_priority` for the view in a process of its own (every thread of the process),
:func:`lower_thread_priority` for the view hosted in another node's process (its own thread
only). Both run before the WebSocket server starts its threads, which inherit the result.
"""

from __future__ import annotations

import os
import threading

__all__ = ['lower_priority', 'lower_thread_priority']


def lower_priority(nice: int) -> int:
    """Raise the niceness of every thread of this process to at least ``nice``; the result.

    On Linux a thread's niceness is its own and a new thread inherits its creator's, so every
    thread that exists now (rclpy's, DDS's) is set and the ones started later by this thread
    (the WebSocket server's) inherit it. Raising it needs no privilege; it is never lowered.
    """
    for task in os.listdir('/proc/self/task'):
        tid = int(task)
        try:
            if os.getpriority(os.PRIO_PROCESS, tid) < nice:
                os.setpriority(os.PRIO_PROCESS, tid, nice)
        except (ProcessLookupError, PermissionError):  # a thread that has just ended
            continue
    return os.getpriority(os.PRIO_PROCESS, 0)


def lower_thread_priority(nice: int) -> int:
    """Give the calling thread alone the normal scheduling class and a niceness of at least
    ``nice``; its niceness.

    For the view hosted in another node's process (:mod:`ehs_bringup.live_view_hosted_node`): the
    host's threads keep their priority (a real-time recorder's SCHED_FIFO), this thread
    leaves a real-time class if it inherited one, and the threads it starts afterwards (the
    WebSocket server's) inherit its class and niceness. Neither needs a privilege.
    """
    if os.sched_getscheduler(0) != os.SCHED_OTHER:  # 0: the calling thread
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    tid = threading.get_native_id()
    if os.getpriority(os.PRIO_PROCESS, tid) < nice:
        os.setpriority(os.PRIO_PROCESS, tid, nice)
    return os.getpriority(os.PRIO_PROCESS, tid)
