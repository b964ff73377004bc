# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The estimator as a ROS node: step 3 of the lockstep sequence of docs/spec.md §6.

Node ``estimator``, run in the ``/ehs`` namespace; topic names are the relative names of
:mod:`ehs_runtime.contract`. The observers are
:func:`~ehs_observers.estimators.make_estimator`
(ESMO + LESO, DESO + LESO or SESO); this module only matches messages and converts units.

Inputs, matched **by header stamp** (never by arrival order): ``encoder``, ``pressure/a`` and
``pressure/b`` at ``t_k`` and ``valve/applied`` at ``t_(k−1) = t_k − T``. When sample ``k`` is
complete the node computes ``x3 = Dm·(P1 − P2)/J`` with the nominal model and calls
``reset(x1, x3)`` (the first sample: no command applied yet) or
``step(x1, x3, u_applied, dt)``, then publishes ``estimate`` (sensor_msgs/JointState, names
``x1, x3, x2_hat, d1_hat, x3_hat, d2_hat`` in ``position``) stamped ``t_k``, and
``joint_states`` in the standard units (the joint's angle [rad], the estimated velocity
[rad/s] and the hydraulic torque ``Dm·(P_a − P_b)`` [N·m]; docs/topic_contract.md).

``dt`` is the parameter ``period`` when ``t_k − t_(k−1) = T`` (lockstep, bit-identical to the
offline loop), else the stamp difference (a real-time overrun; counted as a gap).

Faults: a non-finite input or estimate, or a sample whose inputs never complete (an older
sample still pending when a newer one completes) gives no estimate for that sample, an error
on the log (throttled) and diagnostics ERROR; the controller then sends nothing for it and
the plant's watchdog makes the valve safe. Inputs stamped at or before the last estimated
sample are stale: counted and ignored, but for a resend: the sensors of the last estimated
sample once more, all three equal to those used (the lockstep plant publishes an unanswered
sample again, docs/topic_contract.md, *Resend*), are answered with the last estimate again,
the same bytes, without stepping the observers (counted as ``answered_again``).
Before the first step (a real-time graph starting while the plant already runs) incomplete
samples are only a warning. A sample with only its ``valve/applied`` is one that the actuator
superseded (it fell behind and answered a newer one): counted as ``superseded_samples``, and
the next estimate spans the gap.

Messages are read and written as serialized CDR with :mod:`ehs_runtime.wire`: rclpy's message
conversion would be most of the per-message cost of this loop.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState

from ehs_observers.estimators import ESTIMATOR_KINDS, make_estimator, step_switched
from ehs_observers.params import ObserverParams, load_observer_params
from ehs_runtime import contract, wire
from ehs_runtime.config import default_period
from ehs_runtime.diagnostics import (
    Diagnostics,
    Report,
    StatusRule,
)
from ehs_runtime.intra_process import raw_publication
from ehs_runtime.lifecycle import run_node
from ehs_runtime.model import x3_from_pressures
from ehs_runtime.node_help import HelpRow
from ehs_runtime.node_parameters import ModelFile, NodeParameters, Settings
from ehs_runtime.params import Params, param, period_param
from ehs_runtime.ros_params import unused_overrides
from ehs_runtime.stamp_join import StampJoin
from ehs_runtime.throttled_log import ThrottledLog
from ehs_runtime.timebase import NS_PER_S, period_ns

__all__ = ['EstimatorNode', 'EstimatorNodeSettings', 'main']

_NAN = math.nan
_JOINT = contract.JOINT_NAME.encode()
_VALVE = contract.VALVE_NAME.encode()
_BEFORE, _AFTER, _OFFSET = (n.encode() for n in contract.APPLIED_DETAIL_NAMES[1:4])
_read_joint_state = wire.read_joint_state
_read_fluid_pressure = wire.read_fluid_pressure
_labelled = wire.labelled
_isfinite = math.isfinite
#: The parts of sample k in the join: the sensors at t_k and the command applied from t_(k-1).
_PARTS = (
    contract.TOPIC_ENCODER,
    contract.TOPIC_PRESSURE_A,
    contract.TOPIC_PRESSURE_B,
    contract.TOPIC_VALVE_APPLIED,
)
#: The mask of a sample that has only its ``valve/applied``: one the actuator superseded.
_APPLIED_ONLY = 1 << _PARTS.index(contract.TOPIC_VALVE_APPLIED)
_SENSORS = 0b0111  # what the first sample needs (the observers start from it)
_COMPLETE = 0b1111  # what every later sample needs
#: Buffered samples beyond which the oldest are given up: twice the loop QoS depth, so a
#: burst the middleware can deliver is never cut (scanned only above this size).
_HOUSEKEEPING = 2 * contract.LOOP_QOS.depth


