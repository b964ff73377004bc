# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The ``/diagnostics`` status of an :class:`~ehs_hardware.actuator.Actuator`: its values
(arming, counters, the backend's health, latency), state, latched fault and anomalies, by
the one rule of :class:`~ehs_runtime.diagnostics.StatusRule`."""

from __future__ import annotations

from collections.abc import Callable

from ehs_hardware.backend import ERROR, ActuatorBackend, SensorReading
from ehs_hardware.safety import CommandVerdict, SafetySupervisor
from ehs_runtime.diagnostics import RateMeter, Report, StatusRule

__all__ = ['ActuatorStatus']


class ActuatorStatus:
    """Builds the actuator's reports.

    Parameters
    ----------
    backend : what the actuator drives (its health and ``dac_update``).
    counters : the actuator's counter table.
    arm_blocker : a reason arming is always refused ('' none): its first part is the state.
    health_prefix : prefix of the backend's health values.
    extra_values : more values (the host's), called at each report.
    """

    def __init__(
        self,
        backend: ActuatorBackend,
        counters: dict[str, int],
        *,
        arm_blocker: str,
        health_prefix: str,
        extra_values: Callable[[], dict[str, object]] | None,
    ) -> None:
        self.backend = backend
        self.counters = counters
        self.arm_blocker = arm_blocker
        self._health_prefix = health_prefix
        self._extra_values = extra_values
        #: The direct loop's timing (:class:`~ehs_runtime.direct_loop.DirectLoop`), if any.
        self.timing: Callable[[], dict[str, object]] | None = None
        self._rate = RateMeter()
        self._status = StatusRule()

    def report(
        self,
        sup: SafetySupervisor,
        auto_arm: bool,
        newest: SensorReading | None,
        latency: dict[str, object],
    ) -> Report:
        """The report now; ``latency``: the commands' latency values since the last one."""
        health = self.backend.health()
        c = self.counters
        values: dict[str, object] = {
            'armed': sup.armed,
            'auto_arm': auto_arm,
            'dac_update': self.backend.dac_update.value,
            'latched_fault': sup.latched or 'none',
            'rate_hz': self._rate.rate(c['samples']),
            **c,
        }
        if self._extra_values is not None:
            values.update(self._extra_values())
        if self.timing is not None:
            values.update(self.timing())
        prefix = self._health_prefix
        for key, value in health.values.items():
            values.setdefault(prefix + key, value)
        if newest is not None:
            values['valve_applied'] = newest.applied.u
        values.update(latency)
        fault = f'latched: {sup.latched}' if sup.latched else ''
        if not fault and health.level == ERROR:
            fault = health.message
        if self.arm_blocker:
            state = self.arm_blocker.split(':')[0]
        else:
            state = 'armed' if sup.armed else 'disarmed'
        return self._status.report(
            values,
            state,
            fault=fault,
            anomalies=(
                (c['nonfinite_commands'], 'non-finite commands'),
                (c[CommandVerdict.OLD], 'old commands'),
                (c[CommandVerdict.STALE] + c[CommandVerdict.FUTURE], 'off-sample commands'),
                (
                    c['malformed_commands'] + c['wrong_joint_commands'] + c['empty_commands'],
                    'malformed commands',
                ),
                *health.anomalies,
            ),
        )
