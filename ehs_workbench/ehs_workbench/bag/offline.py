# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Write an offline run as the bag the node graph would have recorded (no ROS needed).

:func:`write_offline_bag` takes a :class:`~ehs_workbench.offline.RunRecord` and writes, for
every sample k, the messages the nodes publish in the lockstep sequence of docs/spec.md §6 —
``valve/applied`` (stamp t_(k−1)), ``encoder``, ``pressure/a``, ``pressure/b``,
``sim/truth``, ``/clock``, ``reference/raw``, ``reference/planned``, ``estimate``,
``valve/command`` — serialized as CDR by the rosbags Jazzy typestore, with log time = header
stamp, and at the end the last ``valve/applied`` and one ``/diagnostics`` array holding the
run's counters. The planner output is recomputed for every controller (the planner node
publishes it whatever the controller tracks), the raw reference's acceleration from the
scenario's reference.

Such a bag is the reference a recorded node-graph run is compared with (in Foxglove or
with ``ehs_analyze``), and what the analysis tests read::

    python -m ehs_workbench.bag.offline --scenario case1 --controller proposed --bag-dir bags
"""

from __future__ import annotations

import argparse
import io
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ehs_runtime import contract
from ehs_runtime.contract import (
    CHAMBER_A_FRAME,
    CHAMBER_B_FRAME,
    ESTIMATE_NAMES,
    JOINT_NAME,
    TOPIC_TYPES,
    TRUTH_NAMES,
    VALVE_NAME,
    resolve,
)
from ehs_runtime.errors import EhsError
from ehs_runtime.model import chamber_pressures, load_pressure
from ehs_runtime.timebase import NS_PER_S
from ehs_workbench.bag.errors import BagError
from ehs_workbench.bag.format import (
    DIAGNOSTICS_QOS_OFFER,
    LOOP_QOS_OFFER,
    bag_name,
    run_custom_data,
    typestore,
)
from ehs_workbench.bag.writer import BagWriter
from ehs_workbench.node_params import _ParamsDumper, node_parameters
from ehs_workbench.offline import RunRecord, run_offline
from ehs_workbench.scenario import Scenario, load_scenario
from ehs_workbench.setup_loop import build_loop

__all__ = ['main', 'write_offline_bag']


def _params_yaml(scenario: Scenario, controller: str) -> str:
    """The nodes' parameters of this run as ``ehs_launch`` would write them."""
    params = node_parameters(scenario, controller)
    doc = {
        f'{contract.NAMESPACE}/{node}': {'ros__parameters': values}
        for node, values in params.items()
    }
    stream = io.StringIO()
    yaml.dump(doc, stream, Dumper=_ParamsDumper, sort_keys=False, default_flow_style=False)
    return stream.getvalue()


def _planner_and_reference(scenario: Scenario, controller: str, t: np.ndarray) -> np.ndarray:
    """``(r, ṙ, r̈, x1d, ẋ1d, ẍ1d)`` per sample, as the planner node computes them."""
    parts = build_loop(scenario, controller)
    out = np.empty((len(t), 6))
    for k, tk in enumerate(t):
        ref = parts.reference.at(float(tk))
        plan = parts.planner.step(ref.position, ref.velocity, scenario.period)
        out[k] = (
            ref.position,
            ref.velocity,
            ref.acceleration,
            plan.position,
            plan.velocity,
            plan.acceleration,
        )
    return out


