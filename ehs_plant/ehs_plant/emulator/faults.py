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
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from ehs_runtime.config import load_yaml, section
from ehs_runtime.errors import ConfigError, ParameterError
from ehs_runtime.params import Params, key_list, param

__all__ = ['FaultPlan', 'load_fault_plan']


def _percent(description: str) -> Any:
    return param(0.0, description, unit='%', ge=0.0, le=100.0)


def _instant(description: str) -> Any:
    return param(math.inf, description, unit='s', ge=0.0, le=math.inf)


@dataclass(frozen=True)
class FaultPlan(Params):
    """What goes wrong, and when (times in seconds since the emulator started; a window
    ``*_at``/``*_for`` that is not given never opens)."""

    what: ClassVar[str] = 'fault'

    drop: float = _percent('sensor frames not sent')
    drop_commands: float = _percent('received command frames ignored (lost on the way in)')
    duplicate: float = _percent('sensor frames sent twice')
    delay: float = _percent(
        'sensor frames sent delay_ms late (later frames overtake them: they arrive reordered)'
    )
    delay_ms: float = param(5.0, 'the delay of a delayed frame', unit='ms', ge=0.0)
    corrupt: float = _percent('sensor frames with one payload byte flipped after the CRC')
    freeze_at: float = _instant('the board resends its last sensor frame verbatim from here')
    freeze_for: float = _instant('... for this long (a stuck firmware buffer)')
    reboot_at: float = _instant(
        'the board restarts here: new boot id, sequence and time from 0, DAC at 0 V, '
        'amplifier disabled, BOOT latched, peer forgotten'
    )
    silent_at: float = _instant('the board sends nothing from here (it still obeys commands)')
    silent_for: float = _instant('... for this long')
    estop_at: float = _instant('the E-stop is pressed from here')
    estop_for: float = _instant('... for this long')
    encoder_stuck_at: float = _instant(
        'the encoder counts stay at their value from here (a slipping coupling)'
    )
    encoder_stuck_for: float = _instant('... for this long; every other field stays live')
    seed: int = param(0, 'seed of the random choices', ge=0)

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
    """A fault YAML (keys at the top level or under ``faults:``, not both) with ``overrides``
    on top."""
    data = load_yaml(path)
    if 'faults' in data and len(data) > 1:
        others = key_list(k for k in data if k != 'faults')
        raise ConfigError(f'{path}: keys beside `faults:` ({others}): put them under it')
    values = section(data, 'faults', path) if 'faults' in data else dict(data)
    values.update(overrides)
    try:
        return FaultPlan.from_mapping(values)
    except ParameterError as exc:
        raise ConfigError(f'{path}: {exc}') from None
