# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The simulated actuator as a ROS node: its side of the node-graph contract (docs/spec.md §6).

Node ``plant``, run in the ``/ehs`` namespace (``--ros-args -r __ns:=/ehs``); every topic name
is relative and comes from :mod:`ehs_runtime.contract`. The physics is
:class:`~ehs_plant.simulator.PlantSimulator`; this module only owns the clock and the
messages (docs/topic_contract.md is the reference a valve driver implements).

Lockstep (default, :class:`~ehs_plant.lockstep.LockstepLoop`): the plant is the time master.
``sim/start`` (std_srvs/Trigger), or ``autostart``, publishes sample 0; for each sample k it
publishes valve/applied (stamp t_(k-1), not at k = 0), then encoder, pressure/a, pressure/b,
sim/truth and /clock at t_k, and waits for the valve/command stamped t_k, which it integrates
over [t_k, t_k + T].
Commands with another stamp are counted and ignored. With ``duration`` > 0 the run is
``duration / period`` samples; after the last command it publishes the final diagnostics
status (and waits up to 1 s for every reader to hold it), the last valve/applied, logs
completion and exits 0 once every reader has acknowledged what the process published
(``run_nodes``).

The lockstep plant is armed from the start (``valve/arm`` false makes it apply 0 V until
``valve/arm`` true), so a study runs as it always has.

Realtime: the one actuator implementation of the contract,
:class:`~ehs_hardware.actuator.Actuator` (arming, latched faults, command age,
watchdog, applied-voltage reporting under ``dac_update``: docs/hardware.md §5), over the
simulated plant paced on the steady wall clock
(:class:`~ehs_plant.sim_backend.SimulatedBackend` with ``paced=True``); this node
adds ``sim/truth`` at each sample and the run-time ``disturbance.*``. With ``auto_arm`` (the
default) it arms itself once the controller streams (its standby commands), as a rig operator
would; after a fault re-arming is an explicit ``valve/arm`` true.

Messages are written and valve/command is read as serialized CDR with :mod:`ehs_runtime.wire`
(rclpy's message conversion would be most of the plant node's cost per sample). A
valve/command that is not a valid JointState is counted (``malformed_commands``) and ignored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from ehs_hardware.actuator import Actuator
from ehs_hardware.backend import SensorReading
from ehs_hardware.board.settings import DacUpdate
from ehs_hardware.safety import SafetyLimits
from ehs_plant.defaults import load_plant_defaults
from ehs_plant.lockstep import LockstepLoop
from ehs_plant.sim_backend import SimulatedBackend
from ehs_plant.simulator import (
    VALVE_PREFIX,
    Disturbance,
    PlantConfig,
    PlantSimulator,
    ValveTruth,
)
from ehs_runtime import contract, wire
from ehs_runtime.config import config_path, load_yaml, section
from ehs_runtime.errors import ParameterError
from ehs_runtime.lifecycle import run_nodes
from ehs_runtime.model import ModelParams
from ehs_runtime.node_help import HelpRow
from ehs_runtime.node_parameters import ModelFile, NodeParameters, Overrides, Settings
from ehs_runtime.params import FieldError, Params, mode_param, param, period_param
from ehs_runtime.ros_params import RuntimeParameters, unused_overrides
from ehs_runtime.timebase import SampledRun

__all__ = ['PlantNode', 'PlantNodeSettings', 'main']


