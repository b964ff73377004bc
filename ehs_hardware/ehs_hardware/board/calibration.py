# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Calibration of the I/O board: raw codes ↔ SI units (section ``calibration`` of board.yaml).

- encoder: ``θ = direction · resolution · (counts − zero_count)`` [rad];
- pressures, per channel: ``P = gain · adc + offset`` [Pa];
- valve: the controller's command ``u`` [V] is relative to the valve's hydraulic null, so
  the amplifier input is ``v = u + null_offset`` (0 V is not "stopped" on a real servo
  valve), clamped to ``[volt_min, volt_max]``, and the DAC code is
  ``round_half_up(dac_offset + dac_per_volt · v)`` clamped to ``[dac_min, dac_max]``
  (``round_half_up(x) = floor(x + 0.5)``: ties go towards +∞, the same on every platform).

Every conversion has its inverse, so the emulated board turns the physics into codes with the
same numbers a driver turns codes into SI.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from ehs_runtime.config import config_path, load_yaml, section
from ehs_runtime.errors import ConfigError
from ehs_runtime.params import key_list

__all__ = [
    'BoardCalibration',
    'EncoderCalibration',
    'PressureCalibration',
    'ValveCalibration',
    'load_calibration',
    'round_half_up',
]


#: The range of the frames' 32-bit signed codes (encoder counts, ADC and DAC codes).
_I32 = (-(2**31), 2**31 - 1)


def round_half_up(x: float) -> int:
    """Nearest integer, ties towards +∞ (``floor(x + 0.5)``)."""
    return math.floor(x + 0.5)


def _number(where: str, name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f'{where}.{name} must be a number, got {value!r}')
    if isinstance(value, int) and not -sys.float_info.max <= value <= sys.float_info.max:
        raise ConfigError(f'{where}.{name} must be finite, got an integer beyond a double')
    if not math.isfinite(value):
        raise ConfigError(f'{where}.{name} must be finite, got {value!r}')
    return float(value)


