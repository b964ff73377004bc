# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Board calibration with non-identity values (offsets, direction −1, unequal gains, an
inverted unipolar DAC, a valve null offset), against numbers worked by hand here."""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import pytest
import yaml

from ehs_hardware.board.calibration import BoardCalibration, load_calibration, round_half_up
from ehs_hardware.board.settings import BoardSettings, DacUpdate, load_board_settings
from ehs_runtime.errors import ConfigError

CAL: dict[str, Any] = {
    'encoder': {'resolution': 0.001, 'zero_count': 1000, 'direction': -1},
    'pressure_a': {'gain': 500.0, 'offset': -1.0e6},
    'pressure_b': {'gain': 250.0, 'offset': 2.5e5},
    'valve': {
        'dac_per_volt': -256.0,  # inverted wiring, 12-bit unipolar DAC with 0 V at mid-scale
        'dac_offset': 2048.0,
        'dac_min': 0,
        'dac_max': 4095,
        'volt_min': -7.5,
        'volt_max': 7.5,
        'null_offset': 0.25,
    },
}


@pytest.fixture
def cal() -> BoardCalibration:
    return BoardCalibration.from_mapping(CAL)


def test_encoder_counts_to_rad(cal: BoardCalibration) -> None:
    assert cal.encoder.to_rad(1500) == pytest.approx(-0.5, abs=1e-15)  # -1 * 0.001 * 500
    assert cal.encoder.to_rad(750) == pytest.approx(0.25, abs=1e-15)
    assert cal.encoder.to_rad(1000) == 0.0
    assert cal.encoder.to_counts(0.3) == 700  # 1000 - 300
    assert cal.encoder.to_counts(-0.5) == 1500


def test_pressure_channels_have_their_own_gain_and_offset(cal: BoardCalibration) -> None:
    assert cal.pressure_a.to_pa(12000) == 5.0e6  # 500 * 12000 - 1e6
    assert cal.pressure_b.to_pa(12000) == 3.25e6  # 250 * 12000 + 2.5e5
    assert cal.pressure_a.to_adc(5.0e6) == 12000
    assert cal.pressure_b.to_adc(5.0e6) == 19000  # (5e6 - 2.5e5) / 250


def test_valve_volts_to_dac_with_null_offset(cal: BoardCalibration) -> None:
    v = cal.valve
    assert v.zero_volt_code == 2048
    assert v.to_dac(1.0) == (1728, False)  # v = 1.25 V: 2048 - 256 * 1.25
    assert v.to_dac(0.0) == (1984, False)  # u = 0 is v = null_offset, not 0 V
    assert v.to_dac(20.0) == (128, True)  # clamped at volt_max 7.5 V
    assert v.to_dac(-20.0) == (3968, True)  # clamped at volt_min -7.5 V
    assert v.to_dac(-0.25 + 1 / 512) == (2048, False)  # 2047.5: ties go towards +inf
    assert v.to_volts(1728) == 1.25
    assert v.to_command(1728) == 1.0
    assert v.to_command(v.zero_volt_code) == -0.25  # coil at 0 V is -null in valve terms
    with pytest.raises(ValueError, match='finite'):
        v.to_dac(math.nan)


def test_round_half_up() -> None:
    assert [round_half_up(x) for x in (-1.5, -0.5, 0.5, 1.5, 2.4999)] == [-1, 0, 1, 2, 2]


def test_dac_range_clamp_catches_what_the_volt_range_allows() -> None:
    cfg = copy.deepcopy(CAL)
    cfg['valve'].update(dac_min=100, volt_max=7.5)  # 7.5 V -> 128, inside
    cal = BoardCalibration.from_mapping(cfg)
    assert cal.valve.to_dac(20.0) == (128, True)


def _bad(path: tuple[str, ...], value: Any) -> dict[str, Any]:
    cfg = copy.deepcopy(CAL)
    node = cfg
    for key in path[:-1]:
        node = node[key]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return cfg


_DELETE = object()


@pytest.mark.parametrize(
    ('path', 'value', 'message'),
    [
        (('encoder', 'direction'), 0, r'calibration\.encoder\.direction must be 1 or -1'),
        (('encoder', 'resolution'), 0.0, r'resolution must be > 0'),
        (('encoder', 'resolution'), math.inf, r'resolution must be finite'),
        (('encoder', 'zero_count'), 1.5, r'zero_count must be an integer'),
        (('encoder', 'extra'), 1, r'unknown key\(s\) extra'),
        (('pressure_b', 'gain'), 0.0, r'pressure_b\.gain must be non-zero'),
        (('pressure_a', 'offset'), _DELETE, r'pressure_a: missing key\(s\) offset'),
        (('pressure_a', 'gain'), True, r'gain must be a number'),
        (('pressure_a', 'gain'), '500', r'gain must be a number'),
        (('valve', 'dac_per_volt'), 0.0, r'dac_per_volt must be non-zero'),
        (('valve', 'dac_max'), 0, r'dac_min \(0\) must be below dac_max'),
        (('valve', 'volt_max'), 9.0, r'volt_max = 9.0 V maps to DAC code -256.0'),
        (('valve', 'volt_min'), 0.5, r'need volt_min < 0 < volt_max'),
        (('valve', 'null_offset'), 8.0, r'null_offset 8.0 V lies outside'),
        (('valve',), 3, r'calibration\.valve must be a mapping'),
        (('encoder',), _DELETE, r'missing key\(s\) encoder'),
    ],
)
def test_validation_errors_name_the_key(path: tuple[str, ...], value: Any, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        BoardCalibration.from_mapping(_bad(path, value))


def test_installed_board_yaml_loads() -> None:
    cal = load_calibration()
    settings = load_board_settings()
    # 2 pi / 40960 rad per count, 10 V at 32767 counts
    assert cal.encoder.resolution == pytest.approx(2 * math.pi / 40960, rel=1e-15)
    assert cal.valve.to_dac(10.0) == (32767, False)
    assert settings.dac_update is DacUpdate.IMMEDIATE


def test_yaml_file_errors(tmp_path: Path) -> None:
    path = tmp_path / 'board.yaml'
    path.write_text(yaml.safe_dump({'board': {'port': 1}}))
    with pytest.raises(ConfigError, match='no `calibration:` section'):
        load_calibration(path)
    path.write_text(yaml.safe_dump({'calibration': _bad(('valve', 'dac_min'), 'x')}))
    with pytest.raises(ConfigError, match=rf'{path}: calibration\.valve\.dac_min must be an'):
        load_calibration(path)
    for values, message in (
        ({'dac_update': 'later'}, 'dac_update must be one of immediate, next_tick'),
        ({'port': 70000}, r'port must be an integer in \[0, 65535\]'),
        ({'watchdog_ms': 0}, 'watchdog_ms must be in'),
        ({'hostname': 'x'}, r'unknown key\(s\) hostname'),
    ):
        with pytest.raises(ConfigError, match=message):
            BoardSettings.from_mapping(values)


def test_the_worked_example_of_docs_hardware() -> None:
    """docs/hardware.md §4, the numbers as the page prints them."""
    cal = BoardCalibration.from_mapping(
        {
            'encoder': {'resolution': 2 * math.pi / 40960, 'zero_count': 12345, 'direction': -1},
            'pressure_a': {'gain': 25e6 * 3.3 / (2.4 * 65536), 'offset': -6.25e6},
            'pressure_b': {'gain': 524.0, 'offset': -6.2e6},
            'valve': {
                'dac_per_volt': 3276.0,
                'dac_offset': 3.0,
                'dac_min': -32768,
                'dac_max': 32767,
                'volt_min': -10.0,
                'volt_max': 10.0,
                'null_offset': 0.12,
            },
        }
    )
    assert cal.encoder.to_rad(10297) == pytest.approx(math.pi / 10, rel=1e-15)
    assert cal.pressure_a.gain == 524.5208740234375
    assert cal.pressure_a.to_pa(25000) == pytest.approx(6_863_021.85, abs=0.01)
    assert cal.pressure_b.to_pa(25000) == pytest.approx(6.9e6, abs=1e-6)
    assert cal.valve.to_dac(1.5) == (5310, False)
    assert cal.valve.to_command(5310) == pytest.approx(1.499963, abs=1e-6)
    assert cal.valve.to_dac(0.0) == (396, False)
    assert cal.valve.zero_volt_code == 3
    assert cal.valve.to_dac(12.0) == (32763, True)
