# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Faults of the ROS graph, with real processes over DDS (docs/reliability.md §1).

- a second controller on the domain: refused at start with exit 2 and one line, on this
  machine (the name lock) and as seen from another machine (``TMPDIR`` elsewhere: no shared
  lock, only the ROS graph); a running controller that sees a namesake appear reports ERROR
  on ``/diagnostics`` and logs it, and its valve command stays 0 V;
- a peer with an incompatible QoS on a loop topic (a BEST_EFFORT publisher to the
  controller's RELIABLE ``estimate`` subscription, a TRANSIENT_LOCAL subscription to
  its VOLATILE ``valve/command``): the controller logs an error naming the topic and the
  policy, and its ``/diagnostics`` go WARN naming them.
"""

from __future__ import annotations

import re
import subprocess
import time
from pathlib import Path

import pytest
from ros_harness import ManagedProcess, node_command, spin_until

from ehs_runtime import contract
from ehs_runtime.graph_guard import START_WINDOW

pytestmark = pytest.mark.ros

CONTROLLER = 'ehs_controller.controller_node'
_REFUSED = (
    r'^controller: a node /ehs/controller is already running on ROS_DOMAIN_ID {domain}: '
    r'refusing to start a second$'
)


class DiagnosticsWatch:
    """The last ``/diagnostics`` status of each name, taken in the test process."""

    def __init__(self, node) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        from ehs_runtime.spinner import Spinner

        self.last: dict[str, object] = {}
        node.create_subscription(DiagnosticArray, contract.TOPIC_DIAGNOSTICS, self._on, 100)
        self.spinner = Spinner(node)

    def _on(self, msg) -> None:
        for status in msg.status:
            self.last[status.name] = status

    def wait(self, name: str, condition, timeout: float, what: str):
        spin_until(
            self.spinner,
            lambda: name in self.last and condition(self.last[name]),
            timeout,
            what,
        )
        return self.last[name]


def _wait_listed(node, name: str, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while (name, '/ehs') not in [tuple(e) for e in node.get_node_names_and_namespaces()]:
        assert time.monotonic() < deadline, f'/ehs/{name} never appeared in the graph'
        time.sleep(0.05)


def _one_line(proc: ManagedProcess, pattern: str) -> None:
    """Beside the node's INFO lines (it says 'ready' once constructed), one line: ``pattern``."""
    lines = [line for line in proc.output.splitlines() if line.strip()]
    lines = [line for line in lines if not line.startswith('[INFO]')]
    assert len(lines) == 1, proc.output
    assert re.match(pattern, lines[0]), lines[0]


@pytest.mark.slow
def test_a_second_controller_is_refused_and_a_namesake_reported(
    launch, make_node, ros_env, tmp_path: Path
):
    from diagnostic_msgs.msg import DiagnosticStatus
    from sensor_msgs.msg import JointState

    first = launch(node_command(CONTROLLER), 'controller')
    started = time.monotonic()
    probe = make_node('graph_probe')
    _wait_listed(probe, 'controller')
    refused = _REFUSED.format(domain=ros_env.domain_id)

    # On this machine: the name lock refuses the second at once.
    second = launch(node_command(CONTROLLER), 'controller-2')
    assert second.wait(timeout=60.0) == 2, second.output
    _one_line(second, refused)

    # Past its start window the first is the older one: a namesake no longer stops it.
    time.sleep(max(0.0, START_WINDOW + 1.0 - (time.monotonic() - started)))
    # From "another machine" (no shared lock folder): the ROS graph shows the running one,
    # at start or within the newcomer's start window.
    env = {**ros_env.env, 'TMPDIR': str(tmp_path)}
    third = ManagedProcess(node_command(CONTROLLER), env, name='controller-3')
    began = time.monotonic()
    try:
        code = third.wait(timeout=START_WINDOW + 30.0)
    except subprocess.TimeoutExpired:  # it did not see the running one in its start window
        code = None
        # then the older one must see the newcomer: an ERROR, never two silent controllers
        first.wait_for_line(r'\[ERROR\].*another node /ehs/controller appeared', timeout=10.0)
    finally:
        third.stop()
    if code is None:
        pytest.skip(
            f'discovery on this machine took longer than the start window ({START_WINDOW:g} s; '
            f'the newcomer ran {time.monotonic() - began:.0f} s without seeing the running '
            'controller): the running one reported it (checked)'
        )
    assert code == 2, third.output
    _one_line(third, refused)
    assert first.running(), first.output

    # A namesake appearing beside the running controller (a node in this process, which no
    # check of ours governs): the running one reports ERROR and keeps its valve at 0 V.
    commands: list[float] = []
    watch = DiagnosticsWatch(probe)
    probe.create_subscription(
        JointState,
        contract.TOPIC_VALVE_COMMAND,
        lambda m: commands.extend(m.effort),
        contract.LOOP_QOS,
    )
    status = watch.wait(
        'controller: controller', lambda s: s.level != DiagnosticStatus.ERROR, 30.0, 'not ERROR'
    )
    namesake = make_node('controller')
    status = watch.wait(
        'controller: controller',
        lambda s: s.level == DiagnosticStatus.ERROR,
        30.0,
        'ERROR on /diagnostics',
    )
    assert 'a second node /ehs/controller is running' in status.message
    first.wait_for_line(r'\[ERROR\].*another node /ehs/controller appeared', timeout=10.0)
    namesake.destroy_node()
    watch.wait(
        'controller: controller',
        lambda s: s.level != DiagnosticStatus.ERROR,
        30.0,
        'the ERROR to clear once the namesake left',
    )
    assert first.running(), first.output
    assert all(u == 0.0 for u in commands), 'no engagement: the controller only sends 0 V'


@pytest.mark.slow
def test_an_incompatible_qos_peer_is_logged_and_reported(launch, make_node):
    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    controller = launch(node_command(CONTROLLER), 'controller')
    probe = make_node('qos_probe')
    _wait_listed(probe, 'controller')
    watch = DiagnosticsWatch(probe)
    best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    pub = probe.create_publisher(JointState, contract.TOPIC_ESTIMATE, best_effort)
    latched = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    probe.create_subscription(JointState, contract.TOPIC_VALVE_COMMAND, lambda m: None, latched)

    status = watch.wait(
        'controller: controller',
        lambda s: 'DURABILITY' in s.message and 'RELIABILITY' in s.message,
        30.0,
        'both incompatible peers on /diagnostics',
    )
    assert status.level == DiagnosticStatus.WARN, status
    estimate = contract.resolve(contract.TOPIC_ESTIMATE)
    command = contract.resolve(contract.TOPIC_VALVE_COMMAND)
    assert f'{estimate} (RELIABILITY)' in status.message
    assert f'{command} (DURABILITY)' in status.message
    for topic, policy in ((estimate, 'RELIABILITY'), (command, 'DURABILITY')):
        controller.wait_for_line(
            rf"\[ERROR\].*topic '{re.escape(topic)}': a (publisher|subscription) with an "
            rf'incompatible QoS \({policy}\)',
            timeout=10.0,
        )
    assert pub.get_subscription_count() == 0, 'incompatible: never matched'
    assert controller.running()
