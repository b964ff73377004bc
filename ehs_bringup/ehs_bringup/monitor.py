# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The launcher's own node: graph connection check, start trigger, run metrics.

It subscribes with raw (serialized) callbacks to the few topics the metrics need and
deserializes them only after the run, so following a 1 kHz loop costs it little.

In a real-time run (``realtime=True``) there is no ``sim/start``: the control nodes come up
first (:meth:`wait_subscribed`), then the actuator, whose sensors are checked
(:meth:`wait_sensors`) before :meth:`engage` sets ``engage_stamp`` on the planner and the
controller (docs/realtime.md).
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Mapping, MutableSequence, Sequence
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory

from ehs_controller.params import load_controller_params
from ehs_controller.variants import VARIANTS
from ehs_runtime import contract, wire
from ehs_runtime.diagnostics import unmatched_inputs
from ehs_runtime.spinner import Spinner, make_spinner
from ehs_runtime.timebase import aligned_stamps, stamp_time
from ehs_workbench.metrics import run_outcome, tracking_metrics, with_outcome
from ehs_workbench.scenario import Scenario
from ehs_workbench.setup_loop import paper_rho

__all__ = ['Monitor']


def _followed_topics(collect: bool, realtime: bool) -> dict[str, type]:
    """The topics the monitor subscribes to and their types: the encoder, and with
    ``collect`` what the metrics need (in real time also ``valve/applied``: command timing)."""
    types: dict[str, type] = {contract.TOPIC_ENCODER: JointState}
    if collect:
        types[contract.TOPIC_REFERENCE_RAW] = JointTrajectory
        types[contract.TOPIC_REFERENCE_PLANNED] = JointTrajectory
        types[contract.TOPIC_VALVE_COMMAND] = JointState
        if realtime:
            types[contract.TOPIC_VALVE_APPLIED] = JointState
    return types


def _expected_subscribers(
    realtime: bool,
    tracked: str,
    composed: frozenset[str],
    fed: frozenset[str],
    expect_recorder: bool,
    followed: Mapping[str, type],
) -> dict[str, int]:
    """Minimum subscriber count per topic before time may start: the loop nodes that read it
    over DDS (not those that take it in the composed process from a node beside them:
    ehs_runtime.intra_process), the recorder (unless it takes the topic from ``record_feed``),
    and the monitor where it follows the topic."""
    readers: dict[str, tuple[str, ...]] = {
        contract.TOPIC_ENCODER: ('estimator', 'planner') if realtime else ('estimator',),
        contract.TOPIC_PRESSURE_A: ('estimator',),
        contract.TOPIC_PRESSURE_B: ('estimator',),
        contract.TOPIC_VALVE_APPLIED: ('estimator',),
        contract.TOPIC_ESTIMATE: ('controller', 'planner') if realtime else ('controller',),
        tracked: ('controller',),
        contract.TOPIC_VALVE_COMMAND: ('actuator',),
    }
    if not realtime:
        readers[contract.TOPIC_CLOCK] = ('planner',)
    over_dds = {
        topic: sum(
            1
            for role in roles
            if not (role in composed and contract.LOOP_PUBLISHER[topic] in composed)
        )
        for topic, roles in readers.items()
    }
    rec = 1 if expect_recorder else 0
    expected = {
        topic: n + (0 if topic in fed else rec) + (1 if topic in followed else 0)
        for topic, n in over_dds.items()
    }
    if fed and expect_recorder:
        expected[contract.TOPIC_RECORD_FEED] = 1
    return expected


