# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""What the actuator tests share: a stand-in controller and the commands that start either
actuator (the simulated plant in real time, or valve_driver_node on ehs_board_emulator over
real UDP, protocol version 2 under the test's rig key), with test limits loose enough for a
loaded 2-core machine."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import yaml
from diagnostic_msgs.msg import DiagnosticArray
from ros_harness import node_command, spin_until
from sensor_msgs.msg import FluidPressure, JointState
from std_srvs.srv import SetBool

from ehs_hardware.board.keys import write_new_key
from ehs_runtime import contract
from ehs_runtime.spinner import Spinner

T_NS = 1_000_000
PLANT = 'ehs_plant.plant_node'
DRIVER = 'ehs_hardware.valve_driver_node'
# Non-identity calibration (offsets, direction -1, unequal gains, inverted DAC with an offset):
# a driver that ignores any of it publishes wrong SI values.
CALIBRATION = {
    'encoder': {'resolution': 2.0e-4, 'zero_count': -1234, 'direction': -1},
    'pressure_a': {'gain': 410.0, 'offset': -3.0e5},
    'pressure_b': {'gain': 290.0, 'offset': 2.0e5},
    'valve': {
        'dac_per_volt': -3100.0,
        'dac_offset': 57.0,
        'dac_min': -32768,
        'dac_max': 32767,
        'volt_min': -10.0,
        'volt_max': 10.0,
        'null_offset': 0.0,
    },
}
DAC_STEP = 1.0 / 3100.0  # [V]
VALVE_LIMIT = 2.0
#: Limits for tests on a loaded machine: a 1 s command watchdog, 2 s sensor age, travel and
#: speed limits out of reach; the rules themselves are tested in test_actuator_safety.py.
TEST_LIMITS = (
    'watchdog_timeout:=1.0',
    'max_sensor_age:=2.0',
    'arm_confirm_timeout:=2.0',
    'theta_min:=-100.0',
    'theta_max:=100.0',
    'velocity_max:=1000.0',
    'pressure_min:=-1.0e8',
    'pressure_max:=1.0e9',
)


def ros_params(params: tuple[str, ...] | list[str]) -> list[str]:
    return [a for p in params for a in ('-p', p)]


def board_yaml(tmp_path: Path, **board: object) -> Path:
    path = tmp_path / 'board.yaml'
    # a 2 s board watchdog (above the driver's 1 s) and 500 samples of command age: the
    # loaded test machine deschedules processes for tens of ms; the tests judge the rules
    settings = {'host': '127.0.0.1', 'port': 0, 'watchdog_ms': 2000.0, 'max_command_age': 500}
    path.write_text(yaml.safe_dump({'board': {**settings, **board}, 'calibration': CALIBRATION}))
    return path


def rig_key_file(folder: Path) -> Path:
    """The test's rig key in ``folder`` (made at the first call): the emulator and the
    driver started with a board.yaml of that folder share it."""
    path = folder / 'rig.key'
    return path if path.exists() else write_new_key(path)


def expected_code(u: float) -> int:
    v = CALIBRATION['valve']
    return math.floor(v['dac_offset'] + v['dac_per_volt'] * (u + v['null_offset']) + 0.5)


def start_emulator(launch, tmp_path: Path, config: Path, *extra: str):
    record = tmp_path / 'board_record.npz'
    cmd = [sys.executable, '-m', 'ehs_plant.emulator.cli', '--port', '0', '--config']
    if '--insecure' not in extra and '--key-file' not in extra:
        extra = ('--key-file', str(rig_key_file(config.parent)), *extra)
    emu = launch(
        [*cmd, str(config), '--no-disturbance', '--record', str(record), *extra], name='emu'
    )
    match = emu.wait_for_line(r'listening on udp ([\d.]+):(\d+)', timeout=20.0)
    return emu, int(match.group(2)), record


def start_driver(launch, port: int, config: Path, *params: str):
    args = [f'board:=udp://127.0.0.1:{port}', f'board_config:={config}']
    if not any(p.startswith(('insecure:=', 'key_file:=')) for p in params):
        args.append(f'key_file:={rig_key_file(config.parent)}')
    args += [f'valve_limit:={VALVE_LIMIT}', *TEST_LIMITS, *params]
    return launch(node_command(DRIVER, *ros_params(args)), name='driver')


def start_plant(launch, dac_update: str, *params: str):
    args = ['mode:=realtime', f'dac_update:={dac_update}', 'disturbance.enabled:=false']
    args += [f'valve_limit:={VALVE_LIMIT}', *TEST_LIMITS, *params]
    return launch(node_command(PLANT, *ros_params(args)), name='plant')


class Controller:
    """A stand-in controller: answers each encoder sample with ``u`` (when streaming)."""

    def __init__(self, node, status_prefix: str) -> None:
        self.node = node
        self.status_prefix = status_prefix
        self.u: float | None = None
        self.nan_next = 0  # answer this many samples with NaN
        self.encoder: list[tuple[int, float, float]] = []  # (stamp, theta, receive time)
        self.encoder_msgs: list[JointState] = []
        self.pressure: dict[str, dict[int, FluidPressure]] = {'a': {}, 'b': {}}
        self.applied: list[tuple[int, dict[str, float]]] = []
        self.status: list[tuple[float, object]] = []
        self.sent: list[tuple[int, float, float]] = []  # (stamp, u, publish time)
        qos = contract.LOOP_QOS
        self.pub = node.create_publisher(JointState, contract.TOPIC_VALVE_COMMAND, qos)
        self.subs = [
            node.create_subscription(JointState, contract.TOPIC_ENCODER, self._on_encoder, qos),
            node.create_subscription(
                FluidPressure, contract.TOPIC_PRESSURE_A, self._pressure('a'), qos
            ),
            node.create_subscription(
                FluidPressure, contract.TOPIC_PRESSURE_B, self._pressure('b'), qos
            ),
            node.create_subscription(
                JointState, contract.TOPIC_VALVE_APPLIED, self._on_applied, qos
            ),
            node.create_subscription(
                DiagnosticArray, contract.TOPIC_DIAGNOSTICS, self._on_diag, 10
            ),
        ]
        self.arm_client = node.create_client(SetBool, contract.SERVICE_VALVE_ARM)
        self.spinner = Spinner(node)

    def _pressure(self, which: str):
        def callback(msg: FluidPressure) -> None:
            self.pressure[which][contract.stamp_to_ns(msg.header.stamp)] = msg

        return callback

    def _on_encoder(self, msg: JointState) -> None:
        t = contract.stamp_to_ns(msg.header.stamp)
        self.encoder.append((t, msg.position[0], time.monotonic()))
        if len(self.encoder_msgs) < 200:
            self.encoder_msgs.append(msg)
        if self.u is not None:
            u = math.nan if self.nan_next else self.u
            self.nan_next = max(0, self.nan_next - 1)
            self.command(t, u)

    def command(self, t: int, u: float, names=(contract.VALVE_NAME,), effort=None) -> None:
        msg = JointState()
        contract.set_stamp(msg.header, t)
        msg.name = list(names)
        msg.effort = [u] if effort is None else list(effort)
        self.pub.publish(msg)
        self.sent.append((t, u, time.monotonic()))

    def _on_applied(self, msg: JointState) -> None:
        t = contract.stamp_to_ns(msg.header.stamp)
        self.applied.append((t, dict(zip(msg.name, msg.effort, strict=True))))

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for s in msg.status:
            if s.name.startswith(self.status_prefix):
                self.status.append((time.monotonic(), s))

    def values(self) -> dict[str, str]:
        return {kv.key: kv.value for kv in self.status[-1][1].values}

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.spinner.spin_once(0.01)

    def wait(self, test, timeout: float, what: str) -> None:
        spin_until(self.spinner, test, timeout, what)

    def arm(self, on: bool = True) -> SetBool.Response:
        self.wait(self.arm_client.service_is_ready, 15.0, 'valve/arm')
        future = self.arm_client.call_async(SetBool.Request(data=on))
        self.wait(future.done, 10.0, 'the valve/arm response')
        return future.result()

    def arm_until(self, timeout: float) -> SetBool.Response:
        """Call valve/arm until it is accepted (a fault's cause may still be clearing)."""
        deadline = time.monotonic() + timeout
        while True:
            response = self.arm()
            if response.success or time.monotonic() > deadline:
                return response
            self.spin(0.2)

    def settle_at(self, key: str, value: float, tol: float = 0.0, n: int = 30) -> None:
        """Wait until the last ``n`` valve/applied all have ``key`` within ``tol`` of
        ``value`` (the outcome, never a timing: a lagging client sees the backlog first)."""

        def settled() -> bool:
            last = self.applied[-n:]
            return len(last) == n and all(abs(v[key] - value) <= tol for _, v in last)

        try:
            self.wait(settled, 15.0, f'{key} to settle at {value}')
        except TimeoutError as exc:
            last = self.status[-1][1].message if self.status else 'no status'
            raise AssertionError(f'{exc}; actuator status: {last}') from None

    def wait_status(self, test, timeout: float, what: str) -> object:
        seen = len(self.status)

        def found() -> bool:
            return any(test(s) for _, s in self.status[seen:])

        self.wait(found, timeout, what)
        return next(s for _, s in self.status[seen:] if test(s))
