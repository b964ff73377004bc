# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The trajectory planner as a ROS node: step 2 of the lockstep sequence of docs/spec.md §6.

Node ``planner``, run in the ``/ehs`` namespace; topic names from
:mod:`ehs_runtime.contract`.
The filter is :class:`~ehs_planner.planner.TrajectoryPlanner`, the reference a
:mod:`ehs_planner.references` signal; this module only owns the clock and the messages.

Per sample ``t_k``: ``r = reference.at(t_k)``, ``planned = planner.step(r, ṙ, T)``, then
``reference/raw`` and ``reference/planned`` (trajectory_msgs/JointTrajectory, joint
``hra_joint``, one point with positions, velocities and accelerations) stamped ``t_k``, raw
first. ``t_k [s]`` is the integer-ns stamp through :mod:`ehs_runtime.timebase` exactly as the
offline loop computes it (``sample_time(k, T)``), and ``T`` is the parameter ``period``.

- ``mode: lockstep`` (default): ``t_k`` is each ``/clock`` message of the simulated plant (no
  sim-time timers: rclpy's drop ticks). Clock stamps off the sample grid or not after the
  last one are counted and ignored, but for the last one once more (the plant resent an
  unanswered sample, docs/topic_contract.md, *Resend*): it is answered with the same
  references again, the same bytes, without stepping the filter (``answered_again``).
- ``mode: realtime``: ``t_k`` is each ``encoder`` stamp of the actuator (the node owns no
  clock, docs/realtime.md). Nothing is published before the engagement
  (:mod:`ehs_runtime.engagement`, parameter ``engage_stamp``); at the first sample at or after
  it the filter starts at the measured position and the latest estimated velocity, and the
  reference is evaluated at ``t_k − t_engage``; after ``duration`` it stops publishing.
  Samples missed on the way (stamp gaps) are counted, and the filter advances over them one
  period at a time, so the planned trajectory does not depend on them.

``reference`` is a YAML flow mapping for :func:`~ehs_planner.references.reference_from_mapping`
(e.g. ``{type: step, time: 5.0, amplitude: 0.39}``); empty = setpoint mode starting at 0.
A ``setpoint`` message (std_msgs/Float64) switches the reference to a
:class:`~ehs_planner.references.SetpointHold` at that value, which the planner then smooths.

/clock is read and the references are written as serialized CDR with :mod:`ehs_runtime.wire`:
rclpy's message conversion would be most of the per-message cost of this loop.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, TypeVar

import yaml
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory

from ehs_planner.config import load_planner_params
from ehs_planner.excitation import check_capability
from ehs_planner.planner import PlannerParams, TrajectoryPlanner
from ehs_planner.references import Reference, SetpointHold, reference_from_mapping
from ehs_planner.trajectory import TrajectoryError, TrajectoryReference, trajectory_reference
from ehs_planner.trajectory_message import points_of
from ehs_runtime import contract, wire
from ehs_runtime.diagnostics import Diagnostics, Report, StatusRule
from ehs_runtime.engagement import ENGAGED, Engagement, EngagementSettings
from ehs_runtime.errors import EhsError, ParameterError
from ehs_runtime.intra_process import raw_publication
from ehs_runtime.lifecycle import run_node
from ehs_runtime.node_help import HelpRow
from ehs_runtime.node_parameters import Declared, ModelFile, NodeParameters, Settings
from ehs_runtime.params import FieldError, Params, mode_param, param
from ehs_runtime.ros_params import RuntimeParameters, unused_overrides
from ehs_runtime.timebase import period_ns, sample_time, stamp_time

_X2_HAT = contract.ESTIMATE_NAMES.index('x2_hat')
#: The fields of a message the planner steps on: the clock's or the encoder's, stamp first.
_Fields = TypeVar('_Fields', tuple[int], wire.JointStateFields)

__all__ = ['PlannerNode', 'PlannerNodeSettings', 'main', 'parse_reference']


def _clock_fields(buf: bytes) -> tuple[int]:
    """``(t_ns,)`` of a serialized rosgraph_msgs/Clock."""
    return (wire.read_clock(buf),)


def _ignored() -> None:
    """A malformed estimate: the planner keeps the last velocity (the controller, which reads
    the same topic, counts it)."""


def _check_reference(name: str, text: str) -> None:
    try:
        parse_reference(text)
    except ParameterError as exc:
        raise FieldError(name, f'must be a valid reference ({exc})', text) from None


@dataclass(frozen=True)
class PlannerNodeSettings(Params):
    """Clock source and reference of the planner node (the filter is :class:`PlannerParams`)."""

    what: ClassVar[str] = 'planner node'

    mode: str = mode_param(
        "'lockstep' (a sample per /clock message of the simulated plant) or 'realtime' "
        '(a sample per encoder stamp of the actuator, from the engagement on)'
    )
    reference: str = param(
        '',
        'reference signal as a YAML flow mapping, e.g. "{type: step, time: 5.0, amplitude: '
        '0.39}" (types: constant, step, sine, sequence, setpoint, chirp, multisine, aprbs: '
        'docs/spec.md 3.5); empty = setpoint mode starting at 0 (targets on the setpoint '
        'topic)',
        rule=_check_reference,
        runtime=True,
    )
    travel_min: float = param(
        -math.pi, 'a joint_trajectory must stay above this', unit='rad', ge=-1.0e3, le=1.0e3
    )
    travel_max: float = param(
        math.pi, 'a joint_trajectory must stay below this', unit='rad', ge=-1.0e3, le=1.0e3
    )

    def validate(self) -> None:
        if not self.travel_min < self.travel_max:
            raise FieldError(
                'travel_max', f'must be > travel_min ({self.travel_min})', self.travel_max
            )


def parse_reference(text: str) -> Reference:
    """The reference of the ``reference`` parameter ('' = a setpoint held at 0).

    Raises :class:`ParameterError` (message starting with ``reference``) on bad YAML or a bad
    reference mapping.
    """
    if not text.strip():
        return SetpointHold(0.0)
    try:
        mapping = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        message = ' '.join(str(exc).split())
        raise ParameterError(f'reference is not valid YAML: {message}') from None
    try:
        return reference_from_mapping(mapping)
    except (EhsError, ValueError, TypeError) as exc:
        raise ParameterError(f'reference {text!r}: {exc}') from None


def _filter_defaults(done: Declared) -> dict[str, object]:
    """The filter's defaults: planner.yaml, with the bounds of the declared model."""
    return load_planner_params(model=done[MODEL]).as_dict()


#: reference and the filter's bounds and law may change at run time (next sample).
SETTINGS = Settings(PlannerNodeSettings, writable=True)
MODEL = ModelFile()
FILTER = Settings(PlannerParams, writable=True, defaults=_filter_defaults)
#: Real time only (ignored in lockstep): engagement, run length, safe stop.
ENGAGEMENT = Settings(EngagementSettings, writable=True)


class PlannerNode(Node):
    """Publishes the raw and the planned reference for every sample."""

    #: Every parameter ``__init__`` declares, in order (``--help`` lists the same).
    PARAMETERS = NodeParameters(SETTINGS, MODEL, FILTER, ENGAGEMENT)

    @classmethod
    def parameter_help(cls) -> list[HelpRow]:
        """What ``__init__`` declares, for ``--help`` (no node is created)."""
        return cls.PARAMETERS.help()

    def __init__(self) -> None:
        super().__init__('planner')
        self.live_params = RuntimeParameters(self)
        declared = self.PARAMETERS.declare(
            self,
            self.live_params,
            on_change={
                SETTINGS: self._set_settings,
                FILTER: self._set_params,
                ENGAGEMENT: self._set_engagement,
            },
            check={ENGAGEMENT: self._engagement_refusal, SETTINGS: self._reference_refusal},
        )
        self.settings = declared[SETTINGS]
        self.nominal = declared[MODEL]
        self.params = declared[FILTER]
        self.engagement = Engagement(declared[ENGAGEMENT])
        for name in unused_overrides(self):
            self.get_logger().warning(f'parameter {name!r} is not a parameter of the planner')
        self.reference: Reference = parse_reference(self.settings.reference)
        check_capability(self.reference, self.params)
        self.planner = TrajectoryPlanner(self.params)
        self.planner.reset()
        self._T = period_ns(self.params.period)
        self._dt = self.params.period
        self._lockstep = self.settings.mode == 'lockstep'

        qos = contract.LOOP_QOS
        self._pub_raw = self.create_publisher(JointTrajectory, contract.TOPIC_REFERENCE_RAW, qos)
        self._pub_planned = self.create_publisher(
            JointTrajectory, contract.TOPIC_REFERENCE_PLANNED, qos
        )
        self._publish_raw_ref = raw_publication(self, self._pub_raw)
        self._publish_planned = raw_publication(self, self._pub_planned)
        self._point = wire.TrajectoryEncoder([contract.JOINT_NAME])  # both references
        self.create_subscription(
            Float64, contract.TOPIC_SETPOINT, self._on_setpoint, qos, raw=True
        )
        # joint_trajectory in (rare: rclpy's message), joint_trajectory/state out (off the
        # loop's path when composed)
        self.create_subscription(
            JointTrajectory, contract.TOPIC_TRAJECTORY, self._on_trajectory, qos
        )
        state = self.create_publisher(JointState, contract.TOPIC_TRAJECTORY_STATE, qos)
        self._publish_state = raw_publication(self, state, off_path=True)
        self._encode_state = wire.JointStateEncoder(contract.TRAJECTORY_STATE_NAMES).encode
        self.trajectories = 0
        self.rejected_trajectories = 0

        self.steps = 0
        self.off_grid = 0  # /clock stamps not on the k·T grid
        self.stale_clock = 0  # /clock stamps not after the last sample
        self.malformed_clock = 0
        self.overruns = 0  # realtime: actuator samples missed (stamp gaps)
        self.setpoints = 0
        self.rejected_setpoints = 0
        self._last_t = -1
        self._answered: tuple[bytes, bytes] | None = None  # the last sample's references
        self.answered_again = 0  # lockstep: resent samples answered once more
        self._status = StatusRule(
            anomalies={
                'off_grid_clock': 'off-grid /clock stamps',
                'stale_clock': 'stale /clock stamps',
                'malformed_clock': 'malformed /clock messages',
                'overruns': 'overruns',
                'rejected_setpoints': 'rejected setpoints',
                'rejected_trajectories': 'rejected trajectories',
            }
        )
        self.diagnostics = Diagnostics(self, self._report, task='planner')

        if self._lockstep:
            self.create_subscription(Clock, contract.TOPIC_CLOCK, self._on_clock, qos, raw=True)
            self.create_subscription(  # only for a trajectory's tracking error
                JointState, contract.TOPIC_ENCODER, self._on_lockstep_encoder, qos, raw=True
            )
            how = 'on /clock'
        else:
            self._x2_hat = 0.0  # the latest estimated velocity (the start at engagement)
            on_encoder = wire.decoded(wire.read_joint_state, self._on_encoder, self._malformed)
            self.create_subscription(JointState, contract.TOPIC_ENCODER, on_encoder, qos, raw=True)
            on_estimate = wire.decoded(wire.read_joint_state, self._on_estimate, _ignored)
            self.create_subscription(
                JointState, contract.TOPIC_ESTIMATE, on_estimate, qos, raw=True
            )
            how = 'on the encoder stamps of the actuator'
        self.get_logger().info(
            f'planner ready ({self.params.law} law, ±{self.params.v_max:g} rad/s, '
            f'±{self.params.a_max:g} rad/s²) {how}; reference {self.reference!r}'
        )

    @property
    def trajectory(self) -> TrajectoryReference | None:
        """The joint_trajectory being followed: the reference when it is one (a setpoint or a
        new ``reference`` parameter replaces it)."""
        reference = self.reference
        return reference if isinstance(reference, TrajectoryReference) else None

    # -- samples ------------------------------------------------------------------------

    def _newer_sample(
        self, read: Callable[[bytes], _Fields], buf: bytes, resend: bool = False
    ) -> _Fields | None:
        """The fields (stamp first) of a clock message that is well formed and newer than
        the last sample; ``None`` (counted as malformed or stale) otherwise
        (:meth:`_newer`)."""
        try:
            fields = read(buf)
        except wire.MalformedMessageError:
            self._malformed()
            return None
        return self._newer(fields, resend)

    def _malformed(self) -> None:
        self.malformed_clock += 1

    def _newer(self, fields: _Fields, resend: bool = False) -> _Fields | None:
        """``fields`` (stamp first) when newer than the last sample; ``None`` (counted as
        stale) otherwise.

        With ``resend`` (lockstep), the stamp of the last sample once more (the plant resent
        it) is answered again with that sample's references, the same bytes (the filter does
        not step), and counted in ``answered_again``."""
        if fields[0] <= self._last_t:
            if resend and fields[0] == self._last_t and self._answered:
                raw, planned = self._answered
                self._publish_raw_ref(raw)
                self._publish_planned(planned)
                self.answered_again += 1
            else:
                self.stale_clock += 1
            return None
        return fields

    def _on_clock(self, buf: bytes) -> None:
        fields = self._newer_sample(_clock_fields, buf, resend=True)
        if fields is None:
            return
        t_ns = fields[0]
        k, rest = divmod(t_ns, self._T)
        if rest:
            self.off_grid += 1
            return
        self._last_t = t_ns
        self._sample(t_ns, sample_time(k, self._T), self._dt)

    def _on_encoder(self, fields: wire.JointStateFields) -> None:
        """Real time: one sample per actuator stamp, from the engagement on."""
        if self.live_params.pending:
            self.live_params.apply_pending()
        if self._newer(fields) is None:
            return
        t_ns, _names, position, _velocity, _effort = fields
        engagement = self.engagement
        if engagement.engaging(t_ns):
            x1 = position[0] if position else math.nan
            self.planner.reset(x1, self._x2_hat)
            self._last_t = t_ns - self._T
            self.get_logger().info(
                f'engaged at stamp {t_ns} ns from x1 = {x1:.6g} rad, x2 = {self._x2_hat:.6g} rad/s'
            )
        elif engagement.state(t_ns) != ENGAGED:
            return
        # The filter advances one period at a time over a gap (an actuator sample missed), so
        # the planned trajectory does not depend on the gaps: one step of n·T would move it by
        # up to ~1 mrad, half the final funnel (docs/realtime.md).
        missed = (t_ns - self._last_t) // self._T - 1
        if missed > 0:
            self.overruns += missed
            for j in range(missed, 0, -1):
                ref = self.reference.at(engagement.run_time(t_ns - j * self._T))
                self.planner.step(ref.position, ref.velocity, self._dt)
        self._last_t = t_ns
        self._sample(t_ns, engagement.run_time(t_ns), self._dt)
        if self.trajectory is not None and position:
            self._trajectory_state(t_ns, engagement.run_time(t_ns), position[0])

    def _on_lockstep_encoder(self, buf: bytes) -> None:
        """Lockstep: the measured position of a sample, for the trajectory's state."""
        if self.trajectory is None:
            return
        try:
            t_ns, _names, position, _velocity, _effort = wire.read_joint_state(buf)
        except wire.MalformedMessageError:
            return
        if position:
            self._trajectory_state(t_ns, stamp_time(t_ns), position[0])

    def _trajectory_state(self, t_ns: int, t: float, x1: float) -> None:
        """``joint_trajectory/state`` of sample ``t_ns`` (reference time ``t``), from the
        trajectory's start on."""
        trajectory = self.trajectory
        if trajectory is None or t < trajectory.start:
            return
        r = trajectory.at(t).position
        self._publish_state(self._encode_state(t_ns, trajectory.progress(t), r, x1 - r))

    def _on_estimate(self, fields: wire.JointStateFields) -> None:
        _t, _names, position, _velocity, _effort = fields
        if len(position) > _X2_HAT and math.isfinite(position[_X2_HAT]):
            self._x2_hat = position[_X2_HAT]

    def _sample(self, t_ns: int, t: float, dt: float) -> None:
        """Reference and planned point at ``t_k``, published raw first (docs/spec.md §6 step 2)."""
        if self.live_params.pending:
            self.live_params.apply_pending()
        ref = self.reference.at(t)
        plan = self.planner.step(ref.position, ref.velocity, dt)
        point = self._point
        raw = self._publish_raw_ref.message(
            point, t_ns, ref.position, ref.velocity, ref.acceleration
        )
        planned = self._publish_planned.message(
            point, t_ns, plan.position, plan.velocity, plan.acceleration
        )
        self.steps += 1
        self._answered = (raw, planned)

    def _reference_refusal(self, settings: PlannerNodeSettings) -> str | None:
        """Why a new ``reference`` is refused: an excitation beyond the filter's bounds."""
        try:
            check_capability(parse_reference(settings.reference), self.params)
        except ParameterError as exc:
            return str(exc)
        return None

    def _set_settings(self, settings: PlannerNodeSettings) -> None:
        """A run-time change of ``reference`` (at a sample boundary)."""
        self.settings = settings
        self.reference = parse_reference(settings.reference)

    def _set_params(self, params: PlannerParams) -> None:
        """New bounds or law (at a sample boundary): the filter keeps its state."""
        position, velocity = self.planner.state
        self.params = params
        self.planner = TrajectoryPlanner(params)
        self.planner.reset(position, velocity)

    def _set_engagement(self, settings: EngagementSettings) -> None:
        """A run-time change of the engagement (a new ``engage_stamp``: engage again)."""
        self.engagement.set(settings)

    def _engagement_refusal(self, settings: EngagementSettings) -> str | None:
        """Why the engagement cannot change now (a stamp already passed); None if it can."""
        return self.engagement.refusal(settings)

    def _on_setpoint(self, buf: bytes) -> None:
        try:
            value = wire.read_float64(buf)
        except wire.MalformedMessageError:
            self.rejected_setpoints += 1
            self.get_logger().warning('ignored a malformed setpoint message')
            return
        if not math.isfinite(value):
            self.rejected_setpoints += 1
            self.get_logger().warning(f'ignored non-finite setpoint {value!r}')
            return
        if isinstance(self.reference, SetpointHold):
            self.reference.set(value)
        else:
            self.reference = SetpointHold(value)
        self.setpoints += 1
        self.get_logger().info(f'new setpoint {value:g} rad')

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        """A joint_trajectory: the reference from its start (the next sample for a zero
        stamp) if it passes every check, else refused with the reason (nothing clipped)."""
        try:
            stamp, points = points_of(msg, contract.JOINT_NAME)
            if self._last_t < 0:
                raise TrajectoryError('no sample yet: send it once the encoder streams')
            next_ns = self._last_t + self._T
            start_ns = next_ns if stamp == 0 else stamp
            if start_ns < next_ns:
                raise TrajectoryError(
                    f'it starts at {start_ns} ns, before the next sample {next_ns} ns: stamp it '
                    'later, or 0 for the next sample'
                )
            start = self._reference_time(start_ns)
            s, p = self.settings, self.params
            trajectory = trajectory_reference(
                points,
                start,
                self.reference.at(start),
                travel=(s.travel_min, s.travel_max),
                velocity=(p.v_min, p.v_max),
                acceleration=(p.a_min, p.a_max),
            )
        except TrajectoryError as exc:
            self.rejected_trajectories += 1
            self.get_logger().error(f'refused joint_trajectory: {exc}')
            return
        self.reference = trajectory
        self.trajectories += 1
        self.get_logger().info(f'following {trajectory!r} from stamp {start_ns} ns')

    def _reference_time(self, t_ns: int) -> float:
        """The reference time [s] of stamp ``t_ns`` (lockstep: the stamp; real time: since
        the engagement)."""
        return stamp_time(t_ns) if self._lockstep else self.engagement.run_time(t_ns)

    # -- diagnostics --------------------------------------------------------------------

    def _report(self) -> Report:
        values: dict[str, object] = {
            'mode': self.settings.mode,
            'rate_hz': self.diagnostics.rate(self.steps),
            'steps': self.steps,
            'law': self.params.law,
            'reference': repr(self.reference),
            'setpoints': self.setpoints,
            'rejected_setpoints': self.rejected_setpoints,
            'trajectories': self.trajectories,
            'rejected_trajectories': self.rejected_trajectories,
            'stale_clock': self.stale_clock,
            'malformed_clock': self.malformed_clock,
        }
        if self._lockstep:
            values['last_stamp_ns'] = self._last_t
            values['off_grid_clock'] = self.off_grid
            values['answered_again'] = self.answered_again
        else:
            values['overruns'] = self.overruns
            values['engaged_at_ns'] = (
                -1 if self.engagement.origin is None else self.engagement.origin
            )
        return self._status.report(
            values, 'running' if self.steps else 'waiting for the first sample'
        )


def main(args: list[str] | None = None) -> int:
    """Entry point ``planner_node``."""
    return run_node(PlannerNode, args, name='planner')


if __name__ == '__main__':
    sys.exit(main())