@dataclass(frozen=True)
class EstimatorNodeSettings(Params):
    """Which estimator runs and at what period (the gains are :class:`ObserverParams`)."""

    what: ClassVar[str] = 'estimator node'

    estimator: str = param(
        'esmo_leso',
        'estimator kind: esmo_leso (proposed), deso (DESO-BC) or seso (SESO-BC)',
        choices=ESTIMATOR_KINDS,
    )
    period: float = period_param(
        "control period T; valve/applied at t_k - T completes sample k (must equal the plant's "
        'period)'
    )


#: The node's settings, the observer gains and the nominal model (all read-only).
SETTINGS = Settings(EstimatorNodeSettings, defaults=lambda _: {'period': default_period()})
GAINS = Settings(ObserverParams, defaults=lambda _: load_observer_params().as_dict())
MODEL = ModelFile()


class EstimatorNode(Node):
    """Matches the plant's sensors and applied command by stamp and publishes ``estimate``."""

    #: Every parameter ``__init__`` declares, in order (``--help`` lists the same).
    PARAMETERS = NodeParameters(SETTINGS, GAINS, MODEL)

    @classmethod
    def parameter_help(cls) -> list[HelpRow]:
        """What ``__init__`` declares, for ``--help`` (no node is created)."""
        return cls.PARAMETERS.help()

    def __init__(self) -> None:
        super().__init__('estimator')
        # Per-sample messages: throttled before the logger (rclpy's own throttle is slower).
        self._log_startup = ThrottledLog(self.get_logger())
        self._log_error = ThrottledLog(self.get_logger())
        declared = self.PARAMETERS.declare(self)
        self.settings = declared[SETTINGS]
        self.params = declared[GAINS]
        self.nominal = declared[MODEL]
        for name in unused_overrides(self):
            self.get_logger().warning(f'parameter {name!r} is not a parameter of the estimator')
        self.estimator = make_estimator(self.settings.estimator, self.nominal, self.params)
        self._T = period_ns(self.settings.period)
        self._dt = self.settings.period

        qos = contract.LOOP_QOS
        self._pub = self.create_publisher(JointState, contract.TOPIC_ESTIMATE, qos)
        self._publish_raw = raw_publication(self, self._pub)
        self._estimate = wire.JointStateEncoder(contract.ESTIMATE_NAMES)
        # joint_states (standard units) for tools; held until after the valve write when
        # composed (off_path), and never read by a loop node.
        joint_qos = contract.qos_profile(contract.JOINT_STATES_QOS_POLICY)
        joint_pub = self.create_publisher(JointState, contract.TOPIC_JOINT_STATES, joint_qos)
        self._publish_joint = raw_publication(self, joint_pub, off_path=True)
        self._joint = wire.JointStatesEncoder((contract.JOINT_NAME,))
        self._displacement = self.nominal.Dm  # [m³/rad]: effort = Dm·(P_a − P_b) [N·m]
        # Raw (serialized) inputs, created in the plant's publication order (the spinner
        # serves them in this order), decoded by the wire codec; a malformed one counts in
        # malformed_inputs.
        inputs: list[tuple[Any, str, Callable[[bytes], Any], Callable[[Any], None]]] = [
            (JointState, contract.TOPIC_VALVE_APPLIED, _read_joint_state, self._on_applied),
            (JointState, contract.TOPIC_ENCODER, _read_joint_state, self._on_encoder),
            (FluidPressure, contract.TOPIC_PRESSURE_A, _read_fluid_pressure, self._on_pa),
            (FluidPressure, contract.TOPIC_PRESSURE_B, _read_fluid_pressure, self._on_pb),
        ]
        for msg_type, topic, read, callback in inputs:
            on_message = wire.decoded(read, callback, self._on_malformed)
            self.create_subscription(msg_type, topic, on_message, qos, raw=True)

        # t_k -> [x1, p_a, p_b, u applied from t_(k-1), mask]; .last: last estimated sample
        self._join = StampJoin(len(_PARTS), _HOUSEKEEPING, self._on_drop)
        self._need = _SENSORS
        self._last_wall_ns = 0
        # A hardware actuator's valve/applied may report a switch inside the period:
        # sample t -> (before, after, offset); and the measurements of the last sample.
        self._switches: dict[int, tuple[float, float, float]] = {}
        self._previous: tuple[float, float] = (_NAN, _NAN)
        self.switched_periods = 0
        # The sensors and the estimate of the last sample estimated, and the parts of it
        # received once more since (a resend).
        self._answered: tuple[float, float, float, bytes] = (_NAN, _NAN, _NAN, b'')
        self._again = 0
        self.answered_again = 0

        self._status = StatusRule(
            '{new} samples without estimate',
            anomalies={
                'stale_inputs': 'stale inputs',
                'duplicate_inputs': 'duplicate inputs',
                'malformed_inputs': 'malformed inputs',
                'gaps': 'sample gaps',
            },
        )
        self.diagnostics = Diagnostics(self, self._report, task='estimator')
        self.estimates = 0
        self.malformed_inputs = 0
        self.missing_samples = 0
        self.superseded_samples = 0  # the actuator's valve/applied only (it fell behind)
        self.startup_drops = 0  # incomplete samples before the first step (real-time start)
        self.nonfinite_inputs = 0
        self.nonfinite_estimates = 0
        self.gaps = 0
        self._fault = ''  # the last fault; cleared by the next good estimate
        self.get_logger().info(
            f'{self.settings.estimator} estimator ready: T = {self.settings.period} s, '
            f'{self.params.substeps} RK4 sub-steps'
        )

    # -- inputs -------------------------------------------------------------------------

    def _on_applied(self, fields: wire.JointStateFields) -> None:
        t, names, _position, _velocity, effort = fields
        # Applied from t to t + T: a part of sample t + T (NaN when there is no valve effort).
        if len(names) > 1:  # the driver's report (docs/topic_contract.md): a switch inside?
            offset = _labelled(names, effort, _OFFSET)
            if 0.0 < offset < self._dt:
                before = _labelled(names, effort, _BEFORE)
                self._switches[t + self._T] = (before, _labelled(names, effort, _AFTER), offset)
                if len(self._switches) > _HOUSEKEEPING:
                    self._switches.clear()  # never taken (samples given up): start afresh
        self._put(t + self._T, 3, _labelled(names, effort, _VALVE))

    def _on_encoder(self, fields: wire.JointStateFields) -> None:
        t, names, position, _velocity, _effort = fields
        self._put(t, 0, _labelled(names, position, _JOINT))

    def _on_pa(self, fields: tuple[int, float, float]) -> None:
        self._put(fields[0], 1, fields[1])

    def _on_pb(self, fields: tuple[int, float, float]) -> None:
        self._put(fields[0], 2, fields[1])

    def _on_malformed(self) -> None:
        self.malformed_inputs += 1

    def _put(self, t: int, index: int, value: float) -> None:
        if t == self._join.last:
            self._resent(index, value)
            return
        rec = self._join.put(t, index, value)
        if rec is not None and rec[4] & self._need == self._need:
            self._complete(t)

    def _resent(self, index: int, value: float) -> None:
        """Part ``index`` of the sample last estimated, once more (the lockstep plant resent
        it). Its three sensors again, equal to those used, publish the last estimate again,
        the same bytes (the observers do not step); anything else is stale."""
        if index == 3 or value != self._answered[index]:
            self._join.stale += 1
            return
        self._again |= 1 << index
        if self._again == _SENSORS:
            self._again = 0
            self._publish_raw(self._answered[3])
            self.answered_again += 1

    # -- one sample ---------------------------------------------------------------------

    def _complete(self, t: int) -> None:
        """Sample ``t`` has its sensors and (after the first) the command applied before it."""
        join = self._join
        last = join.last
        x1, p_a, p_b, u, _mask = join.take(t)
        if last is None:
            u = 0.0
        estimator = self.estimator
        try:
            x3 = x3_from_pressures(p_a, p_b, self.nominal)
            if last is None:
                est = estimator.reset(x1, x3)
            else:
                gap = t - last
                if gap == self._T:
                    dt = self._dt
                else:
                    dt = gap / NS_PER_S
                    self.gaps += 1
                switch = self._switches.pop(t, None) if self._switches else None
                if switch is not None and gap == self._T:
                    # the valve switched inside the period: integrate its two pieces
                    est = step_switched(estimator, self._previous, x1, x3, switch, dt)
                    self.switched_periods += 1
                else:
                    est = estimator.step(x1, x3, u, dt)
        except ValueError:
            self.nonfinite_inputs += 1
            self._error(
                f'non-finite input at t = {t} ns (x1 = {x1!r}, p_a = {p_a!r}, p_b = {p_b!r}, '
                f'u = {u!r}): no estimate for this sample'
            )
            return
        _x1_hat, x2_hat, d1_hat, x3_hat, d2_hat = est
        if not _isfinite(x2_hat + d1_hat + x3_hat + d2_hat):
            self.nonfinite_estimates += 1
            self._error(f'non-finite estimate at t = {t} ns: {est!r}; not published')
            return
        join.used(t)
        self._previous = (x1, x3)
        self._need = _COMPLETE
        data = self._publish_raw.message(self._estimate, t, x1, x3, x2_hat, d1_hat, x3_hat, d2_hat)
        effort = self._displacement * (p_a - p_b)
        self._publish_joint.message(self._joint, t, x1, x2_hat, effort)
        self.estimates += 1
        self._answered = (x1, p_a, p_b, data)
        self._again = 0
        self._last_wall_ns = time.monotonic_ns()
        if self._fault:
            self._fault = ''

    def _on_drop(self, s: int, rec: list) -> None:
        """Sample ``s`` was incomplete when a later one completed: no estimate for it.

        Before the first step after the reset this is the start-up of a real-time graph (the
        plant runs before every topic is matched): a warning. Afterwards it is an error,
        but for a sample the actuator superseded: its ``valve/applied`` came without its
        sensors (an actuator that fell behind answers the newest sample only and says so on
        its diagnostics, ``superseded_samples``): counted, the next step spans the gap.
        """
        if rec[4] == _APPLIED_ONLY:
            self.superseded_samples += 1
            return
        lacks = [n for i, n in enumerate(_PARTS) if not rec[4] & (1 << i)]
        message = f'sample t = {s} ns incomplete (missing {", ".join(lacks)}): no estimate for it'
        if self.estimates <= 1:
            self.startup_drops += 1
            self._log_startup.warning(f'start-up: {message}')
        else:
            self.missing_samples += 1
            self._error(message)

    @property
    def stale_inputs(self) -> int:
        """Inputs for a sample already estimated (or older)."""
        return self._join.stale

    @property
    def duplicate_inputs(self) -> int:
        """Inputs that arrived twice for one sample (the later one is used)."""
        return self._join.duplicates

    def _error(self, message: str) -> None:
        self._fault = message
        self._log_error.error(message)

    # -- diagnostics --------------------------------------------------------------------

    def _report(self) -> Report:
        errors = self.missing_samples + self.nonfinite_inputs + self.nonfinite_estimates
        values: dict[str, object] = {
            'estimator': self.settings.estimator,
            'rate_hz': self.diagnostics.rate(self.estimates),
            'estimates': self.estimates,
            'last_stamp_ns': -1 if self._join.last is None else self._join.last,
            'missing_samples': self.missing_samples,
            'superseded_samples': self.superseded_samples,
            'startup_drops': self.startup_drops,
            'nonfinite_inputs': self.nonfinite_inputs,
            'nonfinite_estimates': self.nonfinite_estimates,
            'stale_inputs': self.stale_inputs,
            'duplicate_inputs': self.duplicate_inputs,
            'answered_again': self.answered_again,
            'malformed_inputs': self.malformed_inputs,
            'gaps': self.gaps,
            'switched_periods': self.switched_periods,
            'pending_samples': len(self._join.pending),
            'g3_clamps': self.estimator.clamp_count,
        }
        if self._last_wall_ns:
            values['last_estimate_age_s'] = (time.monotonic_ns() - self._last_wall_ns) * 1e-9
        return self._status.report(
            values,
            'waiting for the first sample' if self._join.last is None else 'running',
            fault=self._fault,
            errors=errors,
        )


def main(args: list[str] | None = None) -> int:
    """Entry point ``estimator_node``."""
    return run_node(EstimatorNode, args, name='estimator')


if __name__ == '__main__':
    sys.exit(main())