class _Messages:
    """The nodes' messages, built in the rosbags Jazzy typestore and serialized as CDR."""

    def __init__(self, variance: float = 0.0) -> None:
        store = typestore()
        types = store.types
        self.serialize = store.serialize_cdr
        self.Time = types['builtin_interfaces/msg/Time']
        self.Header = types['std_msgs/msg/Header']
        self.JointState = types['sensor_msgs/msg/JointState']
        self.FluidPressure = types['sensor_msgs/msg/FluidPressure']
        self.JointTrajectory = types['trajectory_msgs/msg/JointTrajectory']
        self.Point = types['trajectory_msgs/msg/JointTrajectoryPoint']
        self.Duration = types['builtin_interfaces/msg/Duration']
        self.Clock = types['rosgraph_msgs/msg/Clock']
        self.DiagnosticArray = types['diagnostic_msgs/msg/DiagnosticArray']
        #: The pressures' stated variance [Pa²] (the plant's pressure_noise_std²).
        self.variance = variance
        self.DiagnosticStatus = types['diagnostic_msgs/msg/DiagnosticStatus']
        self.KeyValue = types['diagnostic_msgs/msg/KeyValue']
        self.empty = np.empty(0, dtype=np.float64)

    def cdr(self, msg: Any) -> Any:
        """``msg`` serialized as CDR."""
        return self.serialize(msg, msg.__msgtype__)

    def header(self, t_ns: int, frame: str = '') -> Any:
        sec, nsec = divmod(t_ns, NS_PER_S)
        return self.Header(stamp=self.Time(sec=sec, nanosec=nsec), frame_id=frame)

    def joint(
        self, t_ns: int, names: Sequence[str], position: Any = None, effort: Any = None
    ) -> Any:
        """A JointState of ``names`` (no velocity; position or effort empty if not given)."""
        return self.JointState(
            header=self.header(t_ns),
            name=list(names),
            position=np.asarray(self.empty if position is None else position, dtype=np.float64),
            velocity=self.empty,
            effort=np.asarray(self.empty if effort is None else effort, dtype=np.float64),
        )

    def valve(self, t_ns: int, volts: float) -> Any:
        """A valve command (``valve/command``, ``valve/applied``): the valve's effort [V]."""
        return self.joint(t_ns, [VALVE_NAME], effort=[volts])

    def trajectory(self, t_ns: int, p: float, v: float, a: float) -> Any:
        """A one-point JointTrajectory of the joint (a reference as the planner publishes)."""
        point = self.Point(
            positions=np.array([p]),
            velocities=np.array([v]),
            accelerations=np.array([a]),
            effort=self.empty,
            time_from_start=self.Duration(sec=0, nanosec=0),
        )
        return self.JointTrajectory(
            header=self.header(t_ns), joint_names=[JOINT_NAME], points=[point]
        )

    def pressure(self, t_ns: int, frame: str, value: float, variance: float) -> Any:
        return self.FluidPressure(
            header=self.header(t_ns, frame), fluid_pressure=value, variance=variance
        )

    def diagnostics(self, t_ns: int, counters: dict[str, int]) -> Any:
        """The last ``/diagnostics`` array of a run: the plant's and controller's counters."""
        statuses = [
            self.DiagnosticStatus(
                level=0,
                name=name,
                message='run complete',
                hardware_id='ehs_sim',
                values=[self.KeyValue(key=k, value=str(v)) for k, v in values.items()],
            )
            for name, values in (
                (
                    'plant: plant loop',
                    {
                        'sqrt_clamps': counters.get('plant_sqrt_clamps', 0),
                        'valve_saturations': counters.get('valve_saturations', 0),
                    },
                ),
                (
                    'controller: control loop',
                    {'funnel_violations': counters.get('funnel_violations', 0)},
                ),
            )
        ]
        return self.DiagnosticArray(header=self.header(t_ns), status=statuses)


def _sample_messages(
    m: _Messages, s: dict[str, np.ndarray], k: int, t_ns: int, refs: np.ndarray, nominal: Any
) -> list[tuple[str, Any]]:
    """``(topic, message)`` of sample ``k`` at ``t_ns`` after ``valve/applied``, in the order
    of the lockstep sequence; ``refs``: that sample's ``(r, ṙ, r̈, x1d, ẋ1d, ẍ1d)``."""
    p1, p2 = chamber_pressures(load_pressure(float(s['x3_meas'][k]), nominal), nominal)
    truth = [s['x1'][k], s['x2'][k], s['x3'][k], s['d1'][k], s['d2'][k]]
    estimate = [
        s['x1'][k],
        s['x3_meas'][k],
        s['x2_hat'][k],
        s['d1_hat'][k],
        s['x3_hat'][k],
        s['d2_hat'][k],
    ]
    return [
        (contract.TOPIC_ENCODER, m.joint(t_ns, [JOINT_NAME], [s['x1'][k]])),
        (contract.TOPIC_PRESSURE_A, m.pressure(t_ns, CHAMBER_A_FRAME, p1, m.variance)),
        (contract.TOPIC_PRESSURE_B, m.pressure(t_ns, CHAMBER_B_FRAME, p2, m.variance)),
        (contract.TOPIC_SIM_TRUTH, m.joint(t_ns, TRUTH_NAMES, truth)),
        (contract.TOPIC_CLOCK, m.Clock(clock=m.header(t_ns).stamp)),
        (contract.TOPIC_REFERENCE_RAW, m.trajectory(t_ns, *refs[0:3])),
        (contract.TOPIC_REFERENCE_PLANNED, m.trajectory(t_ns, *refs[3:6])),
        (contract.TOPIC_ESTIMATE, m.joint(t_ns, ESTIMATE_NAMES, estimate)),
        (contract.TOPIC_VALVE_COMMAND, m.valve(t_ns, s['u'][k])),
    ]


