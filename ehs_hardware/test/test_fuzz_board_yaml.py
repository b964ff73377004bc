# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Fuzzed board.yaml: :func:`load_board_settings` and :func:`load_calibration`.

The installed board.yaml with mutated values (NaN, inf, huge, wrong types, missing and
unknown keys, deep nesting) and as mutated bytes (truncated, bit-flipped, random, non-UTF-8):
either a :class:`~ehs_runtime.errors.EhsError`, or settings that rebuild from their own
values and a calibration every raw code of the frames (32-bit fields) converts to a finite
SI value and every finite valve command to a DAC code in the DAC range and in the frame's
``dac`` field. ``EHS_FUZZ=thorough`` runs many more examples.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import pytest
import yaml
from fuzz_strategies import fuzz, mutated, mutated_bytes
from hypothesis import given
from hypothesis import strategies as st

from ehs_hardware.board.calibration import BoardCalibration, load_calibration
from ehs_hardware.board.settings import BoardSettings, load_board_settings
from ehs_runtime.config import config_path, load_yaml
from ehs_runtime.errors import EhsError

BOARD_YAML = config_path('ehs_hardware', 'board.yaml')
DOC: dict[str, Any] = load_yaml(BOARD_YAML)
I32 = (-(2**31), 2**31 - 1)


@pytest.fixture(scope='module')
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp('board_yaml')


def _check_settings(s: BoardSettings) -> None:
    assert BoardSettings.from_mapping({**dataclasses.asdict(s), 'dac_update': s.dac_update}) == s
    assert 0 <= s.port <= 65535
    assert 0.0 < s.watchdog_ms < 10_000.0


def _check_calibration(cal: BoardCalibration) -> None:
    for code in (*I32, 0):
        assert math.isfinite(cal.encoder.to_rad(code))
        assert math.isfinite(cal.pressure_a.to_pa(code))
        assert math.isfinite(cal.pressure_b.to_pa(code))
    valve = cal.valve
    assert I32[0] <= valve.dac_min < valve.dac_max <= I32[1]
    for dac in (valve.dac_min, valve.dac_max, valve.zero_volt_code):
        assert math.isfinite(valve.to_command(dac))
    for u in (-1e300, -10.0, 0.0, 10.0, 1e300):
        code, _clamped = valve.to_dac(u)
        assert valve.dac_min <= code <= valve.dac_max


def _load_both(path: Path) -> None:
    for load, check in (
        (load_board_settings, _check_settings),
        (load_calibration, _check_calibration),
    ):
        try:
            value = load(path)
        except EhsError:
            continue
        check(value)  # type: ignore[operator]


def test_the_installed_board_yaml_passes_the_checks():
    _check_settings(load_board_settings(BOARD_YAML))
    _check_calibration(load_calibration(BOARD_YAML))


@fuzz(150)
@given(mutated(DOC))
def test_a_mutated_board_yaml_is_refused_or_consistent(folder: Path, doc: Any):
    path = folder / 'board.yaml'
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')
    _load_both(path)


@fuzz(150)
@given(mutated_bytes(BOARD_YAML.read_bytes()))
def test_board_yaml_bytes_damaged_are_refused_or_consistent(folder: Path, data: bytes):
    path = folder / 'board_bytes.yaml'
    path.write_bytes(data)
    _load_both(path)


@fuzz(150)
@given(
    st.dictionaries(
        st.sampled_from(['host', 'port', 'dac_update', 'watchdog_ms', 'max_command_age', 7]),
        st.one_of(st.integers(-(2**70), 2**70), st.floats(), st.text(max_size=5), st.none()),
    )
)
def test_board_settings_of_any_values_are_refused_or_consistent(values: dict[Any, Any]):
    try:
        settings = BoardSettings.from_mapping(values)
    except EhsError:
        return
    _check_settings(settings)
