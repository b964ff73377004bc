# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Trip time of valve_driver_node's command watchdog, against the emulated board.

Starts ``ehs_board_emulator`` and ``valve_driver_node`` (real processes, UDP on 127.0.0.1,
DDS in a private domain) and, ``--repeat`` times, from an in-process stand-in controller:
streams commands answering every sample, arms, streams 0.3 s, stops. Two figures per trip:

- driver side: the ERROR status (``watchdog``) reaching this process minus the publication
  of the last command (includes the DDS hops both ways);
- board side (emulator record, board clock): the safe write that the driver's disarm caused
  minus the switch of the last command applied.

The board's own watchdog is set far above the driver's (``--board-watchdog-ms``), so the
driver's is the one measured. Quote ``bench_offline.py`` beside these numbers.

Usage::

    .venv/bin/python bench/bench_driver_watchdog.py [--watchdog 0.02 --repeat 5]
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.context import Context
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool

from ehs_hardware.board.keys import write_new_key
from ehs_hardware.board.protocol import Status
from ehs_runtime import contract
from ehs_runtime.config import config_path, load_yaml
from ehs_runtime.spinner import Spinner


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--watchdog', type=float, default=0.02, help='driver watchdog [s]')
    parser.add_argument('--board-watchdog-ms', type=float, default=1000.0)
    parser.add_argument('--repeat', type=int, default=5)
    parser.add_argument('--domain', type=int, default=int(os.environ.get('ROS_DOMAIN_ID', 87)))
    a = parser.parse_args()
    env = dict(os.environ, ROS_DOMAIN_ID=str(a.domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env['PYTHONUNBUFFERED'] = '1'
    with tempfile.TemporaryDirectory() as tmp:
        cfg = load_yaml(config_path('ehs_hardware', 'board.yaml'))
        cfg['board'].update(port=0, watchdog_ms=a.board_watchdog_ms, max_command_age=500)
        board_yaml = Path(tmp) / 'board.yaml'
        board_yaml.write_text(yaml.safe_dump(cfg))
        record = Path(tmp) / 'record.npz'
        key_file = write_new_key(Path(tmp) / 'rig.key')
        emulator = [
            sys.executable,
            '-m',
            'ehs_plant.emulator.cli',
            '--no-disturbance',
            '--key-file',
            str(key_file),
        ]
        emu = subprocess.Popen(
            [*emulator, '--port', '0', '--config', str(board_yaml), '--record', str(record)],
            stdout=subprocess.PIPE,
            text=True,
            env=env,
        )
        assert emu.stdout is not None
        port = re.search(r'udp [\d.]+:(\d+)', emu.stdout.readline()).group(1)
        params = [
            f'board:=udp://127.0.0.1:{port}',
            f'board_config:={board_yaml}',
            'valve_limit:=1.0',
            f'key_file:={key_file}',
            f'watchdog_timeout:={a.watchdog}',
            'max_sensor_age:=0.2',  # link loss must not trip first on a loaded machine
            'theta_min:=-100.0',
            'theta_max:=100.0',
        ]
        ros = ['-r', '__ns:=/ehs', *(x for p in params for x in ('-p', p))]
        driver = subprocess.Popen(
            [
                sys.executable,
                '-m',
                'ehs_hardware.valve_driver_node',
                '--ros-args',
                '-r',
                '__ns:=/ehs',
                *ros,
            ],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            driver_trips = measure(a.domain, a.repeat)
        finally:
            driver.send_signal(signal.SIGINT)
            driver.wait(15)
            emu.send_signal(signal.SIGINT)
            emu.wait(15)
        with np.load(record) as data:
            board_trips = board_side(data)
    board_ms = a.board_watchdog_ms
    print(f'driver watchdog_timeout {a.watchdog * 1e3:g} ms, board watchdog {board_ms:g} ms')
    show('driver side: ERROR status received - last command published', driver_trips)
    show('board side: safe write - switch of the last command (board clock)', board_trips)
    return 0


def show(what: str, values: list[float]) -> None:
    if not values:
        print(f'{what}: none measured')
        return
    ms = [v * 1e3 for v in values]
    print(
        f'{what}: min {min(ms):.2f} / median {statistics.median(ms):.2f} / max {max(ms):.2f} ms '
        f'({len(ms)} trips)'
    )


def board_side(data) -> list[float]:
    """Per trip: board time of the amplifier switching off minus the last command switch."""
    amp = (data['status'].astype(np.int64) & int(Status.AMP_ENABLED)) != 0
    switch = data['switch_time_us'].astype(np.int64)
    out = []
    for i in np.flatnonzero(amp[:-1] & ~amp[1:]):  # last row on, next row off
        out.append((switch[i + 1] - switch[i]) * 1e-6)
    return out


def measure(domain: int, repeat: int) -> list[float]:
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = Node('bench_controller', namespace='/ehs', context=context)
    state = {'stream': False, 'last_pub': 0.0}
    errors: list[float] = []
    pub = node.create_publisher(JointState, contract.TOPIC_VALVE_COMMAND, contract.LOOP_QOS)

    def on_encoder(msg: JointState) -> None:
        if state['stream']:
            cmd = JointState()
            cmd.header.stamp = msg.header.stamp
            cmd.name = [contract.VALVE_NAME]
            cmd.effort = [0.2]
            pub.publish(cmd)
            state['last_pub'] = time.monotonic()

    def on_diag(msg: DiagnosticArray) -> None:
        for s in msg.status:
            if s.level == DiagnosticStatus.ERROR and 'watchdog' in s.message:
                errors.append(time.monotonic())

    node.create_subscription(JointState, contract.TOPIC_ENCODER, on_encoder, contract.LOOP_QOS)
    node.create_subscription(DiagnosticArray, contract.TOPIC_DIAGNOSTICS, on_diag, 10)
    arm = node.create_client(SetBool, contract.SERVICE_VALVE_ARM)
    spinner = Spinner(node)

    def spin(seconds: float, until=lambda: False) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end and not until():
            spinner.spin_once(0.005)

    spin(20.0, arm.service_is_ready)
    trips = []
    for _ in range(repeat):
        state['stream'] = True
        spin(0.5)
        future = arm.call_async(SetBool.Request(data=True))
        spin(5.0, future.done)
        if not (future.done() and future.result().success):
            print('arm refused:', future.result().message if future.done() else 'no answer')
            continue
        spin(0.3)
        seen = len(errors)
        state['stream'] = False
        spin(5.0, lambda seen=seen: len(errors) > seen)
        if len(errors) > seen:
            trips.append(errors[seen] - state['last_pub'])
        spin(0.3)
    node.destroy_node()
    rclpy.try_shutdown(context=context)
    return trips


if __name__ == '__main__':
    raise SystemExit(main())
