# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Which ``valve/command`` answers a published sample (docs/topic_contract.md), ROS-free.

:class:`CommandJudge` remembers the newest published samples by stamp, takes a decoded
``valve/command`` (:mod:`ehs_runtime.wire`), judges its stamp
(:func:`~ehs_hardware.safety.command_verdict`) and counts what it ignores; it measures the
sensor→command latency of the commands taken.
"""

from __future__ import annotations

import collections

from ehs_hardware.backend import SensorReading
from ehs_hardware.safety import CommandVerdict, command_verdict
from ehs_runtime import contract, wire

__all__ = ['REMEMBERED_SAMPLES', 'CommandJudge']

#: Samples (stamp -> sample) and sent commands (seq -> stamp) remembered.
REMEMBERED_SAMPLES = 64

_VALVE = contract.VALVE_NAME.encode()


class CommandJudge:
    """The verdict on each ``valve/command`` against the published samples.

    ``counters`` is the actuator's counter table: a command ignored is counted in it by its
    cause (``malformed_commands``, ``wrong_joint_commands``, ``empty_commands`` or the
    :class:`~ehs_hardware.safety.CommandVerdict`).
    """

    def __init__(self, period_ns: int, max_command_age: float, counters: dict[str, int]) -> None:
        self._max_age_ns = round(max_command_age * period_ns)
        self.counters = counters
        self.samples: collections.OrderedDict[int, SensorReading] = collections.OrderedDict()
        self.last_valid_stamp: int | None = None
        self._lat_sum = self._lat_max = 0.0
        self._lat_n = 0

    def remember(self, stamp: int, r: SensorReading) -> None:
        """``r`` was published with ``stamp``: a command may answer it."""
        samples = self.samples
        samples[stamp] = r
        while len(samples) > REMEMBERED_SAMPLES:
            samples.popitem(last=False)

    def malformed(self) -> None:
        """A ``valve/command`` that is not a JointState: ignored, counted."""
        self.counters['malformed_commands'] += 1

    def judge(
        self, fields: wire.JointStateFields, newest_stamp: int | None
    ) -> tuple[int, float] | None:
        """``(stamp, volts)`` of a command (its fields, :func:`~ehs_runtime.wire.
        read_joint_state`) with a valid stamp (the volts possibly non-finite), None for one
        ignored (counted)."""
        c = self.counters
        t_ns, names, _position, _velocity, effort = fields
        if names and _VALVE not in names:
            c['wrong_joint_commands'] += 1
            return None
        u = wire.labelled(names, effort, _VALVE)
        if not effort or (names and len(effort) <= names.index(_VALVE)):
            c['empty_commands'] += 1
            return None
        verdict = command_verdict(
            t_ns,
            newest_stamp,
            self.last_valid_stamp,
            self._max_age_ns,
            t_ns in self.samples,
        )
        if verdict != CommandVerdict.VALID:
            c[verdict] += 1
            return None
        return t_ns, u

    def accept(self, stamp: int, now_ns: int) -> SensorReading:
        """A valid command stamped ``stamp`` taken at ``now_ns``: the sample it answers."""
        answered = self.samples[stamp]
        latency = (now_ns - answered.received_ns) * 1e-9
        self._lat_sum += latency
        self._lat_max = max(self._lat_max, latency)
        self._lat_n += 1
        self.last_valid_stamp = stamp
        return answered

    def take_latency(self) -> dict[str, object]:
        """Mean and max latency [s] of the commands taken since the last call (none: {})."""
        values: dict[str, object] = {}
        if self._lat_n:
            values['latency_mean_s'] = self._lat_sum / self._lat_n
            values['latency_max_s'] = self._lat_max
        self._lat_sum = self._lat_max = 0.0
        self._lat_n = 0
        return values
