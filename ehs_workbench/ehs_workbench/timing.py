# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Command timing of a real-time run, per sample, at the actuator (docs/realtime.md).

The actuator reports on ``valve/applied`` the voltage it applied over each period
``[t_j, t_j + T]``. A command stamped ``t_i`` (computed from the sensors of sample ``i``)
takes effect at the first period ``j`` whose applied voltage is that command's (saturated at
the actuator's limit). Its **latency** is ``t_j − t_i``, on the actuator's own time base and
in whole periods, since the actuator picks a command up at its ticks: the simulated plant in
real-time mode takes the latest command at the tick after the sensors it answers, so the
shortest latency is ``T``. A sample is **late** when its command was not applied from the
next period on: later, or never (dropped, or overtaken by a newer one). **Overruns** are the
actuator samples missing from the engaged span (ticks whose sensors were not published).

A hardware actuator (the valve driver) reports more: which command each applied value came
from and when the valve switched (docs/topic_contract.md, *A switch inside a period*). Its
commands are then timed exactly: a command takes effect when the valve switched to it (on a
board that writes the DAC on arrival, inside the period), its latency is that instant minus
its stamp, and it is late when it took effect after the next sample (it missed its period).

ROS-free: the input is the stamp → value maps of one run (:func:`command_timing`), or a bag
(:func:`bag_timing`).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ehs_runtime import contract, wire

__all__ = ['TIMING_KEYS', 'bag_timing', 'command_timing', 'note_applied']

#: The keys of :func:`command_timing`'s result (the ``--json`` meta of a real-time run).
TIMING_KEYS = (
    'latency_p50_s',
    'latency_p99_s',
    'latency_max_s',
    'late_fraction',
    'overruns',
    'engaged_samples',
)
#: Commands this many periods old are still looked for in an applied voltage.
_HORIZON = 50


def _matches(applied: float, command: float) -> bool:
    """The applied voltage is this command's (equal, or the command saturated)."""
    if applied == command:
        return True
    return applied != 0.0 and abs(applied) < abs(command) and (applied > 0) == (command > 0)


def command_timing(
    engaged: list[int],
    commands: Mapping[int, float],
    applied: Mapping[int, float],
    period_ns: int,
    effect: Mapping[int, int] | None = None,
) -> dict[str, Any]:
    """Latency percentiles [s], late fraction and overruns of the ``engaged`` stamps.

    ``commands``: command stamp → volts; ``applied``: period start stamp → volts;
    ``effect``: command stamp → when the valve switched to it [ns], as a hardware actuator
    reports it (then ``commands`` and ``applied`` are not needed for the timing).
    """
    stamps = sorted(engaged)
    if not stamps:
        return dict.fromkeys(TIMING_KEYS, None)
    span = (stamps[-1] - stamps[0]) // period_ns + 1
    taken: dict[int, int] = {}  # command stamp -> when it took effect
    if effect is not None:
        taken = {i: effect[i] for i in stamps if i in effect}
    for j in range(stamps[0], stamps[-1] + (_HORIZON + 1) * period_ns, period_ns):
        if effect is not None or j not in applied:
            continue
        u = applied[j]
        for back in range(1, _HORIZON + 1):  # the newest command that fits, from t_(j-1) back
            i = j - back * period_ns
            if i in commands and _matches(u, commands[i]):
                taken.setdefault(i, j)
                break
    latency = np.array([(taken[i] - i) / 1e9 for i in stamps if i in taken])
    if effect is None:  # whole periods: applied from the next period on, or late
        late = sum(1 for i in stamps if taken.get(i, -1) - i != period_ns)
    else:  # the instant of the switch: by the next sample, or late
        late = sum(1 for i in stamps if i not in taken or taken[i] - i > period_ns)
    result: dict[str, Any] = {
        'late_fraction': late / len(stamps),
        'overruns': int(span - len(stamps)),
        'engaged_samples': len(stamps),
    }
    if latency.size:
        result['latency_p50_s'] = float(np.percentile(latency, 50))
        result['latency_p99_s'] = float(np.percentile(latency, 99))
        result['latency_max_s'] = float(latency.max())
    else:
        result.update(latency_p50_s=None, latency_p99_s=None, latency_max_s=None)
    return result


def bag_timing(path: str | Path, period_ns: int, namespace: str = contract.NAMESPACE) -> dict:
    """:func:`command_timing` of a recorded run (engaged = the samples with a reference)."""
    from rosbags.rosbag2 import Reader

    names = {
        contract.resolve(t, namespace): t
        for t in (
            contract.TOPIC_ENCODER,
            contract.TOPIC_REFERENCE_RAW,
            contract.TOPIC_VALVE_COMMAND,
            contract.TOPIC_VALVE_APPLIED,
        )
    }
    encoder: set[int] = set()
    engaged: list[int] = []
    commands: dict[int, float] = {}
    applied: dict[int, float] = {}
    effect: dict[int, int] = {}  # a hardware actuator's report: command stamp -> switch time
    with Reader(Path(path)) as reader:
        conns = [c for c in reader.connections if c.topic in names]
        for conn, _t, raw in reader.messages(connections=conns):
            topic = names[conn.topic]
            if topic == contract.TOPIC_REFERENCE_RAW:
                engaged.append(wire.read_trajectory_point(raw)[0])
                continue
            t, _names, _position, _velocity, effort = wire.read_joint_state(raw)
            if topic == contract.TOPIC_ENCODER:
                encoder.add(t)
            elif topic == contract.TOPIC_VALVE_APPLIED:
                note_applied(applied, effect, t, effort, period_ns)
            elif effort:
                commands[t] = effort[0]
    return command_timing(
        [s for s in engaged if s in encoder],
        commands,
        applied,
        period_ns,
        effect if effect else None,
    )


_DETAILED = len(contract.APPLIED_DETAIL_NAMES)


def note_applied(
    applied: dict[int, float],
    effect: dict[int, int],
    t: int,
    effort: tuple[float, ...],
    period_ns: int,
) -> None:
    """One ``valve/applied`` of the period at ``t``: a hardware actuator's detailed report
    goes to ``effect`` (when its command took effect), a plain one to ``applied``."""
    if len(effort) == _DETAILED:
        _note_effect(effect, t, effort, period_ns)
    elif effort:
        applied[t] = effort[0]


def _note_effect(
    effect: dict[int, int], t: int, effort: tuple[float, ...], period_ns: int
) -> None:
    """A detailed report of the period ``[t, t + T]``: the command that ``after`` came from
    took effect at the switch inside it, or, without a switch inside (``next_tick`` switches
    on the grid; or the same value again), it held over the whole period: from ``t``. Keep
    the earliest."""
    offset, command_stamp = effort[3], effort[4]
    if command_stamp != command_stamp:  # NaN: the board's own safe value
        return
    at = t + (round(offset * 1e9) if offset == offset else 0)
    i = round(command_stamp)
    if i not in effect or at < effect[i]:
        effect[i] = at
