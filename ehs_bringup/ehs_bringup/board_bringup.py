# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The board side of ``ehs_launch --realtime --hardware udp://HOST:PORT`` and ``--emulate``.

With a board the actuator is ``valve_driver_node`` (ehs_plant), in its own process or, with
``--compose``, in the control process beside the controllers (as ros2_control's controller
manager holds the hardware interface). ``--emulate`` first starts ``ehs_board_emulator`` on a
free loopback port (``--port 0``; the port is read from the line it prints) with the run's
scenario, so the emulated rig has the scenario's plant, deviations and eq-60 load; the load
starts when the controller engages, its clock from 0 there as the scenario's
(``--load-at-engage``, docs/realtime.md). The driver's settings come from here: the board
address, the period and the valve limit, which is mandatory with hardware
(docs/hardware.md).
"""

from __future__ import annotations

import math
import re
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from ehs_bringup.processes import Child, ProcessGroup
from ehs_hardware.board.settings import parse_board_address
from ehs_plant.defaults import load_plant_defaults
from ehs_runtime.errors import ConfigError
from ehs_workbench.scenario import Scenario

__all__ = [
    'DRIVER_MODULE',
    'DRIVER_NODE',
    'EMULATOR_MODULE',
    'driver_parameters',
    'emulator_command',
    'start_emulator',
]

DRIVER_MODULE = 'ehs_hardware.valve_driver_node'
#: The driver's node name (its section in the run's params file).
DRIVER_NODE = 'valve_driver'
EMULATOR_MODULE = 'ehs_plant.emulator.cli'
_LISTENING = re.compile(r'listening on udp (?P<host>[^\s:]+):(?P<port>\d+)')


def driver_parameters(
    scenario: Scenario, address: str, valve_limit: float | None
) -> dict[str, Any]:
    """The driver's parameters: the board address, the scenario's period, the valve limit
    (``valve_limit``, or the real-time plant's default ±10 V of plant.yaml when None)."""

    parse_board_address(address)  # a clear error before anything starts
    limit = valve_limit
    if limit is None:
        limit = scenario.plant.valve_limit
        if not math.isfinite(limit):
            limit = float(load_plant_defaults('realtime')['plant']['valve_limit'])
    return {'board': address, 'period': scenario.period, 'valve_limit': float(limit)}


def emulator_command(scenario_arg: str, period: float, faults: str | None = None) -> list[str]:
    """``python -m ehs_plant.emulator.cli`` for the run's scenario on a free port (with
    the fault plan ``faults``, a YAML file, when given)."""
    extra = ['--faults', str(Path(faults).resolve())] if faults else []
    return [
        sys.executable,
        '-m',
        EMULATOR_MODULE,
        '--port',
        '0',
        '--scenario',
        scenario_arg,
        '--period',
        repr(period),
        '--load-at-engage',
        *extra,
    ]


def start_emulator(
    group: ProcessGroup,
    argv: Sequence[str],
    env: Mapping[str, str],
    timeout: float,
    alive: Callable[[], bool],
) -> str:
    """Start the emulator in ``group``; its ``udp://HOST:PORT`` once it listens.

    Raises ConfigError when it exits first or prints no port within ``timeout`` [s].
    """
    found: dict[str, str] = {}
    ready = threading.Event()

    def on_line(_name: str, line: str) -> None:
        match = _LISTENING.search(line)
        if match and not ready.is_set():
            found['address'] = f'udp://{match["host"]}:{match["port"]}'
            ready.set()

    child = group.add(Child('board_emulator', argv, env, on_line=on_line))
    deadline = time.monotonic() + timeout
    while not ready.wait(0.05):
        if child.poll() is not None:
            raise ConfigError(f'the board emulator exited with code {child.poll()} at start')
        if time.monotonic() > deadline or not alive():
            raise ConfigError(f'the board emulator printed no port within {timeout:g} s')
    return found['address']