class Monitor:
    """Follows one run of the node graph from the launcher process."""

    def __init__(
        self,
        scenario: Scenario,
        controller: str,
        expect_recorder: bool,
        collect: bool = True,
        realtime: bool = False,
        namespace: str = contract.NAMESPACE,
        actuator: str = 'plant',
        composed: frozenset[str] = frozenset(),
        fed: frozenset[str] = frozenset(),
    ) -> None:
        """``collect``: keep what the metrics need (without a recorder); otherwise only
        the encoder is followed, for progress and rate, and the metrics come from the bag.
        ``realtime``: the planner steps on the encoder (not /clock) and reads the estimate.
        ``actuator``: the actuator node's name (``plant``, or ``valve_driver`` with a board).
        ``composed``: the loop roles (``actuator``, ``estimator``, ``planner``,
        ``controller``) in one process whose topics go between them in-process.
        ``fed``: the topics the recorder takes from ``record_feed`` (it reads that instead)."""
        self.realtime = realtime
        self.namespace = namespace
        #: The last /diagnostics values of each node (e.g. the plant's jitter and overruns).
        self.last_diagnostics: dict[str, dict[str, str]] = {}
        #: Why the nodes refused, of the latest :meth:`set_parameters` call (node: reason).
        self.refusals: dict[str, str] = {}
        self.scenario = scenario
        self._period_ns = scenario.period_ns
        self.controller = controller
        self.variant = VARIANTS[controller]
        self.wall_s = 0.0
        #: Real time: each process's CPU time over the engaged run, as a fraction of a core.
        self.engaged_cpu: dict[str, float] = {}
        self.node = Node('launcher', namespace=namespace)
        self._encoder_count = 0
        self._last_rx = time.monotonic()
        self._first_sample_rx: float | None = None
        self._last_sample_rx = 0.0
        self._first_stamp: int | None = None
        self._newest_stamp = -1
        self._tracked = self.variant.tracked(
            contract.TOPIC_REFERENCE_RAW, contract.TOPIC_REFERENCE_PLANNED
        )
        self._types = _followed_topics(collect, realtime)
        # Real time with a recorder: only the newest encoder sample matters (progress, the
        # engagement stamp); a keep-all queue behind a busy launcher would give a stale one.
        self._newest_only = realtime and not collect
        # Without collecting, only the newest encoder sample is kept (progress, stamps): a
        # run of hours must not grow the launcher by every sample.
        self._raw: dict[str, MutableSequence[bytes]] = {
            topic: [] if collect else deque(maxlen=1) for topic in self._types
        }
        self._subscribe_samples()
        self._expected = _expected_subscribers(
            realtime, self._tracked, composed, fed, expect_recorder, self._types
        )
        self._absent = {contract.TOPIC_CLOCK}
        if actuator != 'plant':
            self._absent.add(contract.resolve(contract.TOPIC_SIM_TRUTH, namespace))
        # Nodes whose every input must be matched (their /diagnostics say so) before time starts.
        self._nodes_matched = {
            name: False for name in (actuator, 'estimator', 'planner', 'controller')
        }
        if expect_recorder:
            self._nodes_matched['recorder'] = False
        self.node.create_subscription(
            DiagnosticArray,
            contract.TOPIC_DIAGNOSTICS,
            self._on_diagnostics,
            contract.qos_profile(contract.DIAGNOSTICS_MONITOR_QOS_POLICY),
        )
        self._start = self.node.create_client(Trigger, 'sim/start')
        self._arm = self.node.create_client(SetBool, contract.SERVICE_VALVE_ARM)
        # The newest encoder sample is taken at each wake-up (at least every 50 ms), not
        # waited on: the launcher does not wake up for every sample.
        polled = (contract.TOPIC_ENCODER,) if self._newest_only else ()
        self._spinner = Spinner(self.node, polled=polled) if polled else make_spinner(self.node)

    def _subscribe_samples(self) -> None:
        """Raw subscriptions to the followed topics, into their stores of serialized
        messages (the newest sample only, best-effort, when only that matters)."""
        if self._newest_only:
            qos = contract.qos_profile(contract.NEWEST_SAMPLE_QOS_POLICY)
        else:
            qos = contract.RECORDER_QOS
        for topic, msg_type in self._types.items():
            self.node.create_subscription(msg_type, topic, self._collector(topic), qos, raw=True)

    def _collector(self, topic: str) -> Callable[[bytes], None]:
        store = self._raw[topic]

        def collect(data: bytes) -> None:
            store.append(data)
            self._last_rx = time.monotonic()

        def collect_sample(data: bytes) -> None:
            store.append(data)
            now = time.monotonic()
            self._last_rx = now
            stamp = wire.read_joint_state(data)[0]
            if stamp <= self._newest_stamp:  # a lockstep resend: the same sample once more
                return
            self._newest_stamp = stamp
            self._encoder_count += 1
            if self._first_stamp is None:
                self._first_stamp = stamp
            self._last_sample_rx = now
            if self._first_sample_rx is None:
                self._first_sample_rx = now

        return collect_sample if topic == contract.TOPIC_ENCODER else collect

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            node = status.name.split(':', 1)[0].strip()
            if node in self._nodes_matched:
                values = {kv.key: kv.value for kv in status.values}
                matched = values.get('inputs_matched') == 'true'
                if self.realtime and not matched:
                    # No /clock in real time (nor sim/truth on a board): the recorder's
                    # inputs that stay unmatched.
                    unmatched = set(filter(None, values.get('unmatched_inputs', '').split(',')))
                    matched = unmatched <= self._absent
                self._nodes_matched[node] = matched
            if node:
                self.last_diagnostics[node] = {kv.key: kv.value for kv in status.values}

    def missing(self) -> str:
        """Which topics still lack subscribers (for the error message)."""
        out = []
        for topic, want in self._expected.items():
            have = self.node.count_subscribers(contract.resolve(topic, self.namespace))
            if have < want:
                out.append(f'{contract.resolve(topic, self.namespace)} {have}/{want}')
        if not self.realtime and not self._start.service_is_ready():
            out.append('service sim/start')
        waiting = [name for name, ok in self._nodes_matched.items() if not ok]
        if waiting:
            out.append('inputs not matched yet in ' + ', '.join(waiting))
        mine = unmatched_inputs(self.node)
        if mine:
            out.append('launcher inputs ' + ', '.join(mine))
        return ', '.join(out) or 'nothing'

    def wait_connected(self, timeout: float, alive: Callable[[], bool]) -> bool:
        """Spin until every loop topic has its subscribers and sim/start is up."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and alive():
            self._spinner.spin_once(0.1)
            if self.missing() == 'nothing':
                return True
        return False

    def wait_subscribed(self, timeout: float, alive: Callable[[], bool]) -> bool:
        """Real time, before the actuator starts: every control node's and the recorder's
        subscriptions are in the graph (the actuator's ``valve/command`` excepted)."""
        deadline = time.monotonic() + timeout
        wanted = {t: n for t, n in self._expected.items() if t != contract.TOPIC_VALVE_COMMAND}
        while time.monotonic() < deadline and alive():
            self._spinner.spin_once(0.1)
            if all(
                self.node.count_subscribers(contract.resolve(t, self.namespace)) >= n
                for t, n in wanted.items()
            ):
                return True
        return False

    def wait_sensors(self, samples: int, timeout: float, alive: Callable[[], bool]) -> bool:
        """Real time: ``samples`` encoder samples seen, the last one finite."""
        deadline = time.monotonic() + timeout
        enc = self._raw[contract.TOPIC_ENCODER]
        while time.monotonic() < deadline and alive():
            self._spinner.spin_once(0.05)
            if self.samples() >= samples:
                _t, _n, position, _v, _e = wire.read_joint_state(enc[-1])
                if position and math.isfinite(position[0]):
                    return True
        return False

    def latest_stamp(self) -> int:
        """The stamp [ns] of the newest encoder sample seen (-1 before the first)."""
        enc = self._raw[contract.TOPIC_ENCODER]
        return wire.read_joint_state(enc[-1])[0] if enc else -1

    def engage(self, stamp: int, timeout: float) -> bool:
        """Set ``engage_stamp`` on the planner and the controller; True when both accepted."""
        value = Parameter('engage_stamp', Parameter.Type.INTEGER, stamp)
        return self.set_parameters({'planner': [value], 'controller': [value]}, timeout)

    def set_parameters(self, requests: dict[str, list[Parameter]], timeout: float) -> bool:
        """Set parameters on nodes of the namespace; True when every node accepted them all."""
        futures = []
        for name, parameters in requests.items():
            client = AsyncParameterClient(self.node, f'{self.namespace}/{name}')
            futures.append(client.set_parameters(parameters))
        deadline = time.monotonic() + timeout
        while not all(f.done() for f in futures) and time.monotonic() < deadline:
            self._spinner.spin_once(0.05)
        self.refusals = {
            name: (
                'no reply'
                if not f.done() or f.result() is None
                else '; '.join(r.reason for r in f.result().results if not r.successful)
            )
            for name, f in zip(requests, futures, strict=True)
        }
        self.refusals = {name: why for name, why in self.refusals.items() if why}
        return not self.refusals

    def wait_recorded(self, stamp: int, timeout: float) -> bool:
        """Spin until the recorder reports a ``valve/command`` at or after ``stamp`` in its
        bag (its /diagnostics ``newest_command_ns``): the publishers may stop then without
        taking undelivered messages with them. False after ``timeout`` [s]."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            newest = self.last_diagnostics.get('recorder', {}).get('newest_command_ns', '-1')
            if int(newest) >= stamp:
                return True
            self._spinner.spin_once(0.1)
        return False

    def arm(self, on: bool, timeout: float) -> tuple[bool, str]:
        """Call ``valve/arm`` (arm or disarm the actuator): (accepted, the reply's message)."""
        if not self._arm.wait_for_service(timeout_sec=min(timeout, 5.0)):
            return False, 'valve/arm not available'
        request = SetBool.Request()
        request.data = on
        future = self._arm.call_async(request)
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            self._spinner.spin_once(0.05)
        if not future.done() or future.result() is None:
            return False, f'no reply to valve/arm within {timeout:g} s'
        return bool(future.result().success), str(future.result().message)

    def start_plant(self, timeout: float) -> bool:
        """Call sim/start on the plant; True when it accepted."""
        future = self._start.call_async(Trigger.Request())
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            self._spinner.spin_once(0.05)
        return bool(future.done() and future.result() is not None and future.result().success)

    def spin_once(self, timeout: float) -> None:
        self._spinner.spin_once(timeout)

    def drain(self, quiet: float) -> None:
        """Spin until no message has arrived for ``quiet`` seconds (the loop's tail)."""
        while time.monotonic() - self._last_rx < quiet:
            self._spinner.spin_once(0.05)

    def samples(self) -> int:
        if self._newest_only:  # only some samples are taken: count them by their stamps
            if self._first_stamp is None:
                return 0
            return (self.latest_stamp() - self._first_stamp) // self._period_ns + 1
        return self._encoder_count

    def since_new_sample(self) -> float:
        """Seconds since the newest sample came (not a resend; inf before the first)."""
        return time.monotonic() - self._last_sample_rx if self._last_sample_rx else math.inf

    def steps_per_s(self) -> float | None:
        """Lockstep rate from the first to the last sample seen (no start-up, no tail)."""
        if self._first_sample_rx is None or self.samples() < 2:
            return None
        span = self._last_sample_rx - self._first_sample_rx
        return (self.samples() - 1) / span if span > 0 else None

    def sim_time(self) -> float:
        return self.samples() * self.scenario.period

    def complete(self) -> bool:
        return self.samples() > 0

    def _series(self, topic: str) -> dict[int, Any]:
        msg_type = self._types[topic]
        out = {}
        for data in self._raw[topic]:
            msg = deserialize_message(data, msg_type)
            out[contract.stamp_to_ns(msg.header.stamp)] = msg
        return out

    def metrics(self) -> dict[str, Any]:
        """The run's metrics (the offline study's schema), aligned by header stamp."""
        enc = self._series(contract.TOPIC_ENCODER)
        raw = self._series(contract.TOPIC_REFERENCE_RAW)
        tracked = raw if self._tracked == contract.TOPIC_REFERENCE_RAW else None
        if tracked is None:
            tracked = self._series(contract.TOPIC_REFERENCE_PLANNED)
        cmd = self._series(contract.TOPIC_VALVE_COMMAND)
        result = _tracking_result(self.scenario, self.controller, enc, raw, tracked, cmd)
        result['wall_s'] = self.wall_s
        return result

    def timing(self) -> dict[str, Any]:
        """Real time without a recorder: :func:`~ehs_workbench.timing.command_timing`."""
        return _command_timing(self._raw, self.scenario.period_ns)

    def close(self) -> None:
        self._spinner.shutdown()
        self.node.destroy_node()


def _tracking_result(
    scenario: Scenario,
    controller: str,
    enc: Mapping[int, Any],
    raw: Mapping[int, Any],
    tracked: Mapping[int, Any],
    cmd: Mapping[int, Any],
) -> dict[str, Any]:
    """:func:`~ehs_workbench.metrics.tracking_metrics` of the samples found in every series
    (messages by stamp), with the count of samples found and missing, and the run's outcome
    (:func:`~ehs_workbench.metrics.run_outcome`: a diverged run has no metrics)."""
    stamps = aligned_stamps(enc, raw, tracked, cmd)
    origin = min(raw) if raw else 0  # the engagement (0 in lockstep)
    t = np.array([stamp_time(s - origin) for s in stamps])
    x1 = np.array([enc[s].position[0] for s in stamps])
    r = np.array([raw[s].points[0].positions[0] for s in stamps])
    x1d = np.array([tracked[s].points[0].positions[0] for s in stamps])
    u = np.array([cmd[s].effort[0] for s in stamps])
    rho_of_t = paper_rho(load_controller_params('proposed'))
    rho = np.array([rho_of_t(ti) for ti in t])
    result: dict[str, Any] = tracking_metrics(t, x1, x1d, r, u, rho, scenario.windows)
    result['samples'] = len(stamps)
    result['samples_missing'] = scenario.samples - len(stamps)
    signals = {'t': t, 'x1': x1, 'x1d': x1d, 'r': r, 'u': u}
    return with_outcome(result, run_outcome(signals, controller))


def _command_timing(raw: Mapping[str, Sequence[bytes]], period_ns: int) -> dict[str, Any]:
    """:func:`~ehs_workbench.timing.command_timing` of the serialized messages ``raw``
    (topic: messages) of a real-time run."""
    from ehs_workbench.timing import command_timing, note_applied

    def efforts(topic: str) -> dict[int, float]:
        out = {}
        for data in raw.get(topic, []):
            t, _n, _p, _v, effort = wire.read_joint_state(data)
            if effort:
                out[t] = effort[0]
        return out

    applied: dict[int, float] = {}
    effect: dict[int, int] = {}  # exact, from a hardware actuator's detailed reports
    for data in raw.get(contract.TOPIC_VALVE_APPLIED, []):
        t, _n, _p, _v, effort = wire.read_joint_state(data)
        note_applied(applied, effect, t, effort, period_ns)

    encoder = {wire.read_joint_state(d)[0] for d in raw[contract.TOPIC_ENCODER]}
    engaged = [wire.read_trajectory_point(d)[0] for d in raw.get(contract.TOPIC_REFERENCE_RAW, [])]
    return command_timing(
        [s for s in engaged if s in encoder],
        efforts(contract.TOPIC_VALVE_COMMAND),
        applied,
        period_ns,
        effect if effect else None,
    )