def _integer(where: str, name: str, value: Any) -> int:
    """An integer code: it must fit the frames' 32-bit signed fields."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f'{where}.{name} must be an integer, got {value!r}')
    if not _I32[0] <= value <= _I32[1]:
        raise ConfigError(
            f"{where}.{name} = {value} does not fit the frames' 32-bit codes "
            f'[{_I32[0]}, {_I32[1]}]'
        )
    return value


def _finite_over_codes(where: str, what: str, convert: Callable[[int], float]) -> None:
    """Refuse a calibration that turns a 32-bit code into inf (a value too large or small)."""
    for code in _I32:
        if not math.isfinite(convert(code)):
            raise ConfigError(f'{where}: {what} of code {code} is not finite: out of range')


def _keys(cls: type, values: Mapping[str, Any], where: str) -> None:
    names = [f.name for f in fields(cls)]
    unknown = set(values) - set(names)
    if unknown:
        raise ConfigError(f'{where}: unknown key(s) {key_list(unknown)}')
    missing = [n for n in names if n not in values]
    if missing:
        raise ConfigError(f'{where}: missing key(s) {", ".join(missing)}')


@dataclass(frozen=True)
class EncoderCalibration:
    """``θ = direction · resolution · (counts − zero_count)``."""

    resolution: float  # [rad/count], > 0
    zero_count: int  # [counts]
    direction: int  # +1 or −1

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], where: str) -> EncoderCalibration:
        _keys(cls, values, where)
        resolution = _number(where, 'resolution', values['resolution'])
        if resolution <= 0.0:
            raise ConfigError(f'{where}.resolution must be > 0 rad/count, got {resolution}')
        direction = _integer(where, 'direction', values['direction'])
        if direction not in (1, -1):
            raise ConfigError(f'{where}.direction must be 1 or -1, got {direction}')
        out = cls(resolution, _integer(where, 'zero_count', values['zero_count']), direction)
        _finite_over_codes(where, 'the angle', out.to_rad)
        return out

    def to_rad(self, counts: int) -> float:
        return self.direction * self.resolution * (counts - self.zero_count)

    def to_counts(self, theta: float) -> int:
        """The reading of an ideal encoder at ``theta`` [rad] (nearest count)."""
        return self.zero_count + self.direction * round_half_up(theta / self.resolution)


@dataclass(frozen=True)
class PressureCalibration:
    """``P = gain · adc + offset``."""

    gain: float  # [Pa/count], non-zero
    offset: float  # [Pa]

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], where: str) -> PressureCalibration:
        _keys(cls, values, where)
        gain = _number(where, 'gain', values['gain'])
        if gain == 0.0:
            raise ConfigError(f'{where}.gain must be non-zero Pa/count')
        out = cls(gain, _number(where, 'offset', values['offset']))
        _finite_over_codes(where, 'the pressure', out.to_pa)
        return out

    def to_pa(self, adc: int) -> float:
        return self.gain * adc + self.offset

    def to_adc(self, pressure: float) -> int:
        """The ADC code that reads closest to ``pressure`` [Pa]."""
        return round_half_up((pressure - self.offset) / self.gain)


@dataclass(frozen=True)
class ValveCalibration:
    """Valve command [V] ↔ DAC code, with the amplifier range and the valve's null offset."""

    dac_per_volt: float  # [counts/V], non-zero (negative: inverted wiring)
    dac_offset: float  # [counts] code of 0 V
    dac_min: int  # [counts]
    dac_max: int  # [counts]
    volt_min: float  # [V]
    volt_max: float  # [V]
    null_offset: float  # [V] input at which the valve is hydraulically centred

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], where: str) -> ValveCalibration:
        _keys(cls, values, where)
        out = cls(
            dac_per_volt=_number(where, 'dac_per_volt', values['dac_per_volt']),
            dac_offset=_number(where, 'dac_offset', values['dac_offset']),
            dac_min=_integer(where, 'dac_min', values['dac_min']),
            dac_max=_integer(where, 'dac_max', values['dac_max']),
            volt_min=_number(where, 'volt_min', values['volt_min']),
            volt_max=_number(where, 'volt_max', values['volt_max']),
            null_offset=_number(where, 'null_offset', values['null_offset']),
        )
        if out.dac_per_volt == 0.0:
            raise ConfigError(f'{where}.dac_per_volt must be non-zero counts/V')
        if not out.dac_min < out.dac_max:
            raise ConfigError(f'{where}: dac_min ({out.dac_min}) must be below dac_max')
        if not out.volt_min < 0.0 < out.volt_max:
            raise ConfigError(
                f'{where}: need volt_min < 0 < volt_max, got [{out.volt_min}, {out.volt_max}]'
            )
        if not out.volt_min <= out.null_offset <= out.volt_max:
            raise ConfigError(
                f'{where}.null_offset {out.null_offset} V lies outside '
                f'[{out.volt_min}, {out.volt_max}] V'
            )
        for name in ('volt_min', 'volt_max'):
            code = out.dac_offset + out.dac_per_volt * getattr(out, name)
            if not out.dac_min - 0.5 <= code < out.dac_max + 0.5:
                raise ConfigError(
                    f'{where}.{name} = {getattr(out, name)} V maps to DAC code {code:.1f}, '
                    f'outside [{out.dac_min}, {out.dac_max}]'
                )
        for code in (out.dac_min, out.dac_max):
            if not math.isfinite(out.to_command(code)):
                raise ConfigError(f'{where}: DAC code {code} maps to a voltage out of range')
        return out

    @property
    def zero_volt_code(self) -> int:
        """The DAC code of 0 V at the amplifier input (the board's safe value)."""
        return round_half_up(self.dac_offset)

    def input_voltage(self, u: float) -> float:
        """Amplifier input ``v = u + null_offset`` clamped to the amplifier range [V]."""
        v = u + self.null_offset
        return min(max(v, self.volt_min), self.volt_max)

    def to_dac(self, u: float) -> tuple[int, bool]:
        """DAC code for the valve command ``u`` [V rel. to the hydraulic null] and whether it
        was clamped (amplifier range or DAC range). ``u`` must be finite."""
        if not math.isfinite(u):
            raise ValueError(f'valve command must be finite, got {u!r}')
        raw = u + self.null_offset
        v = self.input_voltage(u)
        code = round_half_up(self.dac_offset + self.dac_per_volt * v)
        clamped_code = min(max(code, self.dac_min), self.dac_max)
        return clamped_code, (v != raw or clamped_code != code)

    def to_volts(self, dac: int) -> float:
        """The amplifier input voltage a DAC code outputs [V]."""
        return (dac - self.dac_offset) / self.dac_per_volt

    def to_command(self, dac: int) -> float:
        """The valve command (relative to the hydraulic null) a DAC code stands for [V]."""
        return self.to_volts(dac) - self.null_offset


@dataclass(frozen=True)
class BoardCalibration:
    """Encoder, both pressure channels and the valve."""

    encoder: EncoderCalibration
    pressure_a: PressureCalibration
    pressure_b: PressureCalibration
    valve: ValveCalibration

    @classmethod
    def from_mapping(
        cls, values: Mapping[str, Any], where: str = 'calibration'
    ) -> BoardCalibration:
        _keys(cls, values, where)
        parts: dict[str, Any] = {}
        for name, part in (
            ('encoder', EncoderCalibration),
            ('pressure_a', PressureCalibration),
            ('pressure_b', PressureCalibration),
            ('valve', ValveCalibration),
        ):
            if not isinstance(values[name], Mapping):
                raise ConfigError(f'{where}.{name} must be a mapping')
            parts[name] = part.from_mapping(values[name], f'{where}.{name}')
        return cls(**parts)


def load_calibration(path: str | Path | None = None) -> BoardCalibration:
    """The ``calibration`` section of ``path`` (default: the installed ``board.yaml``)."""
    path = config_path('ehs_hardware', 'board.yaml') if path is None else Path(path)
    data = load_yaml(path)
    if 'calibration' not in data:
        raise ConfigError(f'{path}: no `calibration:` section')
    values = section(data, 'calibration', path)
    return BoardCalibration.from_mapping(values, f'{path}: calibration')
