# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Start ``ehs_board_emulator`` as a real process on 127.0.0.1 and drive it over UDP
(protocol version 2 under a fresh rig key per emulator, unless the arguments say
``--insecure`` or name a ``--key-file``)."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ehs_hardware.board.keys import load_key, write_new_key
from ehs_hardware.board.link import Answer, BoardLink
from ehs_hardware.board.protocol import SensorFrame

PORT_LINE = re.compile(r'listening on udp ([\d.]+):(\d+)')

#: A non-identity calibration: offsets, direction -1, unequal gains, inverted DAC.
CALIBRATION: dict[str, Any] = {
    'encoder': {'resolution': 1.0e-4, 'zero_count': 5000, 'direction': -1},
    'pressure_a': {'gain': 400.0, 'offset': -2.0e5},
    'pressure_b': {'gain': 300.0, 'offset': 1.0e5},
    'valve': {
        'dac_per_volt': -3000.0,
        'dac_offset': 100.0,
        'dac_min': -32768,
        'dac_max': 32767,
        'volt_min': -10.0,
        'volt_max': 10.0,
        'null_offset': 0.0,
    },
}


def write_board_yaml(path: Path, calibration: dict[str, Any] | None = None, **board: Any) -> Path:
    data = {
        # max_command_age 500 samples and a 300 ms watchdog: on a loaded machine the test's
        # driver loop is descheduled for tens of ms at times; the tests judge the rules, not
        # the machine (the watchdog test sets its own 50 ms)
        'board': {
            'host': '127.0.0.1',
            'port': 0,
            'watchdog_ms': 300.0,
            'max_command_age': 500,
            **board,
        },
        'calibration': calibration or CALIBRATION,
    }
    path.write_text(yaml.safe_dump(data))
    return path


def new_key_file(tmp_path: Path) -> Path:
    """A fresh rig key in a new file of ``tmp_path`` (mode 0600)."""
    return write_new_key(tmp_path / f'rig_{time.monotonic_ns()}.key')


@dataclass
class Emulator:
    proc: subprocess.Popen[str]
    port: int
    record_path: Path
    key_file: Path | None = None  # None: --insecure
    stderr: str = ''
    record: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def key(self) -> bytes | None:
        """The rig key the emulator was started with (None: insecure)."""
        return None if self.key_file is None else load_key(self.key_file)

    def link(self, **options: Any) -> BoardLink:
        """A driver link to this board, with its key."""
        return BoardLink('127.0.0.1', self.port, key=self.key, **options)

    def summary(self) -> dict[str, float]:
        return {
            k.removeprefix('summary_'): float(v)
            for k, v in self.record.items()
            if k.startswith('summary_')
        }


@contextmanager
def emulator(
    args: Sequence[str], tmp_path: Path, stop: int = signal.SIGTERM
) -> Iterator[Emulator]:
    """The emulator with ``args`` (plus ``--port 0 --record`` and, unless ``args`` has
    ``--insecure`` or ``--key-file``, a fresh ``--key-file``); stopped with ``stop`` on exit,
    which must end it with code 0 and a record."""
    record = tmp_path / f'record_{time.monotonic_ns()}.npz'
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    key_file: Path | None = None
    if '--key-file' in args:
        key_file = Path(args[list(args).index('--key-file') + 1])
    elif '--insecure' not in args:
        key_file = new_key_file(tmp_path)
        args = [*args, '--key-file', str(key_file)]
    proc = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'ehs_plant.emulator.cli',
            '--port',
            '0',
            '--record',
            str(record),
            *args,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        line = proc.stdout.readline() if proc.stdout else ''
        match = PORT_LINE.search(line)
        if match is None:
            proc.kill()
            raise AssertionError(f'no port line: {line!r} {proc.communicate()[1]!r}')
        emu = Emulator(proc, int(match.group(2)), record, key_file)
        yield emu
    finally:
        if proc.poll() is None:
            proc.send_signal(stop)
        try:
            _out, err = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise
    emu.stderr = err
    assert proc.returncode == 0, err
    with np.load(record) as data:
        emu.record = {k: data[k] for k in data.files}


def drive(link: BoardLink, seconds: float, decide: Answer | None = None) -> list[SensorFrame]:
    """Answer every new frame for ``seconds`` with ``decide(frame)`` = (dac, arm) or None."""
    return link.serve(decide, seconds)


def until(
    link: BoardLink, test: Callable[[SensorFrame], bool], decide: Answer | None, limit: float
) -> SensorFrame:
    """Drive until a frame satisfies ``test``; fail after ``limit`` seconds."""
    return link.serve(decide, limit, until=test)[-1]