@dataclass(frozen=True)
class PlantNodeSettings(Params, SampledRun):
    """Clock and safety settings of the plant node (the physics is in the other dataclasses).

    Parameters
    ----------
    mode : 'lockstep' or 'realtime'.
    period : control period T [s], a whole number of nanoseconds.
    duration : run length [s], a whole number of periods; 0 = until stopped.
    autostart : lockstep: start without ``sim/start`` once valve/command has a publisher and
        encoder a subscriber.
    dac_update : realtime: when a command reaches the valve ('immediate' on arrival,
        'next_tick' at the next sample).
    auto_arm : realtime: arm once by itself when the controller streams.
    resend_timeout : lockstep: the awaited sample is published once more after this [s].
    lockstep_timeout : lockstep: no command for the current sample for this long [s] → ERROR.
    """

    what: ClassVar[str] = 'plant node'

    mode: str = mode_param(
        "'lockstep' (the plant is the time master) or 'realtime' (steady clock at 1/period)"
    )
    period: float = period_param('control period T')
    duration: float = param(
        0.0,
        'run length; 0 = until stopped (lockstep: exit 0 after the last sample)',
        unit='s',
        ge=0.0,
        le=1.0e6,
        constraints='a whole number of periods',
    )
    autostart: bool = param(
        False,
        'lockstep: start without sim/start once valve/command has a publisher and encoder a '
        'subscriber',
    )
    dac_update: str = param(
        'next_tick',
        "realtime: 'immediate' (the valve switches on the command's arrival) or 'next_tick' "
        '(at the next sample)',
        choices=tuple(m.value for m in DacUpdate),
    )
    auto_arm: bool = param(
        True,
        'realtime: arm by itself once the controller streams valid commands (once: after a '
        'fault or a disarm, arming is an explicit valve/arm call)',
    )
    resend_timeout: float = param(
        0.5,
        'lockstep: no command for the awaited sample for this long -> that sample is '
        'published once more (same stamp, same values), and again after each such wait',
        unit='s',
        ge=1.0e-3,
        le=3600.0,
    )
    lockstep_timeout: float = param(
        2.0,
        'lockstep: no command for the current sample for this long -> error logged, '
        'diagnostics ERROR (nothing is applied meanwhile)',
        unit='s',
        ge=1.0e-3,
        le=3600.0,
    )

    def validate(self) -> None:
        n = round(self.duration / self.period)
        if abs(n * self.period - self.duration) > 1e-9 * max(1.0, self.duration):
            raise FieldError(
                'duration', f'must be a whole number of periods ({self.period} s)', self.duration
            )


#: How the ``true_*`` deviations describe themselves.
_TRUE_WHAT = 'true-plant value of the '


def safety_defaults() -> dict[str, object]:
    """The simulated actuator's safety limits (section ``safety`` of plant.yaml)."""
    path = config_path('ehs_plant', 'plant.yaml')
    return section(load_yaml(path), 'safety', path)


SETTINGS = Settings(PlantNodeSettings, defaults=lambda _: load_plant_defaults()['node'])
LIMITS = Settings(SafetyLimits, defaults=lambda _: safety_defaults())
#: The plant's defaults depend on the mode (valve_limit in real time).
CONFIG = Settings(PlantConfig, defaults=lambda d: load_plant_defaults(d[SETTINGS].mode)['plant'])
#: disturbance.* may change at run time (applied before the next integrated period).
DISTURBANCE = Settings(
    Disturbance,
    prefix='disturbance.',
    writable=True,
    defaults=lambda d: load_plant_defaults(d[SETTINGS].mode)['disturbance'],
)
MODEL = ModelFile()
TRUE = Overrides(ModelParams, prefix='true_', what=_TRUE_WHAT)
#: The true valve beyond eq 4 (a scenario's ``true_model.valve_*``): ``true_valve_null_offset``.
VALVE = Settings(ValveTruth, prefix='true_' + VALVE_PREFIX)


