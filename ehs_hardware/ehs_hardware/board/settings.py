# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The ``board`` section of board.yaml: address, DAC update rule, the board's own watchdog."""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ehs_runtime.config import config_path, load_yaml, section
from ehs_runtime.errors import ConfigError, ParameterError
from ehs_runtime.params import key_list

__all__ = ['BoardSettings', 'DacUpdate', 'load_board_settings', 'parse_board_address']


class DacUpdate(str, enum.Enum):
    """When a command reaches the valve: on arrival (most analog boards) or at the next
    sample (cyclic buses). Both actuators honour the same rule."""

    IMMEDIATE = 'immediate'
    NEXT_TICK = 'next_tick'

    @classmethod
    def parse(cls, value: Any, where: str = 'dac_update') -> DacUpdate:
        try:
            return cls(value)
        except ValueError:
            raise ConfigError(
                f'{where} must be one of {", ".join(m.value for m in cls)}, got {value!r}'
            ) from None


@dataclass(frozen=True)
class BoardSettings:
    """Where the board is and how it behaves (board side; the driver reads the same)."""

    host: str = '127.0.0.1'
    port: int = 50700
    dac_update: DacUpdate = DacUpdate.IMMEDIATE
    watchdog_ms: float = 50.0  # no valid command for this long → 0 V, amplifier disabled
    max_command_age: int = 2  # a command must answer one of the board's last N + 1 samples

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], where: str = 'board') -> BoardSettings:
        known = {'host', 'port', 'dac_update', 'watchdog_ms', 'max_command_age'}
        unknown = set(values) - known
        if unknown:
            raise ConfigError(f'{where}: unknown key(s) {key_list(unknown)}')
        d = cls()
        host = values.get('host', d.host)
        port = values.get('port', d.port)
        watchdog = values.get('watchdog_ms', d.watchdog_ms)
        age = values.get('max_command_age', d.max_command_age)
        if not isinstance(host, str) or not host:
            raise ConfigError(f'{where}.host must be a non-empty string, got {host!r}')
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise ConfigError(f'{where}.port must be an integer in [0, 65535], got {port!r}')
        if (
            isinstance(watchdog, bool)
            or not isinstance(watchdog, (int, float))
            or not 0.0 < watchdog < 10_000.0
        ):
            raise ConfigError(f'{where}.watchdog_ms must be in (0, 10000) ms, got {watchdog!r}')
        if isinstance(age, bool) or not isinstance(age, int) or not 0 <= age <= 1000:
            raise ConfigError(
                f'{where}.max_command_age must be an integer in [0, 1000] samples, got {age!r}'
            )
        return cls(
            host=host,
            port=port,
            dac_update=DacUpdate.parse(
                values.get('dac_update', d.dac_update.value), f'{where}.dac_update'
            ),
            watchdog_ms=float(watchdog),
            max_command_age=age,
        )


def load_board_settings(path: str | Path | None = None) -> BoardSettings:
    """The ``board`` section of ``path`` (default: the installed ``board.yaml``)."""
    path = config_path('ehs_hardware', 'board.yaml') if path is None else Path(path)
    return BoardSettings.from_mapping(section(load_yaml(path), 'board', path), f'{path}: board')


def parse_board_address(value: str) -> tuple[str, int]:
    """``udp://HOST:PORT`` → (host, port); a ParameterError naming ``board`` otherwise."""
    rest = value.removeprefix('udp://')
    host, sep, port = rest.rpartition(':')
    if not value.startswith('udp://') or not sep or not host or not port.isdigit():
        raise ParameterError(f"parameter 'board' must be 'udp://HOST:PORT', got {value!r}")
    number = int(port)
    if not 0 < number <= 65535:
        raise ParameterError(f"parameter 'board': port must be in [1, 65535], got {number}")
    return host, number
