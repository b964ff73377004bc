# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The loop nodes as real processes in their own ROS domain (docs/spec.md §6).

- Lockstep exactness: plant, estimator, planner and controller, separate or composed in one
  process (``ehs_bringup.container``), run a shortened case 1 with the proposed controller from
  the params file the launcher writes; the encoder trajectory equals the single-process
  offline run of the same scenario to 1e-9 rad at every sample, and so do the commands.
- Each node against this test's own messages: the estimator matches its inputs by stamp
  whatever their arrival order, skips a sample with a NaN input (diagnostics ERROR) and
  publishes joint_states in the standard units beside each estimate; the
  controller answers a NaN input with 0 V; the planner switches to a setpoint it is sent.
- Every node rejects a bad parameter at start: exit code 2, one line naming the parameter
  (the open end of a range too, which the closed ROS range lets through).
"""

from __future__ import annotations

import math
import os
import signal
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from ros_harness import node_command, spin_until
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ehs_controller.controller import BacksteppingController
from ehs_controller.params import load_controller_params
from ehs_observers.estimators import make_estimator
from ehs_observers.params import load_observer_params
from ehs_planner.config import load_planner_params
from ehs_planner.planner import TrajectoryPlanner
from ehs_runtime import contract
from ehs_runtime.config import load_model
from ehs_runtime.model import chamber_pressures, load_pressure, x3_from_pressures
from ehs_runtime.spinner import Spinner
from ehs_workbench.bag.run import load_run
from ehs_workbench.node_params import LOOP_NODES, node_parameters, write_params_file
from ehs_workbench.offline import run_offline
from ehs_workbench.scenario import load_scenario, write_shortened

pytestmark = pytest.mark.ros

CONTROLLER = 'proposed'
DURATION = 0.3  # [s]: 300 samples of case 1
TOLERANCE = 1e-9  # [rad]: the lockstep exactness requirement of docs/spec.md §6.4
T_NS = 1_000_000
T = 1.0e-3
SAMPLES = 120
NAN_SAMPLE = 60  # the test feeds a NaN here


class LoopClient:
    """Subscribes to encoder and valve/command (keep-all, by stamp) and starts the plant."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.encoder: dict[int, float] = {}
        self.command: dict[int, float] = {}
        qos = contract.RECORDER_QOS
        self.subs = [
            node.create_subscription(
                JointState, contract.TOPIC_ENCODER, self._keep(self.encoder, 'position'), qos
            ),
            node.create_subscription(
                JointState, contract.TOPIC_VALVE_COMMAND, self._keep(self.command, 'effort'), qos
            ),
        ]
        self.start = node.create_client(Trigger, contract.SERVICE_SIM_START)
        # Each node reports on /diagnostics when its inputs are matched at the DDS level (the
        # graph lists an endpoint before the match that decides whether a sample arrives).
        self.matched: dict[str, bool] = {}
        node.create_subscription(DiagnosticArray, contract.TOPIC_DIAGNOSTICS, self._status, 50)
        self.spinner = Spinner(node)

    def _status(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if 'inputs_matched' in values:
                self.matched[status.name.split(':')[0]] = values['inputs_matched'] == 'true'

    @staticmethod
    def _keep(store: dict[int, float], field: str):
        def callback(msg: JointState) -> None:
            store[contract.stamp_to_ns(msg.header.stamp)] = getattr(msg, field)[0]

        return callback

    def _subscribers(self, topic: str) -> int:
        name = topic if topic.startswith('/') else f'{contract.NAMESPACE}/{topic}'
        return self.node.count_subscribers(name)

    def wait_connected(self, timeout: float = 30.0, composed: bool = False) -> None:
        """Every loop subscription matched (this client's too) and sim/start up. Composed,
        the loop nodes take each other's topics in-process (no DDS reader of theirs)."""
        loop = 0 if composed else 1
        expected = {
            contract.TOPIC_ENCODER: loop + 1,  # estimator + this client
            contract.TOPIC_PRESSURE_A: loop,
            contract.TOPIC_PRESSURE_B: loop,
            contract.TOPIC_VALVE_APPLIED: loop,
            contract.TOPIC_CLOCK: loop,  # planner
            contract.TOPIC_ESTIMATE: loop,  # controller
            contract.TOPIC_REFERENCE_PLANNED: loop,  # controller (proposed)
            contract.TOPIC_VALVE_COMMAND: loop + 1,  # plant + this client
        }

        def connected() -> bool:
            return (
                all(self._subscribers(t) >= n for t, n in expected.items())
                and all(s.get_publisher_count() > 0 for s in self.subs)
                and all(self.matched.get(n) for n in LOOP_NODES)
                and self.start.service_is_ready()
            )

        spin_until(self.spinner, connected, timeout, 'the loop graph to connect')

    def trigger_start(self, timeout: float = 10.0) -> Trigger.Response:
        future = self.start.call_async(Trigger.Request())
        spin_until(self.spinner, future.done, timeout, 'the sim/start response')
        return future.result()


@pytest.mark.parametrize('composed', [False, True], ids=['separate', 'composed'])
def test_lockstep_graph_equals_offline_run_at_every_sample(
    launch, make_node, tmp_path: Path, composed: bool
):
    scenario = replace(load_scenario('case1'), duration=DURATION)
    params = write_params_file(node_parameters(scenario, CONTROLLER), tmp_path / 'params.yaml')
    ros_args = ('--params-file', str(params))
    if composed:
        procs = {'plant': launch(node_command('ehs_bringup.container', *ros_args), 'loop')}
    else:
        procs = {
            name: launch(node_command(module, *ros_args), name)
            for name, module in LOOP_NODES.items()
        }
    client = LoopClient(make_node('loop_test_client'))
    client.wait_connected(composed=composed)
    response = client.trigger_start()
    assert response.success, response.message
    n = scenario.samples
    try:
        spin_until(
            client.spinner,
            lambda: len(client.command) >= n and len(client.encoder) >= n,
            30.0,
            f'{n} encoder and valve/command samples',
        )
    except TimeoutError as exc:
        period = scenario.period_ns
        missing = {
            topic: sorted(set(range(n)) - {t // period for t in store})
            for topic, store in (('encoder', client.encoder), ('command', client.command))
        }
        got = f'samples missing: {missing}'
        outputs = '\n'.join(f'--- {name}:\n{p.output}' for name, p in procs.items())
        raise TimeoutError(f'{exc}; {got}\n{outputs}') from None
    plant = procs['plant']
    assert plant.wait(timeout=15.0) == 0, plant.output
    assert f'lockstep run complete: {n} samples' in plant.output
    for proc in procs.values():
        assert 'Traceback' not in proc.output, proc.output
        assert 'ERROR' not in proc.output, proc.output

    offline = run_offline(scenario, CONTROLLER)
    period = scenario.period_ns
    stamps = [k * period for k in range(n)]
    assert sorted(client.encoder) == stamps
    assert sorted(client.command) == stamps
    x1 = [client.encoder[t] for t in stamps]
    u = [client.command[t] for t in stamps]
    worst = max(abs(a - b) for a, b in zip(x1, offline.signals['x1'], strict=True))
    assert worst <= TOLERANCE, f'encoder differs from the offline run by {worst:.3e} rad'
    assert u == pytest.approx(list(offline.signals['u']), rel=1e-9, abs=1e-12)
    assert max(abs(v) for v in x1) > 0.0  # the disturbances moved it: a real comparison


def _recorder(launch, bag: Path, topics: int, *params: str):
    """A recorder writing ``bag`` with these ``name:=value`` parameters, once it records
    its ``topics`` topics."""
    args = [f'bag_dir:={bag.parent}', f'bag_name:={bag.name}', *params]
    recorder = launch(
        node_command('ehs_bringup.recorder_node', *(x for a in args for x in ('-p', a))),
        'recorder',
    )
    recorder.wait_for_line(f'recording {topics} topics to', timeout=20.0)
    return recorder


def test_composed_run_ends_only_once_a_lagging_reader_has_every_command(
    launch, make_node, tmp_path: Path
):
    """The composed container's valve/commands all reach a reader that lags.

    A recorder of valve/command alone is frozen (SIGSTOP) before a lockstep run starts, so
    it acknowledges none of the run's commands. The container must not exit while they are
    unacknowledged (its controller's publisher holds them, not the plant's), and once the
    recorder goes on, its bag holds every command of the run. A container that exited right
    after the last sample lost the commands still in flight (seen: 294 of 300 at a reader
    that was not frozen; 147 of 300 in this test).
    """
    scenario = replace(load_scenario('case1'), duration=DURATION)
    params = write_params_file(node_parameters(scenario, CONTROLLER), tmp_path / 'params.yaml')
    container = launch(
        node_command('ehs_bringup.container', '--params-file', str(params)), 'container'
    )
    recorder = _recorder(
        launch, tmp_path / 'commands', 1, f'topics:=[{contract.TOPIC_VALVE_COMMAND}]'
    )
    client = LoopClient(make_node('loop_test_client'))
    client.wait_connected(composed=True)
    readers = f'{contract.NAMESPACE}/{contract.TOPIC_VALVE_COMMAND}'
    spin_until(
        client.spinner,
        lambda: client.node.count_subscribers(readers) >= 2,
        20.0,
        'the recorder on valve/command',
    )
    settle = time.monotonic() + 1.0  # the graph lists a reader before DDS matches it
    while time.monotonic() < settle:
        client.spinner.spin_once(0.05)
    n = scenario.samples
    os.kill(recorder.pid, signal.SIGSTOP)
    try:
        assert client.trigger_start().success
        container.wait_for_line(f'lockstep run complete: {n} samples', timeout=30.0)
        time.sleep(1.5)
        assert container.running(), 'the container exited with a reader still lagging'
    finally:
        os.kill(recorder.pid, signal.SIGCONT)
    assert container.wait(timeout=15.0) == 0, container.output
    assert recorder.stop() == 0, recorder.output
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(tmp_path / 'commands') as bag:
        stamps = sorted(
            contract.stamp_to_ns(store.deserialize_cdr(raw, conn.msgtype).header.stamp)
            for conn, _t, raw in bag.messages()
        )
    assert stamps == [k * scenario.period_ns for k in range(n)]


def test_composed_run_recorded_from_the_feed_equals_the_offline_run(
    launch, make_node, tmp_path: Path
):
    """The container's loop topics recorded from record_feed alone: a complete bag that
    equals the offline run, and no DDS reader of the recorder on any of those topics."""
    path = write_shortened('case1', DURATION, tmp_path)  # the step inside the run
    scenario = load_scenario(path)
    params = write_params_file(node_parameters(scenario, CONTROLLER), tmp_path / 'params.yaml')
    container = launch(
        node_command('ehs_bringup.container', '--record-feed', '--params-file', str(params)),
        'container',
    )
    fed = sorted(contract.LOOP_PUBLISHER)  # the container holds every role
    recorder = _recorder(
        launch,
        tmp_path / 'fed',
        len(contract.TOPIC_TYPES),
        f'params_file:={params}',
        f'scenario_file:={path}',
        f'scenario:={scenario.name}',
        f'controller:={CONTROLLER}',
        f'feed_topics:=[{", ".join(fed)}]',
    )
    client = LoopClient(make_node('loop_test_client'))
    client.wait_connected(composed=True)
    feed = contract.resolve(contract.TOPIC_RECORD_FEED)
    spin_until(
        client.spinner,
        lambda: client.node.count_subscribers(feed) >= 1 and client.matched.get('recorder'),
        20.0,
        'the recorder on record_feed',
    )
    for topic in fed:
        readers = client.node.get_subscriptions_info_by_topic(contract.resolve(topic))
        assert 'recorder' not in [r.node_name for r in readers], topic
    assert client.trigger_start().success
    n = scenario.samples
    container.wait_for_line(f'lockstep run complete: {n} samples', timeout=30.0)
    assert container.wait(timeout=15.0) == 0, container.output
    assert recorder.stop() == 0, recorder.output
    assert 'all 300 samples of every loop topic recorded' in recorder.output

    with Reader(tmp_path / 'fed') as bag:
        counts = {c.topic: c.msgcount for c in bag.connections}
    for topic in fed:
        assert counts[contract.resolve(topic)] == n, (topic, counts)
    assert feed not in counts  # the feed carries the topics; it is not one of the bag's
    run = load_run(tmp_path / 'fed')
    offline = run_offline(scenario, CONTROLLER)
    for name in ('x1', 'u', 'x1d', 'x2_hat'):
        worst = float(np.max(np.abs(run.signals[name] - offline.signals[name])))
        assert worst <= TOLERANCE, f'{name}: bag differs from the offline run by {worst:.3e}'


def _stamped(msg, k: int):
    contract.set_stamp(msg.header, k * T_NS)
    return msg


def _matched(spinner: Spinner, pubs, subs, timeout: float = 15.0) -> None:
    def matched() -> bool:
        return all(p.get_subscription_count() > 0 for p in pubs) and all(
            s.get_publisher_count() > 0 for s in subs
        )

    spin_until(spinner, matched, timeout, 'the node under test to match every topic')
    settle = time.monotonic() + 0.5  # discovery reports endpoints before DDS matches them
    while time.monotonic() < settle:
        spinner.spin_once(0.05)


def _statuses(records: list, prefix: str) -> list[DiagnosticStatus]:
    return [s for array in records for s in array.status if s.name.startswith(prefix)]


def _synthetic_measurements(model) -> list[tuple[float, float, float, float]]:
    """``(x1, p_a, p_b, u)`` per sample: a smooth motion, its pressures and some command."""
    out = []
    for k in range(SAMPLES):
        t = k * T
        x1 = 0.2 * math.sin(3.0 * t)
        x3 = 400.0 * math.cos(5.0 * t)
        p_a, p_b = chamber_pressures(load_pressure(x3, model), model)
        out.append((x1, p_a, p_b, 0.5 * math.sin(7.0 * t)))
    return out


def _estimator_inputs(node) -> tuple:
    """Publishers of the estimator's inputs: encoder, pressure/a, pressure/b, valve/applied."""
    qos = contract.LOOP_QOS
    return (
        node.create_publisher(JointState, contract.TOPIC_ENCODER, qos),
        node.create_publisher(FluidPressure, contract.TOPIC_PRESSURE_A, qos),
        node.create_publisher(FluidPressure, contract.TOPIC_PRESSURE_B, qos),
        node.create_publisher(JointState, contract.TOPIC_VALVE_APPLIED, qos),
    )


def test_estimator_matches_inputs_by_stamp_and_skips_a_nan_sample(launch, make_node):
    est = launch(node_command('ehs_observers.estimator_node'), 'estimator')
    node = make_node('estimator_test_client')
    qos = contract.LOOP_QOS
    pub_enc, pub_pa, pub_pb, pub_u = _estimator_inputs(node)
    got: dict[int, list[float]] = {}

    def on_estimate(msg: JointState) -> None:
        assert list(msg.name) == list(contract.ESTIMATE_NAMES)
        got[contract.stamp_to_ns(msg.header.stamp)] = list(msg.position)

    sub = node.create_subscription(JointState, contract.TOPIC_ESTIMATE, on_estimate, qos)
    joints: dict[int, JointState] = {}

    def on_joint_states(msg: JointState) -> None:
        joints[contract.stamp_to_ns(msg.header.stamp)] = msg

    joint_qos = contract.qos_profile(contract.JOINT_STATES_QOS_POLICY)
    joint_qos.depth = SAMPLES  # this reader spins only now and then; lose nothing
    joint_sub = node.create_subscription(
        JointState, contract.TOPIC_JOINT_STATES, on_joint_states, joint_qos
    )
    diagnostics: list = []
    node.create_subscription(DiagnosticArray, contract.TOPIC_DIAGNOSTICS, diagnostics.append, 10)
    spinner = Spinner(node)
    _matched(spinner, [pub_enc, pub_pa, pub_pb, pub_u], [sub, joint_sub])

    model = load_model()
    data = _synthetic_measurements(model)

    def encoder(k: int) -> JointState:
        msg = _stamped(JointState(), k)
        msg.name = [contract.JOINT_NAME]
        msg.position = [math.nan if k == NAN_SAMPLE else data[k][0]]
        return msg

    def pressure(k: int, index: int) -> FluidPressure:
        msg = _stamped(FluidPressure(), k)
        msg.fluid_pressure = data[k][index]
        return msg

    def applied(k: int) -> JointState:
        msg = _stamped(JointState(), k)
        msg.name = [contract.VALVE_NAME]
        msg.effort = [data[k][3]]
        return msg

    # Sample k's inputs in an order that changes with k, each topic one sample ahead of
    # the estimate at times: only the stamps say what belongs together.
    for k in range(SAMPLES):
        sends = [
            lambda k=k: pub_pb.publish(pressure(k, 2)),
            lambda k=k: pub_enc.publish(encoder(k)),
            lambda k=k: pub_pa.publish(pressure(k, 1)),
        ]
        if k > 0:
            sends.append(lambda k=k: pub_u.publish(applied(k - 1)))
        for i in range(len(sends)):
            sends[(i + k) % len(sends)]()
    spin_until(spinner, lambda: len(got) >= SAMPLES - 1, 15.0, f'{SAMPLES - 1} estimates')
    spin_until(
        spinner,
        lambda: any(s.level == DiagnosticStatus.ERROR for s in _statuses(diagnostics, 'est')),
        5.0,
        'estimator diagnostics ERROR for the NaN sample',
    )

    # The same core in this process, skipping the NaN sample as the node does.
    core = make_estimator('esmo_leso', model, load_observer_params())
    expected: dict[int, list[float]] = {}
    for k, (x1, p_a, p_b, _u) in enumerate(data):
        x3 = x3_from_pressures(p_a, p_b, model)
        if k == 0:
            e = core.reset(x1, x3)
        elif k == NAN_SAMPLE:
            continue
        elif k == NAN_SAMPLE + 1:
            e = core.step(x1, x3, data[k - 1][3], 2 * T)  # over the gap, the last command
        else:
            e = core.step(x1, x3, data[k - 1][3], T)
        expected[k * T_NS] = [x1, x3, e.x2_hat, e.d1_hat, e.x3_hat, e.d2_hat]
    assert sorted(got) == sorted(expected)  # every sample once, none for the NaN one
    for t, values in expected.items():
        assert got[t] == pytest.approx(values, rel=1e-12, abs=1e-12), t
    # joint_states: the standard units, for every estimated sample (the angle, the estimated
    # velocity, the hydraulic torque Dm·(P_a − P_b) of the nominal model's displacement)
    spin_until(spinner, lambda: len(joints) >= len(expected), 5.0, 'every joint_states')
    assert sorted(joints) == sorted(expected)
    for k, (x1, p_a, p_b, _u) in enumerate(data):
        if k * T_NS in expected:
            msg = joints[k * T_NS]
            assert list(msg.name) == [contract.JOINT_NAME]
            assert list(msg.position) == [x1]
            assert list(msg.velocity) == pytest.approx([expected[k * T_NS][2]], rel=1e-12)
            assert list(msg.effort) == pytest.approx([model.Dm * (p_a - p_b)], rel=1e-12)
    assert est.running()
    est.wait_for_line(f'non-finite input at t = {NAN_SAMPLE * T_NS} ns', timeout=5.0)
    assert est.stop() == 0, est.output
    assert 'Traceback' not in est.output


def test_estimator_counts_a_superseded_sample_and_steps_over_it(launch, make_node):
    """A sample with only its valve/applied (the actuator fell behind and answered a newer
    one) is no fault: no error, counted as superseded, and the next estimate spans it."""
    est = launch(node_command('ehs_observers.estimator_node'), 'estimator')
    node = make_node('estimator_superseded_client')
    qos = contract.LOOP_QOS
    pub_enc, pub_pa, pub_pb, pub_u = _estimator_inputs(node)
    got: dict[int, list[float]] = {}
    sub = node.create_subscription(
        JointState,
        contract.TOPIC_ESTIMATE,
        lambda m: got.__setitem__(contract.stamp_to_ns(m.header.stamp), list(m.position)),
        qos,
    )
    diagnostics: list = []
    node.create_subscription(DiagnosticArray, contract.TOPIC_DIAGNOSTICS, diagnostics.append, 10)
    spinner = Spinner(node)
    _matched(spinner, [pub_enc, pub_pa, pub_pb, pub_u], [sub])
    model = load_model()
    data = _synthetic_measurements(model)[:20]
    skipped = 10
    for k, (x1, p_a, p_b, _u) in enumerate(data):
        if k > 0:
            msg = _stamped(JointState(), k - 1)
            msg.name, msg.effort = [contract.VALVE_NAME], [data[k - 1][3]]
            pub_u.publish(msg)
        if k == skipped:
            continue
        enc = _stamped(JointState(), k)
        enc.name, enc.position = [contract.JOINT_NAME], [x1]
        pub_enc.publish(enc)
        for pub, value in ((pub_pa, p_a), (pub_pb, p_b)):
            msg = _stamped(FluidPressure(), k)
            msg.fluid_pressure = value
            pub.publish(msg)
    spin_until(spinner, lambda: len(got) >= len(data) - 1, 15.0, 'the estimates')

    def values() -> dict[str, str]:
        last = _statuses(diagnostics, 'est')
        return {kv.key: kv.value for kv in last[-1].values} if last else {}

    spin_until(spinner, lambda: values().get('estimates') == str(len(data) - 1), 5.0, 'diag')
    assert values()['superseded_samples'] == '1'
    assert values()['missing_samples'] == '0'
    assert all(s.level != DiagnosticStatus.ERROR for s in _statuses(diagnostics, 'est'))
    # The step after the gap spans 2·T with the command of the period before it.
    core = make_estimator('esmo_leso', model, load_observer_params())
    for k, (x1, p_a, p_b, _u) in enumerate(data):
        x3 = x3_from_pressures(p_a, p_b, model)
        if k == 0:
            e = core.reset(x1, x3)
        elif k != skipped:
            e = core.step(x1, x3, data[k - 1][3], 2 * T if k == skipped + 1 else T)
            assert got[k * T_NS][2] == pytest.approx(e.x2_hat, rel=1e-12, abs=1e-12), k
    assert skipped * T_NS not in got
    assert 'incomplete' not in est.output
    assert est.stop() == 0, est.output


def test_controller_sends_zero_for_a_nan_input_and_tracks_by_stamp(launch, make_node):
    ctrl = launch(node_command('ehs_controller.controller_node'), 'controller')
    node = make_node('controller_test_client')
    qos = contract.LOOP_QOS
    pub_est = node.create_publisher(JointState, contract.TOPIC_ESTIMATE, qos)
    pub_ref = node.create_publisher(JointTrajectory, contract.TOPIC_REFERENCE_PLANNED, qos)
    got: dict[int, float] = {}

    def on_command(msg: JointState) -> None:
        assert list(msg.name) == [contract.VALVE_NAME]
        got[contract.stamp_to_ns(msg.header.stamp)] = msg.effort[0]

    sub = node.create_subscription(JointState, contract.TOPIC_VALVE_COMMAND, on_command, qos)
    spinner = Spinner(node)
    _matched(spinner, [pub_est, pub_ref], [sub])

    def inputs(k: int) -> tuple[float, ...]:
        t = k * T
        x1d, x1d_dot = 0.05 * math.sin(4.0 * t), 0.2 * math.cos(4.0 * t)
        x1 = math.nan if k == NAN_SAMPLE else x1d + 1e-4 * math.cos(9.0 * t)
        return x1d, x1d_dot, x1, 150.0 * t, 0.3 * x1d_dot, 10.0, 300.0 * t, -2.0e3

    for k in range(SAMPLES):
        x1d, x1d_dot, x1, x3, x2_hat, d1_hat, x3_hat, d2_hat = inputs(k)
        ref = _stamped(JointTrajectory(), k)
        ref.joint_names = [contract.JOINT_NAME]
        ref.points = [
            JointTrajectoryPoint(positions=[x1d], velocities=[x1d_dot], accelerations=[0.0])
        ]
        est = _stamped(JointState(), k)
        est.name = list(contract.ESTIMATE_NAMES)
        est.position = [x1, x3, x2_hat, d1_hat, x3_hat, d2_hat]
        if k % 2:
            pub_ref.publish(ref)
            pub_est.publish(est)
        else:
            pub_est.publish(est)
            pub_ref.publish(ref)
    spin_until(spinner, lambda: len(got) >= SAMPLES, 15.0, f'{SAMPLES} commands')

    core = BacksteppingController(load_model(), load_controller_params('proposed'))
    expected = {}
    for k in range(SAMPLES):
        x1d, x1d_dot, x1, x3, x2_hat, d1_hat, _x3_hat, d2_hat = inputs(k)
        u = core.step(k * T, x1d, x1d_dot, x1, x2_hat, x3, d1_hat, d2_hat, T)
        expected[k * T_NS] = u
    assert got[NAN_SAMPLE * T_NS] == 0.0
    assert got == pytest.approx(expected, rel=1e-12, abs=1e-12)
    assert any(u != 0.0 for u in got.values())
    ctrl.wait_for_line(f'non-finite input at t = {NAN_SAMPLE * T_NS} ns', timeout=5.0)
    assert ctrl.stop() == 0, ctrl.output


def test_planner_follows_a_setpoint_it_is_sent(launch, make_node):
    planner = launch(node_command('ehs_planner.planner_node'), 'planner')  # setpoint mode
    node = make_node('planner_test_client')
    qos = contract.LOOP_QOS
    pub_clock = node.create_publisher(Clock, contract.TOPIC_CLOCK, qos)
    pub_setpoint = node.create_publisher(Float64, contract.TOPIC_SETPOINT, qos)
    raw: dict[int, tuple[float, float, float]] = {}
    planned: dict[int, tuple[float, float, float]] = {}

    def keep(store):
        def callback(msg: JointTrajectory) -> None:
            assert list(msg.joint_names) == [contract.JOINT_NAME]
            (point,) = msg.points
            store[contract.stamp_to_ns(msg.header.stamp)] = (
                point.positions[0],
                point.velocities[0],
                point.accelerations[0],
            )

        return callback

    subs = [
        node.create_subscription(JointTrajectory, contract.TOPIC_REFERENCE_RAW, keep(raw), qos),
        node.create_subscription(
            JointTrajectory, contract.TOPIC_REFERENCE_PLANNED, keep(planned), qos
        ),
    ]
    spinner = Spinner(node)
    _matched(spinner, [pub_clock, pub_setpoint], subs)

    def tick(k: int) -> None:
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(k * T_NS, 1_000_000_000)
        pub_clock.publish(msg)

    half = SAMPLES // 2
    for k in range(half):
        tick(k)
    spin_until(
        spinner,
        lambda: len(raw) >= half and len(planned) >= half,
        10.0,
        'the first half of the samples',
    )
    pub_setpoint.publish(Float64(data=0.3))
    time.sleep(0.5)  # the setpoint is another topic: let it arrive before the next ticks
    for k in range(half, SAMPLES):
        tick(k)
    spin_until(
        spinner,
        lambda: len(raw) >= SAMPLES and len(planned) >= SAMPLES,
        10.0,
        f'{SAMPLES} raw and planned samples',
    )

    stamps = [k * T_NS for k in range(SAMPLES)]
    assert sorted(raw) == stamps
    assert sorted(planned) == stamps
    assert [raw[t] for t in stamps] == [(0.0, 0.0, 0.0)] * half + [(0.3, 0.0, 0.0)] * half
    core = TrajectoryPlanner(load_planner_params())
    for t in stamps:
        point = core.step(raw[t][0], raw[t][1], T)
        assert planned[t] == (point.position, point.velocity, point.acceleration)
    assert planned[stamps[-1]][0] > 0.0  # moving towards the new target
    assert 'new setpoint 0.3 rad' in planner.output
    assert planner.stop() == 0, planner.output


def _trajectory(names, points, stamp_ns=0) -> JointTrajectory:
    """A JointTrajectory of ``(time_from_start [s], position, velocity)`` points."""
    msg = JointTrajectory(joint_names=list(names))
    contract.set_stamp(msg.header, stamp_ns)
    for t, position, velocity in points:
        point = JointTrajectoryPoint(positions=[position], velocities=[velocity])
        point.time_from_start.sec, point.time_from_start.nanosec = divmod(round(t * 1e9), 10**9)
        msg.points.append(point)
    return msg


def test_planner_follows_a_joint_trajectory_and_refuses_a_bad_one(launch, make_node):
    """Lockstep: a joint_trajectory sent after the first sample with a zero stamp starts at
    the next sample; its raw reference meets each knot at the knot's stamp (cubic: position
    and velocity); joint_trajectory/state gives its progress and the measured position minus
    it; another joint's trajectory is refused with the reason and changes nothing."""
    planner = launch(node_command('ehs_planner.planner_node'), 'planner')  # setpoint at 0
    node = make_node('planner_trajectory_client')
    qos = contract.LOOP_QOS
    pub_clock = node.create_publisher(Clock, contract.TOPIC_CLOCK, qos)
    pub_encoder = node.create_publisher(JointState, contract.TOPIC_ENCODER, qos)
    pub_trajectory = node.create_publisher(JointTrajectory, contract.TOPIC_TRAJECTORY, qos)
    raw: dict[int, tuple[float, float]] = {}
    states: dict[int, list[float]] = {}

    def on_raw(msg: JointTrajectory) -> None:
        (point,) = msg.points
        raw[contract.stamp_to_ns(msg.header.stamp)] = (point.positions[0], point.velocities[0])

    def on_state(msg: JointState) -> None:
        assert list(msg.name) == list(contract.TRAJECTORY_STATE_NAMES)
        states[contract.stamp_to_ns(msg.header.stamp)] = list(msg.position)

    subs = [
        node.create_subscription(JointTrajectory, contract.TOPIC_REFERENCE_RAW, on_raw, qos),
        node.create_subscription(JointState, contract.TOPIC_TRAJECTORY_STATE, on_state, qos),
    ]
    spinner = Spinner(node)
    _matched(spinner, [pub_clock, pub_encoder, pub_trajectory], subs)

    def tick(k: int) -> None:
        encoder = _stamped(JointState(), k)
        encoder.name, encoder.position = [contract.JOINT_NAME], [0.01 * k]
        pub_encoder.publish(encoder)
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = divmod(k * T_NS, 1_000_000_000)
        pub_clock.publish(clock)

    tick(0)
    spin_until(spinner, lambda: 0 in raw, 10.0, 'the first sample')
    knots = [(0.04, 0.004, 0.15), (0.08, 0.008, 0.0)]  # (t after the start, r, ṙ): cubic
    pub_trajectory.publish(_trajectory(['other_joint'], knots))
    planner.wait_for_line('refused joint_trajectory: joint_names must be', timeout=10.0)
    pub_trajectory.publish(_trajectory([contract.JOINT_NAME], knots))
    planner.wait_for_line('following TrajectoryReference', timeout=10.0)
    for k in range(1, SAMPLES):
        tick(k)
    spin_until(spinner, lambda: len(raw) >= SAMPLES, 10.0, f'{SAMPLES} raw samples')
    assert raw[0] == (0.0, 0.0)  # before the trajectory: the setpoint at 0
    start = 1  # the next sample after the message
    for t, r, v in knots:
        k = start + round(t / T)
        assert raw[k * T_NS] == pytest.approx((r, v), abs=1e-12), k
    k_end = start + round(knots[-1][0] / T)
    assert raw[(k_end + 5) * T_NS] == pytest.approx((0.008, 0.0))  # held after the last knot
    spin_until(spinner, lambda: (SAMPLES - 1) * T_NS in states, 10.0, 'the last state')
    for k in range(start, SAMPLES):
        progress, r, error = states[k * T_NS]
        assert r == pytest.approx(raw[k * T_NS][0], abs=1e-15)
        assert error == pytest.approx(0.01 * k - r, abs=1e-12)
        assert progress == pytest.approx(min(1.0, (k - start) * T / knots[-1][0]), abs=1e-9)
    assert planner.stop() == 0, planner.output


@pytest.mark.parametrize(
    ('module', 'args', 'name'),
    [
        ('ehs_controller.controller_node', ['-p', 'k1:=-1'], 'k1'),
        ('ehs_controller.controller_node', ['-p', 'k1:=-1.0'], 'k1'),
        ('ehs_controller.controller_node', ['-p', 'controller:=foo'], 'controller'),
        ('ehs_observers.estimator_node', ['-p', 'omega1:=0.0'], 'omega1'),
        ('ehs_observers.estimator_node', ['-p', 'estimator:=foo'], 'estimator'),
        ('ehs_planner.planner_node', ['-p', 'v_max:=-5.0'], 'v_max'),
        ('ehs_controller.controller_node', ['-p', 'k1:=0.0'], 'k1'),  # open end of (0, 1e6]
        ('ehs_planner.planner_node', ['-p', "reference:='{type: bogus}'"], 'reference'),
    ],
)
def test_bad_parameter_exits_2_with_one_line_naming_it(launch, module, args, name):
    proc = launch(node_command(module, *args), module)
    assert proc.wait(timeout=20.0) == 2, proc.output
    lines = [line for line in proc.output.splitlines() if line.strip()]
    assert len(lines) == 1, proc.output  # one clear line, no traceback
    assert f"'{name}'" in lines[0], lines[0]
    assert 'Traceback' not in proc.output


def test_the_open_end_of_a_range_is_refused_at_start_naming_the_range(launch):
    # v_max lies in (0, inf): 0 is inside the closed ROS range, and refused by the field.
    proc = launch(node_command('ehs_planner.planner_node', '-p', 'v_max:=0.0'), 'planner')
    assert proc.wait(timeout=20.0) == 2, proc.output
    assert proc.output.strip() == (
        "planner: parameter 'v_max' must be a number in (0, inf) rad/s, got 0.0"
    )


def test_container_names_the_node_and_parameter_of_a_bad_value(launch, tmp_path: Path):
    scenario = replace(load_scenario('case1'), duration=DURATION)
    params = node_parameters(scenario, CONTROLLER)
    params['estimator']['omega1'] = 0.0
    path = write_params_file(params, tmp_path / 'params.yaml')
    proc = launch(node_command('ehs_bringup.container', '--params-file', str(path)), 'loop')
    assert proc.wait(timeout=20.0) == 2, proc.output
    last = [line for line in proc.output.splitlines() if line.strip()][-1]
    assert last.startswith("estimator: parameter 'omega1'"), proc.output
    assert 'Traceback' not in proc.output
