# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The controller as a ROS node: step 4 of the lockstep sequence of docs/spec.md §6.

Node ``controller``, run in the ``/ehs`` namespace; topic names from
:mod:`ehs_runtime.contract`.
The law is :class:`~ehs_controller.controller.BacksteppingController`, wired per
:data:`~ehs_controller.variants.VARIANTS` exactly as the offline loop wires it:

- tracked reference: ``reference/planned`` (proposed) or ``reference/raw`` (baselines); the
  node subscribes only to the one it tracks;
- ``x3``: the measured ``x3`` of ``estimate`` or its ``x3_hat`` (SESO-BC).

``mode: lockstep`` (default): once ``estimate`` and the tracked reference are held **at the
same stamp** ``t_k`` it computes ``u = controller.step(t_k, x1d, ẋ1d, x1, x̂2, x3, d̂1, d̂2, T)``
and publishes ``valve/command`` (JointState ``servo_valve``, ``effort [u]``) stamped ``t_k``.
Inputs for an answered sample are stale, but for a resend in lockstep: estimate and
reference of the last answered sample once more, equal to those used (the plant resent it,
docs/topic_contract.md, *Resend*), are answered with the last command again, the same bytes,
without stepping the core (counted as ``answered_again``).
``mode: realtime``: the estimate and the reference carry the actuator's stamps (the planner
steps on them too, docs/realtime.md), so they are matched by stamp as in lockstep. Before
the engagement (:mod:`ehs_runtime.engagement`, parameter ``engage_stamp``) each estimate is
answered with 0 V (standby, which feeds the actuator's watchdog); at the first matched sample
at or after it the core is reset, so the funnel starts there; after ``duration`` the command
ramps to 0 V over ``stop_ramp`` and 0 V is streamed. After a stamp gap (counted) the core
advances its states over the time since the last sample it stepped, as in every step. An
engaged sample that arrives ``max_sample_age`` later than the fastest one did (a backlog in
the middleware queues) is dropped and counted (``late_samples``): the actuator would apply
its command late.

A ``setpoint`` message (a user's new target, which the planner smooths) asks the core for a
funnel restart (:meth:`~ehs_controller.controller.BacksteppingController.request_funnel_restart`),
which only the ``restart`` funnel policy acts on.

Safety: a non-finite input or output gives the command 0.0 (the core's own rule) and an error
on the log (throttled); funnel violations are counted and reported as diagnostics WARN (and
logged once).

The inputs are read and ``valve/command`` is written as serialized CDR with
:mod:`ehs_runtime.wire`: rclpy's message conversion would be most of the per-message cost
of this loop.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory

from ehs_controller.controller import BacksteppingController
from ehs_controller.params import ControllerParams, load_controller_params
from ehs_controller.variants import VARIANTS
from ehs_runtime import contract, wire
from ehs_runtime.config import default_period
from ehs_runtime.diagnostics import (
    Diagnostics,
    Report,
    StatusRule,
)
from ehs_runtime.engagement import ENGAGED, STANDBY, STOPPED, Engagement, EngagementSettings
from ehs_runtime.intra_process import raw_publication
from ehs_runtime.lifecycle import run_node
from ehs_runtime.node_help import HelpRow
from ehs_runtime.node_parameters import Declared, ModelFile, NodeParameters, Settings
from ehs_runtime.params import Params, mode_param, param, period_param
from ehs_runtime.ros_params import RuntimeParameters, unused_overrides
from ehs_runtime.stamp_join import StampJoin
from ehs_runtime.throttled_log import ThrottledLog
from ehs_runtime.timebase import NS_PER_S

__all__ = ['ControllerNode', 'ControllerNodeSettings', 'main']

_NAN = math.nan
#: Unmatched samples beyond which the oldest are given up: twice the loop QoS depth, so a
#: burst the middleware can deliver is never cut.
_HOUSEKEEPING = 2 * contract.LOOP_QOS.depth
_BOTH = 0b11  # estimate and reference of one sample
_ESTIMATE_NAMES = [name.encode() for name in contract.ESTIMATE_NAMES]
_read_joint_state = wire.read_joint_state
_read_trajectory_point = wire.read_trajectory_point


@dataclass(frozen=True)
class ControllerNodeSettings(Params):
    """Which controller runs, how it is clocked (the gains are :class:`ControllerParams`)."""

    what: ClassVar[str] = 'controller node'

    controller: str = param(
        'proposed',
        'controller variant: proposed (PPC, tracks reference/planned), deso_bc or seso_bc '
        '(no PPC, track reference/raw)',
        choices=tuple(VARIANTS),
    )
    mode: str = mode_param(
        "'lockstep' (estimate and reference matched by stamp) or 'realtime' (the same, on the "
        "actuator's stamps, with standby, engagement and safe stop)"
    )
    period: float = period_param(
        "control period T passed to the controller (must equal the plant's period)"
    )


def _gains_defaults(done: Declared) -> dict[str, object]:
    """The gains' defaults: those of the declared variant (controller.yaml)."""
    return load_controller_params(done[SETTINGS].controller).as_dict()


SETTINGS = Settings(ControllerNodeSettings, defaults=lambda _: {'period': default_period()})
#: The gains, Tf, u_limit and the restart fractions may change at run time.
GAINS = Settings(ControllerParams, writable=True, defaults=_gains_defaults)
MODEL = ModelFile()
#: Real time only (ignored in lockstep): engagement, run length, safe stop.
ENGAGEMENT = Settings(EngagementSettings, writable=True)


class ControllerNode(Node):
    """Answers each sample's estimate and reference with a valve command."""

    #: Every parameter ``__init__`` declares, in order (``--help`` lists the same; the gains
    #: there are those of the default variant).
    PARAMETERS = NodeParameters(SETTINGS, GAINS, MODEL, ENGAGEMENT)

    @classmethod
    def parameter_help(cls) -> list[HelpRow]:
        """What ``__init__`` declares, for ``--help`` (no node is created)."""
        return cls.PARAMETERS.help()

    def __init__(self) -> None:
        super().__init__('controller')
        # Per-sample messages: throttled before the logger (rclpy's own throttle is slower).
        self._log_error = ThrottledLog(self.get_logger())
        self.live_params = RuntimeParameters(self)
        declared = self.PARAMETERS.declare(
            self,
            self.live_params,
            on_change={GAINS: self._set_params, ENGAGEMENT: self._set_engagement},
            check={ENGAGEMENT: self._engagement_refusal},
        )
        self.settings = declared[SETTINGS]
        self.params = declared[GAINS]
        self.nominal = declared[MODEL]
        self.engagement = Engagement(declared[ENGAGEMENT])
        name = self.settings.controller
        self.variant = VARIANTS[name]
        for unused in unused_overrides(self):
            self.get_logger().warning(f'parameter {unused!r} is not a parameter of the controller')
        self.controller = BacksteppingController(self.nominal, self.params)
        self.controller.reset()
        self._dt = self.settings.period
        self._lockstep = self.settings.mode == 'lockstep'
        self._x3 = self.variant.x3
        self.tracked_topic = self.variant.tracked(
            contract.TOPIC_REFERENCE_RAW, contract.TOPIC_REFERENCE_PLANNED
        )

        qos = contract.LOOP_QOS
        self._pub = self.create_publisher(JointState, contract.TOPIC_VALVE_COMMAND, qos)
        self._publish_raw = raw_publication(self, self._pub)
        self._valve = wire.JointStateEncoder([contract.VALVE_NAME], 'effort')
        # Raw inputs, decoded by the wire codec; a malformed one counts in bad_messages. A
        # user's new target (the planner smooths it) restarts the funnel under the 'restart'
        # policy (BacksteppingController.request_funnel_restart); no effect else.
        inputs: list[tuple[Any, str, Callable[[bytes], Any], Callable[[Any], None]]] = [
            (JointState, contract.TOPIC_ESTIMATE, _read_joint_state, self._on_estimate),
            (JointTrajectory, self.tracked_topic, _read_trajectory_point, self._on_reference),
            (Float64, contract.TOPIC_SETPOINT, wire.read_float64, self._on_setpoint),
        ]
        for msg_type, topic, read, callback in inputs:
            on_message = wire.decoded(read, callback, self._on_malformed)
            self.create_subscription(msg_type, topic, on_message, qos, raw=True)

        # Lockstep: t_k -> [estimate (x1, x3, x2_hat, d1_hat, x3_hat, d2_hat),
        # reference (x1d, x1d_dot), mask]; .last: the last sample answered (both modes).
        self._join = StampJoin(2, _HOUSEKEEPING, self._on_unmatched)
        self._T = round(self._dt * NS_PER_S)
        self._last_step: int | None = None  # realtime: stamp of the last core step
        self.gaps = self.standby_commands = self.late_samples = 0
        # Lockstep: the inputs and the command of the last sample answered, and the parts
        # of it received once more since (a resend).
        self._answered: tuple[tuple, tuple, bytes] | None = None
        self._again = 0
        self.answered_again = 0

        self.commands = self.unmatched = self.bad_messages = self.funnel_restart_requests = 0
        self._invalid_seen = self._invalid_inputs_seen = 0
        self._violation_logged = False
        self._fault = ''
        self._status = StatusRule(
            '{new} samples with non-finite values: 0 V sent',
            anomalies={
                'funnel_violations': 'funnel violations',
                'stale_inputs': 'stale inputs',
                'unmatched_samples': 'unmatched samples',
                'bad_messages': 'malformed messages',
                'late_samples': 'late samples dropped',
            },
        )
        self.diagnostics = Diagnostics(self, self._report, task='controller')
        self.get_logger().info(
            f'{name} controller ready: tracks {self.tracked_topic}, '
            f'{self.variant.x3_source} x3, PPC {"on" if self.params.ppc else "off"}, '
            f'T = {self._dt} s, {self.settings.mode}'
        )

    # -- inputs -------------------------------------------------------------------------

    def _on_estimate(self, fields: wire.JointStateFields) -> None:
        t, names, position, _velocity, _effort = fields
        if names != _ESTIMATE_NAMES or len(position) != 6:
            values = self._by_name(names, position)
        else:
            values = position
        join = self._join
        if not self._lockstep:
            late = self.engagement.late(t, time.monotonic_ns())
            if self._standby(t):
                return
            if late:
                self.late_samples += 1  # answering it would apply a stale command
                return
        if t == join.last and self._lockstep:
            self._resent(0, tuple(values))
            return
        rec = join.put(t, 0, values)
        if rec is not None and rec[2] == _BOTH:
            join.take(t)
            self._command(t, rec[1][0], rec[1][1], values)

    def _on_reference(self, fields: wire.TrajectoryPointFields) -> None:
        t, _joints, positions, velocities, _accelerations = fields
        xd = positions[0] if positions else _NAN
        xd_dot = velocities[0] if velocities else _NAN
        join = self._join
        if t == join.last and self._lockstep:
            self._resent(1, (xd, xd_dot))
            return
        rec = join.put(t, 1, (xd, xd_dot))
        if rec is not None and rec[2] == _BOTH:
            join.take(t)
            self._command(t, xd, xd_dot, rec[0])

    def _resent(self, index: int, value: tuple) -> None:
        """Lockstep: part ``index`` of the sample last answered, once more (the plant resent
        it). With both parts again, equal to those used, the last command is published
        again, the same bytes (the core does not step); anything else is stale."""
        if self._answered is None or value != self._answered[index]:
            self._join.stale += 1
            return
        self._again |= 1 << index
        if self._again == _BOTH:
            self._again = 0
            self._publish_raw(self._answered[2])
            self.answered_again += 1

    def _on_setpoint(self, value: float) -> None:
        if math.isfinite(value) and self.controller.request_funnel_restart():
            self.funnel_restart_requests += 1

    def _on_malformed(self) -> None:
        self.bad_messages += 1

    def _by_name(self, names: list[bytes], position: tuple) -> tuple:
        """The six estimate values by name (slow path: not the contract's layout)."""
        self.bad_messages += 1
        lookup = dict(zip(names, position, strict=False))
        return tuple(lookup.get(name, _NAN) for name in _ESTIMATE_NAMES)

    # -- one sample ---------------------------------------------------------------------

    def _standby(self, t: int) -> bool:
        """Real time: answer the estimate of ``t`` with 0 V unless engaged (True if answered)."""
        if self.live_params.pending:
            self.live_params.apply_pending()
        engagement = self.engagement
        state = engagement.state(t)
        if state == ENGAGED:
            return False
        if state == STANDBY or state == STOPPED or engagement.origin is None:
            u = 0.0
        else:  # stopping: the last command ramped to 0 V
            u = self.controller.u * engagement.ramp(t)
        if self._join.last is not None and t <= self._join.last:
            self._join.stale += 1
            return True
        self._join.used(t)
        self._publish_raw.message(self._valve, t, u)
        self.standby_commands += 1
        return True

    def _command(self, t: int, xd: float, xd_dot: float, values: tuple) -> None:
        x1, x3, x2_hat, d1_hat, x3_hat, d2_hat = values
        if self.live_params.pending:
            self.live_params.apply_pending()
        ctrl = self.controller
        dt = self._dt
        if not self._lockstep:
            if self.engagement.engaging(t):
                ctrl.reset()  # the funnel starts here (docs/spec.md §4.6)
                self._last_step = None
                self.get_logger().info(f'engaged at stamp {t} ns')
            elif self._last_step is not None and t - self._last_step != self._T:
                self.gaps += 1
                dt = (t - self._last_step) / NS_PER_S
        steps = ctrl.steps
        u = ctrl.step(
            t / NS_PER_S,
            xd,
            xd_dot,
            x1,
            x2_hat,
            self._x3(x3, x3_hat),
            d1_hat,
            d2_hat,
            dt,
        )
        if ctrl.steps != steps:  # a valid step: the core's states are at t now
            self._last_step = t
        self._join.used(t)
        data = self._publish_raw.message(self._valve, t, u)
        self.commands += 1
        if self._lockstep:  # what a resend of this sample is answered with again
            self._answered = (tuple(values), (xd, xd_dot), data)
            self._again = 0
        invalid = ctrl.invalid_inputs + ctrl.nonfinite_outputs
        if invalid != self._invalid_seen:
            what = 'output' if ctrl.invalid_inputs == self._invalid_inputs_seen else 'input'
            self._invalid_seen = invalid
            self._invalid_inputs_seen = ctrl.invalid_inputs
            self._fault = (
                f'non-finite {what} at t = {t} ns (x1d = {xd!r}, x1d_dot = {xd_dot!r}, '
                f'estimate = {values!r}): command 0.0 sent'
            )
            self._log_error.error(self._fault)
        elif self._fault:
            self._fault = ''
        if ctrl.funnel_violations and not self._violation_logged:
            self._violation_logged = True  # once; the count goes to /diagnostics (WARN)
            self.get_logger().warning(
                f'tracking error left the funnel at t = {t} ns (e1 = {ctrl.epsilon1:.3g} rad, '
                f'rho = {ctrl.rho:.3g} rad); counted in diagnostics'
            )

    def _set_params(self, params: ControllerParams) -> None:
        """A run-time change of the gains (at a sample boundary)."""
        self.params = params
        self.controller.set_params(params)

    def _set_engagement(self, settings: EngagementSettings) -> None:
        """A run-time change of the engagement (a new ``engage_stamp``: engage again)."""
        self.engagement.set(settings)

    def _engagement_refusal(self, settings: EngagementSettings) -> str | None:
        """Why the engagement cannot change now (a stamp already passed); None if it can."""
        return self.engagement.refusal(settings)

    def _on_unmatched(self, _stamp: int, _rec: list[Any]) -> None:
        """Half a sample that will never be matched (counted, in the diagnostics)."""
        self.unmatched += 1

    @property
    def stale_inputs(self) -> int:
        """Inputs for a sample already answered (or older)."""
        return self._join.stale

    # -- diagnostics --------------------------------------------------------------------

    def _report(self) -> Report:
        c = self.controller
        values: dict[str, object] = {
            'controller': self.settings.controller,
            'mode': self.settings.mode,
            'tracks': self.tracked_topic,
            'rate_hz': self.diagnostics.rate(self.commands),
            'commands': self.commands,
            'last_stamp_ns': -1 if self._join.last is None else self._join.last,
            'funnel_violations': c.funnel_violations,
            'funnel_restarts': c.funnel_restarts,
            'funnel_restart_requests': self.funnel_restart_requests,
            'max_funnel_ratio': c.max_funnel_ratio,
            'invalid_inputs': c.invalid_inputs,
            'nonfinite_outputs': c.nonfinite_outputs,
            'g3_clamps': c.g3_clamps,
            'output_clamps': c.output_clamps,
            'epsilon1': c.epsilon1,
            'rho': c.rho,
            'u': c.u,
            'stale_inputs': self.stale_inputs,
            'unmatched_samples': self.unmatched,
            'bad_messages': self.bad_messages,
        }
        if self._lockstep:
            values['answered_again'] = self.answered_again
        if not self._lockstep:
            values['engaged_at_ns'] = (
                -1 if self.engagement.origin is None else self.engagement.origin
            )
            values['standby_commands'] = self.standby_commands
            values['gaps'] = self.gaps
            values['late_samples'] = self.late_samples
        return self._status.report(
            values,
            'running' if self.commands else 'waiting for the first sample',
            fault=self._fault,
            errors=self._invalid_seen,
        )


def main(args: list[str] | None = None) -> int:
    """Entry point ``controller_node``."""
    return run_node(ControllerNode, args, name='controller')


if __name__ == '__main__':
    sys.exit(main())
