# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Faults the emulated board injects on request (command-line flags or a fault YAML).

Percentages apply to each frame independently (seeded, so a run repeats); times are seconds
of wall time since the emulator started. A YAML file holds the same keys at the top level
(or under ``faults:``); flags given on the command line override it.
"""

from __future__ import annotations

import math
import random
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from ehs_plant.config import load_yaml, section
from ehs_plant.errors import ConfigError

__all__ = ['FaultPlan', 'load_fault_plan']

_PERCENT = ('drop', 'drop_commands', 'duplicate', 'delay', 'corrupt')


@dataclass(frozen=True)
class FaultPlan:
    """What goes wrong, and when.

    drop : % of sensor frames not sent.
    drop_commands : % of received command frames ignored (lost on the way in).
    duplicate : % of sensor frames sent twice.
    delay : % of sensor frames sent ``delay_ms`` late (they overtake nothing: later frames
        overtake them, so they arrive reordered).
    delay_ms : that delay [ms].
    corrupt : % of sensor frames with one payload byte flipped after the CRC was computed.
    freeze_at, freeze_for : from ``freeze_at`` [s] for ``freeze_for`` [s] the board resends
        its last sensor frame verbatim every period (stuck firmware buffer).
    reboot_at : at this time [s] the board restarts: new boot id, sequence and board time
        from 0, DAC at 0 V, amplifier disabled, fault BOOT latched, peer forgotten.
    silent_at, silent_for : the board sends nothing in that window (it still obeys and
        judges commands, and its watchdog runs).
    estop_at, estop_for : the E-stop is pressed in that window.
    encoder_stuck_at, encoder_stuck_for : the encoder counts stay at their value of
        ``encoder_stuck_at`` in that window (a slipping coupling, a dead encoder); every
        other field of the frames is live.
    seed : seed of the random choices.
    """

    drop: float = 0.0
    drop_commands: float = 0.0
    duplicate: float = 0.0
    delay: float = 0.0
    delay_ms: float = 5.0
    corrupt: float = 0.0
    freeze_at: float = math.inf
    freeze_for: float = math.inf
    reboot_at: float = math.inf
    silent_at: float = math.inf
    silent_for: float = math.inf
    estop_at: float = math.inf
    estop_for: float = math.inf
    encoder_stuck_at: float = math.inf
    encoder_stuck_for: float = math.inf
    seed: int = 0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == 'seed':
                if isinstance(value, bool) or not isinstance(value, int):
                    raise ConfigError(f'fault seed must be an integer, got {value!r}')
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f'fault {f.name} must be a number, got {value!r}')
            if math.isnan(value) or value < 0.0:
                raise ConfigError(f'fault {f.name} must be >= 0, got {value!r}')
            if f.name in _PERCENT and value > 100.0:
                raise ConfigError(f'fault {f.name} is a percentage in [0, 100], got {value!r}')
            object.__setattr__(self, f.name, float(value))

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], where: str = 'faults') -> FaultPlan:
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise ConfigError(f'{where}: unknown fault key(s) {", ".join(unknown)}')
        return cls(**dict(values))

    @staticmethod
    def _window(t: float, start: float, length: float) -> bool:
        return start <= t < start + length

    def frozen(self, t: float) -> bool:
        return self._window(t, self.freeze_at, self.freeze_for)

    def silent(self, t: float) -> bool:
        return self._window(t, self.silent_at, self.silent_for)

    def estop(self, t: float) -> bool:
        return self._window(t, self.estop_at, self.estop_for)

    def encoder_stuck(self, t: float) -> bool:
        return self._window(t, self.encoder_stuck_at, self.encoder_stuck_for)

    def rng(self) -> random.Random:
        return random.Random(self.seed)


def load_fault_plan(path: str | Path, overrides: Mapping[str, Any]) -> FaultPlan:
    """A fault YAML (keys at the top level or under ``faults:``) with ``overrides`` on top."""
    data = load_yaml(path)
    values = section(data, 'faults', path) if 'faults' in data else dict(data)
    values.update(overrides)
    return FaultPlan.from_mapping(values, str(path))