class PlantNode(Node):
    """Simulated plant: publishes sensors and ground truth, applies valve commands."""

    #: Every parameter ``__init__`` declares, in order (``--help`` lists the same).
    PARAMETERS = NodeParameters(SETTINGS, LIMITS, CONFIG, DISTURBANCE, MODEL, TRUE, VALVE)

    @classmethod
    def parameter_help(cls) -> list[HelpRow]:
        """What ``__init__`` declares, for ``--help`` (no node is created; lockstep defaults)."""
        return cls.PARAMETERS.help()

    def __init__(self) -> None:
        super().__init__('plant')
        self.live_params = RuntimeParameters(self)
        config, disturbance = self._declare_parameters()
        self.sim = PlantSimulator(self.true_params, disturbance, config, self.valve)
        self.exit_code: int | None = None
        s = self.settings
        self._lockstep = s.mode == 'lockstep'
        self._T = s.period_ns
        self._samples = s.samples
        self._noise_variance = config.pressure_noise_std**2
        self.actuator: Actuator | None = None
        self.lockstep: LockstepLoop | None = None
        self.k = 0  # realtime: index of the last published sample
        self._srv_start = self.create_service(Trigger, contract.SERVICE_SIM_START, self._on_start)
        if not self._lockstep:
            self._start_realtime(config)
            return
        self.lockstep = LockstepLoop(
            self,
            self.sim,
            self.live_params,
            period=s.period,
            samples=s.samples,
            autostart=s.autostart,
            resend_timeout=s.resend_timeout,
            lockstep_timeout=s.lockstep_timeout,
            noise_variance=self._noise_variance,
            on_complete=self._complete,
        )

    def _declare_parameters(self) -> tuple[PlantConfig, Disturbance]:
        """Declare every parameter (:attr:`PARAMETERS`): sets :attr:`settings`,
        :attr:`limits`, :attr:`nominal` and :attr:`true_params`; returns the plant's
        configuration and its initial disturbance."""
        declared = self.PARAMETERS.declare(
            self, self.live_params, on_change={DISTURBANCE: self._set_disturbance}
        )
        self.settings = declared[SETTINGS]
        self.limits = declared[LIMITS]
        self.nominal = declared[MODEL]
        self.valve = declared[VALVE]
        overrides = declared[TRUE]
        try:
            self.true_params = self.nominal.with_overrides(overrides)
        except ValueError as exc:
            names = ', '.join(f'true_{n}' for n in sorted(overrides))
            raise ParameterError(f'parameters {names}: {exc}') from None
        for name in unused_overrides(self):
            self.get_logger().warning(f'parameter {name!r} is not a parameter of the plant')
        return declared[CONFIG], declared[DISTURBANCE]

    def _complete(self) -> None:
        """The lockstep run is complete: the process exits 0."""
        self.exit_code = 0

    def _start_realtime(self, config: PlantConfig) -> None:
        """The real-time plant: the generic actuator over the paced simulated plant."""
        s = self.settings
        self.backend = SimulatedBackend(
            self.sim,
            s.period,
            DacUpdate(s.dac_update),
            valve_limit=config.valve_limit,
            paced=True,
            max_command_age=math.ceil(self.limits.max_command_age),
        )
        self._pub_truth = self.create_publisher(
            JointState, contract.TOPIC_SIM_TRUTH, contract.LOOP_QOS
        )
        self._encode_truth = wire.JointStateEncoder(contract.TRUTH_NAMES, 'position').encode
        self.actuator = Actuator(
            self,
            self.backend,
            self.limits,
            task='plant loop',
            auto_arm=s.auto_arm,
            on_sample=self._on_realtime_sample,
            pressure_variance=self._noise_variance,
            polled=True,
            extra_values=lambda: {'mode': 'realtime', 'sample': self.k},
        )
        self.actuator.start()
        arming = 'arms itself once the controller streams' if s.auto_arm else 'valve/arm arms'
        rate, limit, watchdog = 1.0 / s.period, config.valve_limit, self.limits.watchdog_timeout
        self.get_logger().info(
            f'realtime plant running at {rate:g} Hz, valve limit {limit} V, dac_update '
            f'{s.dac_update}, watchdog {watchdog} s; disarmed, {arming}'
        )

    def _on_realtime_sample(self, stamp: int, r: SensorReading) -> None:
        """After each published sample: sim/truth, run-time parameters, the run's end."""
        self.k = stamp // self._T
        truth = self.backend.truth_of(r.seq)
        if truth is not None:
            self._pub_truth.handle.publish_raw(self._encode_truth(stamp, *truth))
        if self.live_params.pending:
            with self.backend.lock:  # applied before the next integrated period
                self.live_params.apply_pending()
        if self._samples and self.k >= self._samples and self.exit_code is None:
            self.get_logger().info(f'realtime run complete: {self.k} samples')
            self.exit_code = 0

    def _on_start(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self.lockstep is None:
            response.success = True
            response.message = 'realtime plant: already running'
            return response
        return self.lockstep.on_start(response)

    def _set_disturbance(self, disturbance: Disturbance) -> None:
        """A run-time change of ``disturbance.*`` (at a sample boundary). In real time the
        launcher switches the load on at the engagement: its clock then starts from 0, so
        d(t) of eq 60 has the phase it has in the scenario, whose time runs from there."""
        if not self._lockstep and disturbance.enabled and not self.sim.disturbance.enabled:
            self.sim.t = 0.0
        self.sim.disturbance = disturbance

    # -- safety -------------------------------------------------------------------------

    def safe_state(self) -> None:
        """Valve to 0 V (called on every exit): real time, the actuator's safe state."""
        if self.lockstep is not None:
            self.lockstep.armed = False
        if self.actuator is not None:
            self.actuator.safe_state()


def main(args: list[str] | None = None) -> int:
    """Entry point ``plant_node``: run the plant until stopped or the run is complete.

    The plant takes SIGINT/SIGTERM itself (they only stop the spin), so its ``safe_state()``
    runs with the context up: in real time it publishes the ``valve/applied`` of the safe
    state (0 V) before it exits."""
    return run_nodes([('plant', PlantNode)], args, label='plant', own_signals=True)


if __name__ == '__main__':
    raise SystemExit(main())
