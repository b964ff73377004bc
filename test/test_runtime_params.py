# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Parameters changed on running nodes (real processes over real DDS, a client node's calls).

A ``set_parameters`` request is refused with a reason (a read-only parameter; a value outside
the field's range, the open end of a range included) or accepted, and an accepted value is in
effect from the node's next sample: get_parameters returns it and the node's output follows
it (the planner's velocity bound, the controller's output clip), while the samples before
the change are those of the unchanged core (the plant's disturbance: eq 60 itself).
"""

from __future__ import annotations

import math
import time

import pytest
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from ros_harness import node_command, spin_until
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ehs_controller.controller import BacksteppingController
from ehs_controller.params import load_controller_params
from ehs_planner.config import load_planner_params
from ehs_planner.planner import TrajectoryPlanner
from ehs_runtime import contract
from ehs_runtime.config import load_model
from ehs_runtime.spinner import Spinner
from ehs_runtime.timebase import sample_time

pytestmark = pytest.mark.ros

T_NS = 1_000_000
T = 1.0e-3


class ParamClient:
    """The parameter services of one node under test, called from this test's node."""

    def __init__(self, node: Node, target: str) -> None:
        base = f'{contract.NAMESPACE}/{target}'
        self._set = node.create_client(SetParameters, f'{base}/set_parameters')
        self._get = node.create_client(GetParameters, f'{base}/get_parameters')
        self._describe = node.create_client(DescribeParameters, f'{base}/describe_parameters')
        self.spinner: Spinner | None = None

    def wait_ready(self, spinner: Spinner) -> None:
        self.spinner = spinner
        clients = (self._set, self._get, self._describe)
        spin_until(spinner, lambda: all(c.service_is_ready() for c in clients), 20.0, 'services')

    def _call(self, client, request):
        future = client.call_async(request)
        spin_until(self.spinner, future.done, 10.0, 'a parameter service response')
        return future.result()

    def set(self, name: str, value) -> SetParametersResult:
        request = SetParameters.Request(
            parameters=[Parameter(name, value=value).to_parameter_msg()]
        )
        return self._call(self._set, request).results[0]

    def get(self, name: str):
        response = self._call(self._get, GetParameters.Request(names=[name]))
        return parameter_value_to_python(response.values[0])

    def assert_refused(self, refusals: dict) -> None:
        """Each ``name: (value, words of the reason)`` is refused with that reason."""
        for name, (value, reason) in refusals.items():
            result = self.set(name, value)
            assert not result.successful, name
            assert reason in result.reason, (name, result.reason)

    def change_between(self, send, received: dict, switch: int, samples: int, name, value):
        """Send samples 0 … switch − 1, set ``name`` once they are answered, send the rest."""
        for k in range(switch):
            send(k)
        spin_until(self.spinner, lambda: len(received) >= switch, 10.0, f'{switch} samples')
        assert self.set(name, value).successful
        assert self.get(name) == value
        for k in range(switch, samples):
            send(k)
        spin_until(self.spinner, lambda: len(received) >= samples, 10.0, f'{samples} samples')

    def describe(self, name: str):
        return self._call(self._describe, DescribeParameters.Request(names=[name])).descriptors[0]


def _matched(spinner: Spinner, pubs, subs) -> None:
    def matched() -> bool:
        return all(p.get_subscription_count() > 0 for p in pubs) and all(
            s.get_publisher_count() > 0 for s in subs
        )

    spin_until(spinner, matched, 15.0, 'the node under test to match every topic')
    settle = time.monotonic() + 0.5  # discovery reports endpoints before DDS matches them
    while time.monotonic() < settle:
        spinner.spin_once(0.05)


def test_planner_refuses_or_applies_a_change_at_the_next_sample(launch, make_node):
    planner = launch(node_command('ehs_planner.planner_node'), 'planner')  # setpoint mode
    node = make_node('planner_param_client')
    params = ParamClient(node, 'planner')
    qos = contract.LOOP_QOS
    pub_clock = node.create_publisher(Clock, contract.TOPIC_CLOCK, qos)
    planned: dict[int, tuple[float, float, float]] = {}

    def keep(msg: JointTrajectory) -> None:
        (point,) = msg.points
        planned[contract.stamp_to_ns(msg.header.stamp)] = (
            point.positions[0],
            point.velocities[0],
            point.accelerations[0],
        )

    sub = node.create_subscription(JointTrajectory, contract.TOPIC_REFERENCE_PLANNED, keep, qos)
    spinner = Spinner(node)
    _matched(spinner, [pub_clock], [sub])
    params.wait_ready(spinner)

    # The descriptor comes from the same field spec: writable or not, the range, its open end.
    v_max = params.describe('v_max')
    assert not v_max.read_only
    assert v_max.floating_point_range[0].from_value == 0.0
    assert 'in (0, inf)' in v_max.additional_constraints
    assert params.describe('period').read_only

    refused = {
        'period': (2.0e-3, 'read-only'),
        'mode': ('realtime', 'read-only'),
        'v_max': (0.0, "parameter 'v_max' must be a number in (0, inf) rad/s, got 0.0"),
        'law': ('bang', "parameter 'law' must be one of sat, tanh, got 'bang'"),
        'reference': ('{type: bogus}', "parameter 'reference' must be a valid reference"),
    }
    params.assert_refused(refused)
    result = params.set('v_min', 5.0)  # outside the closed ROS range: rclpy's own refusal
    assert not result.successful
    assert 'v_min' in result.reason
    assert '5.0' in result.reason
    assert params.get('v_max') == 30.0  # nothing refused was taken

    # The reference as a run-time parameter: a constant 1 rad target from sample 0 on.
    assert params.set('reference', '{type: constant, value: 1.0}').successful

    def tick(k: int) -> None:
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(k * T_NS, 1_000_000_000)
        pub_clock.publish(msg)

    switch, samples = 60, 200
    params.change_between(tick, planned, switch, samples, 'v_max', 0.5)

    # The paper's bounds until the switch, then v_max = 0.5 with the filter state carried.
    paper = load_planner_params()
    core = TrajectoryPlanner(paper)
    expected = []
    for k in range(samples):
        if k == switch:
            state = core.state
            core = TrajectoryPlanner(paper.with_values({'v_max': 0.5}))
            core.reset(*state)
        point = core.step(1.0, 0.0, T)
        expected.append((point.position, point.velocity, point.acceleration))
    assert [planned[k * T_NS] for k in range(samples)] == expected
    # Independently of the core: 60 ms at a+ = 40 rad/s² reach 2.4 rad/s > 0.5; braking at
    # |a-| = 40 rad/s² brings the velocity under the new bound within 1.9/40 s = 48 samples,
    # and the tanh law holds it there to one sample of acceleration (T·40 = 0.04 rad/s).
    assert planned[(switch - 1) * T_NS][1] == pytest.approx(40.0 * (switch - 1) * T, rel=0.05)
    assert all(planned[k * T_NS][1] <= 0.5 + 0.04 + 1e-9 for k in range(switch + 50, samples))
    planner.wait_for_line(r'parameters applied: v_max = 0\.5')
    assert planner.stop() == 0, planner.output


def _stamped(msg, k: int):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * T_NS, 1_000_000_000)
    msg.header.frame_id = ''
    return msg


def test_controller_refuses_or_applies_a_change_at_the_next_sample(launch, make_node):
    ctrl = launch(node_command('ehs_controller.controller_node'), 'controller')
    node = make_node('controller_param_client')
    params = ParamClient(node, 'controller')
    qos = contract.LOOP_QOS
    pub_est = node.create_publisher(JointState, contract.TOPIC_ESTIMATE, qos)
    pub_ref = node.create_publisher(JointTrajectory, contract.TOPIC_REFERENCE_PLANNED, qos)
    got: dict[int, float] = {}

    def on_command(msg: JointState) -> None:
        got[contract.stamp_to_ns(msg.header.stamp)] = msg.effort[0]

    sub = node.create_subscription(JointState, contract.TOPIC_VALVE_COMMAND, on_command, qos)
    spinner = Spinner(node)
    _matched(spinner, [pub_est, pub_ref], [sub])
    params.wait_ready(spinner)

    refused = {
        'controller': ('seso_bc', 'read-only'),
        'rho0': (0.5, 'read-only'),  # the funnel is a promise made at the start
        'k1': (0.0, "parameter 'k1' must be a number in (0, 1e+06] 1/s, got 0.0"),
        'restart_fill': (0.95, "parameter 'restart_threshold' must be greater than restart_fill"),
    }
    params.assert_refused(refused)
    assert params.get('u_limit') == math.inf

    def send(k: int) -> None:
        """A 0.3 rad step the plant never follows: commands of several volts."""
        ref = _stamped(JointTrajectory(), k)
        ref.joint_names = [contract.JOINT_NAME]
        ref.points = [JointTrajectoryPoint(positions=[0.3], velocities=[0.0], accelerations=[0.0])]
        est = _stamped(JointState(), k)
        est.name = list(contract.ESTIMATE_NAMES)
        est.position = [0.0] * 6
        pub_est.publish(est)
        pub_ref.publish(ref)

    switch, samples = 20, 40
    params.change_between(send, got, switch, samples, 'u_limit', 0.5)

    commands = [got[k * T_NS] for k in range(samples)]
    assert max(abs(u) for u in commands[:switch]) > 1.0  # unclipped before the change
    assert all(abs(u) <= 0.5 for u in commands[switch:])  # the clip from the next sample on
    paper = load_controller_params('proposed')
    core = BacksteppingController(load_model(), paper)
    expected = []
    for k in range(samples):
        if k == switch:
            core.set_params(paper.with_values({'u_limit': 0.5}))
        expected.append(core.step(sample_time(k, T_NS), 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, T))
    assert commands == expected
    ctrl.wait_for_line(r'parameters applied: u_limit = 0\.5')
    assert ctrl.stop() == 0, ctrl.output


def test_plant_takes_a_new_disturbance_from_the_next_period(launch, make_node):
    plant = launch(node_command('ehs_plant.plant_node'), 'plant')  # lockstep, eq 60 on
    node = make_node('plant_param_client')
    params = ParamClient(node, 'plant')
    qos = contract.LOOP_QOS
    pub = node.create_publisher(JointState, contract.TOPIC_VALVE_COMMAND, qos)
    start = node.create_client(Trigger, contract.SERVICE_SIM_START)
    switch, samples = 20, 60
    truth: dict[int, tuple[float, ...]] = {}

    def command(k: int) -> None:
        msg = JointState()
        contract.set_stamp(msg.header, k * T_NS)
        msg.name = [contract.VALVE_NAME]
        msg.effort = [0.0]
        pub.publish(msg)

    def on_encoder(msg: JointState) -> None:
        k = contract.stamp_to_ns(msg.header.stamp) // T_NS
        if k != switch and k < samples:  # the command of sample `switch` waits for the change
            command(k)

    def on_truth(msg: JointState) -> None:
        truth[contract.stamp_to_ns(msg.header.stamp) // T_NS] = tuple(msg.position)

    subs = [
        node.create_subscription(JointState, contract.TOPIC_ENCODER, on_encoder, qos),
        node.create_subscription(JointState, contract.TOPIC_SIM_TRUTH, on_truth, qos),
    ]
    spinner = Spinner(node)
    _matched(spinner, [pub], subs)
    params.wait_ready(spinner)

    refused = {
        'mode': ('realtime', 'read-only'),
        'valve_limit': (1.0, 'read-only'),
        'true_J': (0.3, 'read-only'),
        'disturbance.d1_frequency': (
            math.nan,
            "parameter 'disturbance.d1_frequency' must be a number and finite, got nan",
        ),
    }
    params.assert_refused(refused)

    spin_until(spinner, start.service_is_ready, 10.0, 'sim/start')
    future = start.call_async(Trigger.Request())
    spin_until(spinner, future.done, 10.0, 'the sim/start response')
    spin_until(spinner, lambda: switch in truth, 10.0, f'sample {switch}')
    assert params.set('disturbance.d1_amplitude', 1000.0).successful
    assert params.get('disturbance.d1_amplitude') == 1000.0
    command(switch)
    spin_until(spinner, lambda: samples - 1 in truth, 10.0, f'{samples} samples')

    # d1 = a1·sin(π/2·t) (eq 60): a1 = 500 up to the sample the change waited at, 1000 after.
    for k in range(1, samples):
        amplitude = 500.0 if k <= switch else 1000.0
        d1 = truth[k][3]
        assert d1 == pytest.approx(amplitude * math.sin(0.5 * math.pi * k * T), rel=1e-9), k
    plant.wait_for_line(r'parameters applied: disturbance\.d1_amplitude = 1000\.0')
    assert plant.stop() == 0, plant.output
