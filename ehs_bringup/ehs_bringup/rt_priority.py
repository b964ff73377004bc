# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Real-time scheduling of the loop processes in a real-time run.

A rig's control loop runs at a real-time priority so that a recorder, a viewer or anything
else on the machine cannot delay a sample: ros2_control's controller manager asks for
``SCHED_FIFO`` priority 50 and warns when it may not. ``ehs_launch --realtime`` does the same
for the actuator and the control nodes (the emulated board :data:`BOARD_ABOVE` higher: it
stands for hardware), the way a ROS launch file does it,
with a ``chrt --fifo N`` prefix on their command lines. The recorder runs
:data:`RECORDER_BELOW` priorities lower, so that nothing else on the machine can starve it
(nothing recorded may be lost) but it never delays a sample; the live view and the launcher
stay at normal priority and take what is left (docs/realtime.md).

A process may only ask for ``SCHED_FIFO`` with CAP_SYS_NICE or an ``RLIMIT_RTPRIO`` limit
(``/etc/security/limits.conf``: ``@realtime - rtprio 98``). Without it the run goes on at
normal priority, with one warning that says so. The kernel's real-time throttling
(``/proc/sys/kernel/sched_rt_runtime_us``, 95 % by default) still leaves the rest of the
machine some time if a loop process ever spins.
"""

from __future__ import annotations

import os
import shutil

__all__ = [
    'BOARD_ABOVE',
    'DEFAULT_PRIORITY',
    'RECORDER_BELOW',
    'board_priority',
    'fifo_prefix',
    'recorder_priority',
]

#: ros2_control's default for the controller manager's thread.
DEFAULT_PRIORITY = 50
#: The recorder runs this far below the loop: above everything else on the machine (nothing
#: recorded may be lost), never ahead of the loop.
RECORDER_BELOW = 10


#: The emulated board runs this far above the loop: it stands for hardware, which the host's
#: software never delays (at the loop's priority the loop could starve it).
BOARD_ABOVE = 10


def board_priority(loop_priority: int) -> int:
    """The emulated board's SCHED_FIFO priority for a loop at ``loop_priority`` (0: none)."""
    return 0 if loop_priority == 0 else min(99, loop_priority + BOARD_ABOVE)


def recorder_priority(loop_priority: int) -> int:
    """The recorder's SCHED_FIFO priority for a loop at ``loop_priority`` (0: none)."""
    return 0 if loop_priority == 0 else max(1, loop_priority - RECORDER_BELOW)


def fifo_prefix(priority: int) -> tuple[list[str], str | None]:
    """The command-line prefix that runs a child at ``SCHED_FIFO`` ``priority``, and a
    warning when that cannot be done here (then the prefix is empty). ``priority`` 0: none.
    """
    if priority == 0:
        return [], None
    if not 1 <= priority <= 99:
        raise ValueError(f'real-time priority must be 0 (off) or in [1, 99], got {priority}')
    chrt = shutil.which('chrt')
    if chrt is None:
        return [], 'chrt (util-linux) not found: the loop runs at normal priority'
    try:  # may this user ask for it? Try on this thread, then go back (always allowed).
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        return [], (
            f'SCHED_FIFO priority {priority} not permitted (needs CAP_SYS_NICE or an '
            'RLIMIT_RTPRIO limit): the loop runs at normal priority and may miss samples'
        )
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    return [chrt, '--fifo', str(priority)], None