def _custom_data(scenario: Scenario, controller: str) -> dict[str, str]:
    """The bag's ``custom_data``: the run, its scenario's text, the nodes' parameters, its
    length and the ``ehs_launch`` command of the same run (with its length and period)."""
    source = scenario.source
    text = Path(source).read_text(encoding='utf-8') if source and Path(source).is_file() else ''
    command = ['ehs_launch', '--scenario', source or scenario.name, '--controller', controller]
    command += ['--duration', repr(scenario.duration), '--period', repr(scenario.period)]
    return run_custom_data(
        scenario=scenario.name,
        controller=controller,
        source='offline',
        scenario_file=source,
        scenario_yaml=text,
        params_yaml=_params_yaml(scenario, controller),
        command=shlex.join(command),
        duration=repr(scenario.duration),
    )


def _add_topics(bag: BagWriter, namespace: str) -> dict[str, Any]:
    """Every topic of the contract a node graph run records, with its publishers' QoS."""
    channels = {}
    for topic, msgtype in TOPIC_TYPES.items():
        if topic in contract.USER_TOPICS:
            continue
        offer = DIAGNOSTICS_QOS_OFFER if topic == contract.TOPIC_DIAGNOSTICS else LOOP_QOS_OFFER
        channels[topic] = bag.add_topic(resolve(topic, namespace), msgtype, [offer])
    return channels


def write_offline_bag(
    record: RunRecord,
    scenario: Scenario,
    path: str | Path,
    *,
    namespace: str = contract.NAMESPACE,
    compression: str = 'zstd',
) -> dict[str, Any]:
    """Write ``record`` (a run of ``scenario``) as a bag at ``path``; return its information."""
    m = _Messages(scenario.plant.pressure_noise_std**2)  # the variance the plant node states
    nominal = scenario.nominal()  # the estimator rebuilt x3_meas with it
    s = record.signals
    n = len(s['t'])
    period = scenario.period_ns
    refs = _planner_and_reference(scenario, record.controller, s['t'])
    custom = _custom_data(scenario, record.controller)
    with BagWriter(path, compression=compression, custom_data=custom) as bag:
        ch = _add_topics(bag, namespace)
        applied = ch[contract.TOPIC_VALVE_APPLIED]
        for k in range(n):
            t_ns = k * period
            if k > 0:
                prev = t_ns - period
                bag.write(applied, prev, m.cdr(m.valve(prev, s['u_applied'][k - 1])))
            for topic, msg in _sample_messages(m, s, k, t_ns, refs[k], nominal):
                bag.write(ch[topic], t_ns, m.cdr(msg))
        last = (n - 1) * period
        bag.write(applied, last, m.cdr(m.valve(last, s['u_applied'][n - 1])))
        diagnostics = m.diagnostics(last, record.counters)
        bag.write(ch[contract.TOPIC_DIAGNOSTICS], last, m.cdr(diagnostics))
        bag.set_custom_data('samples', str(n))
    return bag.info()


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='python -m ehs_workbench.bag.offline',
        description='Run one scenario offline (single process, no ROS) and write the bag the '
        'node graph would record.',
    )
    parser.add_argument('--scenario', default='case1', help='case1, case2 or a scenario YAML')
    parser.add_argument('--controller', default='proposed', help='proposed, deso_bc, seso_bc')
    parser.add_argument('--bag-dir', default='bags', help='folder of the bags')
    parser.add_argument('--name', help='bag folder name (default <scenario>_<controller>_<time>)')
    args = parser.parse_args(argv)
    try:
        scenario = load_scenario(args.scenario)
        record = run_offline(scenario, args.controller)
        path = Path(args.bag_dir) / (
            args.name or bag_name(scenario.name, args.controller) + '_offline'
        )
        info = write_offline_bag(record, scenario, path)
    except (EhsError, BagError) as exc:
        print(f'bag_offline: error: {exc}', file=sys.stderr)
        return 2
    print(f'wrote {path} ({info["message_count"]} messages)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
