# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Reference signals: values, analytic derivatives against finite differences, YAML builder."""

from __future__ import annotations

import math

import pytest

from ehs_planner.references import (
    Constant,
    Reference,
    ReferencePoint,
    Sequence,
    SetpointHold,
    Sine,
    Step,
    reference_from_mapping,
)
from ehs_runtime.errors import ParameterError

H = 1.0e-5  # finite-difference step [s]


def _central_difference(ref: Reference, t: float) -> tuple[float, float]:
    """(dr/dt, dṙ/dt) by central differences of position and of velocity."""
    lo, hi = ref.at(t - H), ref.at(t + H)
    return (hi.position - lo.position) / (2 * H), (hi.velocity - lo.velocity) / (2 * H)


TIMES = [0.0137 * i for i in range(1, 400)]


@pytest.mark.parametrize(
    'ref',
    [
        Sine(math.pi / 4, math.pi / 2),  # paper case 2
        Sine(0.3, 7.0, phase=1.2, offset=-0.4),
        Sine(2.0, 0.5, phase=-3.0),
    ],
)
def test_sine_derivatives_match_finite_differences(ref):
    for t in TIMES:
        point = ref.at(t)
        d_pos, d_vel = _central_difference(ref, t)
        scale = ref.amplitude * ref.frequency
        assert point.velocity == pytest.approx(d_pos, abs=1e-6 * scale)
        assert point.acceleration == pytest.approx(d_vel, abs=1e-6 * scale * ref.frequency)


def test_sine_value_is_offset_plus_amplitude_sin():
    ref = Sine(0.5, 2.0, phase=0.25, offset=1.0)
    assert ref.at(0.75).position == pytest.approx(1.0 + 0.5 * math.sin(2.0 * 0.75 + 0.25))
    assert Sine(math.pi / 4, math.pi / 2).at(1.0).position == pytest.approx(math.pi / 4)


@pytest.mark.parametrize(
    'ref',
    [
        Constant(0.7),
        Step(5.0, math.pi / 8),
        Sequence([(0.5, 1.0), (1.5, -2.0), (3.0, 0.25)]),
        SetpointHold(0.3),
    ],
)
def test_piecewise_constant_derivatives_are_zero_and_match_finite_differences_off_jumps(ref):
    for t in TIMES:
        point = ref.at(t)
        assert point.velocity == 0.0
        assert point.acceleration == 0.0
        if all(abs(t - jump) > 2 * H for jump in (0.5, 1.5, 3.0, 5.0)):
            assert _central_difference(ref, t) == (0.0, 0.0)


def test_step_switches_at_its_time():
    ref = Step(5.0, 0.3927, initial=0.1)
    assert ref.at(0.0) == ReferencePoint(0.1, 0.0, 0.0)
    assert ref.at(4.999).position == 0.1
    assert ref.at(5.0).position == pytest.approx(0.4927)  # initial 0.1 + amplitude 0.3927
    assert ref.at(9.0).position == pytest.approx(0.4927)


def test_sequence_holds_each_setpoint_until_the_next():
    ref = Sequence([[0.0, 0.0], [2.0, 0.5], [4.0, -0.25]], initial=9.0)
    assert ref.at(-1.0).position == 9.0
    assert ref.at(0.0).position == 0.0
    assert ref.at(1.999).position == 0.0
    assert ref.at(2.0).position == 0.5
    assert ref.at(3.9).position == 0.5
    assert ref.at(4.0).position == -0.25
    assert ref.at(100.0).position == -0.25
    assert ref.setpoints == ((0.0, 0.0), (2.0, 0.5), (4.0, -0.25))


def test_setpoint_hold_returns_the_latest_value_at_any_time():
    hold = SetpointHold()
    assert hold.at(3.0) == ReferencePoint(0.0, 0.0, 0.0)
    hold.set(0.5)
    assert hold.at(0.0).position == 0.5
    assert hold.at(1e6).position == 0.5
    assert hold.value == 0.5
    with pytest.raises(ParameterError):
        hold.set(math.nan)
    assert hold.value == 0.5  # a rejected value keeps the old one


@pytest.mark.parametrize(
    ('mapping', 'expected'),
    [
        ({'type': 'step', 'time': 5.0, 'amplitude': 0.3927}, Step(5.0, 0.3927)),
        ({'type': 'sine', 'amplitude': 0.785398, 'frequency': 1.570796}, Sine(0.785398, 1.570796)),
        (
            {'type': 'sequence', 'setpoints': [[0.0, 0.0], [2.0, 0.5]]},
            Sequence(((0.0, 0.0), (2.0, 0.5))),
        ),
        ({'type': 'constant', 'value': 1}, Constant(1.0)),
        (
            {'type': 'sine', 'amplitude': 1.0, 'frequency': 2.0, 'phase': 0.5, 'offset': 0.1},
            Sine(1.0, 2.0, 0.5, 0.1),
        ),
    ],
)
def test_reference_from_mapping_builds_the_yaml_examples(mapping, expected):
    ref = reference_from_mapping(mapping)
    assert ref == expected
    assert isinstance(ref, Reference)


def test_reference_from_mapping_builds_a_setpoint_hold():
    ref = reference_from_mapping({'type': 'setpoint', 'initial': 0.2})
    assert isinstance(ref, SetpointHold)
    assert ref.value == 0.2


@pytest.mark.parametrize(
    ('mapping', 'message'),
    [
        ([1, 2], 'mapping'),
        ({'time': 5.0}, 'type must be one of'),
        ({'type': 'ramp'}, 'type must be one of'),
        ({'type': ['step']}, 'type must be one of'),
        ({'type': 'constant', 'value': 0.0, 3: 1, 'a\nb': 2}, r"unknown key\(s\) 'a\\nb', 3 "),
        ({'type': 'step', 'time': 5.0}, 'missing key.*amplitude'),
        ({'type': 'step', 'time': 5.0, 'amplitude': 1.0, 'height': 2.0}, 'unknown key.*height'),
        ({'type': 'step', 'time': 'soon', 'amplitude': 1.0}, 'step time must be a number'),
        ({'type': 'sine', 'amplitude': 1.0, 'frequency': 0.0}, 'frequency must be > 0'),
        ({'type': 'sine', 'amplitude': math.inf, 'frequency': 1.0}, 'finite'),
        ({'type': 'constant', 'value': True}, 'number'),
        ({'type': 'sequence', 'setpoints': []}, 'non-empty'),
        ({'type': 'sequence', 'setpoints': 'abc'}, 'non-empty'),
        ({'type': 'sequence', 'setpoints': [[0.0, 1.0, 2.0]]}, 'pair'),
        ({'type': 'sequence', 'setpoints': [[1.0, 0.0], [1.0, 2.0]]}, 'increase strictly'),
        ({'type': 'sequence', 'setpoints': [[0.0, '1e5']]}, 'signed exponent'),
    ],
)
def test_bad_reference_mapping_is_rejected_clearly(mapping, message):
    with pytest.raises(ParameterError, match=message):
        reference_from_mapping(mapping)


def test_references_are_immutable():
    with pytest.raises(AttributeError):
        Step(1.0, 2.0).amplitude = 3.0  # type: ignore[misc]
