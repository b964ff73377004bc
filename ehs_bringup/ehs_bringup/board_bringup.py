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
address, the period, the valve limit, which is mandatory with hardware, and the rig's key
file (docs/hardware.md §1.10): ``--hardware`` needs ``--key-file``, the key the board was
given; ``--emulate`` makes a fresh key for each run (:func:`run_key_file`, a temporary file
of mode 0600 removed when the launcher exits) and hands it to both the emulated board and
the driver.
"""

from __future__ import annotations

import atexit
import math
import re
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from ehs_bringup.processes import Child, ProcessGroup
from ehs_hardware.board.keys import load_key, new_temporary_key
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
    'run_key_file',
    'start_emulator',
]

DRIVER_MODULE = 'ehs_hardware.valve_driver_node'
#: The driver's node name (its section in the run's params file).
DRIVER_NODE = 'valve_driver'
EMULATOR_MODULE = 'ehs_plant.emulator.cli'
_LISTENING = re.compile(r'listening on udp (?P<host>[^\s:]+):(?P<port>\d+)')
#: The emulated board's key of this process's run (made at the first use).
_RUN_KEY: list[Path] = []


def run_key_file() -> Path:
    """The emulated board's key of this run: a fresh random key in a temporary file of mode
    0600, made at the first call in this process and removed when it exits."""
    if not _RUN_KEY:
        path = new_temporary_key('ehs_launch_board_')
        _RUN_KEY.append(path)
        atexit.register(path.unlink, missing_ok=True)
    return _RUN_KEY[0]


def driver_parameters(
    scenario: Scenario, address: str, valve_limit: float | None, key_file: str | None
) -> dict[str, Any]:
    """The driver's parameters: the board address, the scenario's period, the valve limit
    (``valve_limit``, or the real-time plant's default ±10 V of plant.yaml when None) and
    the rig's key file (mandatory; a missing or open file is refused here, before anything
    starts)."""

    parse_board_address(address)  # a clear error before anything starts
    if key_file is None:
        raise ConfigError(
            '--hardware needs --key-file PATH, the key file the board was given '
            '(docs/hardware.md section 1.10)'
        )
    load_key(key_file)
    limit = valve_limit
    if limit is None:
        limit = scenario.plant.valve_limit
        if not math.isfinite(limit):
            limit = float(load_plant_defaults('realtime')['plant']['valve_limit'])
    return {
        'board': address,
        'period': scenario.period,
        'valve_limit': float(limit),
        'key_file': str(Path(key_file).resolve()),
    }


def emulator_command(
    scenario_arg: str, period: float, faults: str | None = None, record: str | None = None
) -> list[str]:
    """``python -m ehs_plant.emulator.cli`` for the run's scenario on a free port, with the
    run's fresh key (:func:`run_key_file`), the fault plan ``faults``, a YAML file, when
    given, and the board's per-sample record written to ``record`` on exit, when given."""
    extra = ['--faults', str(Path(faults).resolve())] if faults else []
    extra += ['--record', str(Path(record).resolve())] if record else []
    extra += ['--key-file', str(run_key_file())]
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
