# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The parameter mechanism (ehs_runtime.params) on a settings class of this test's own."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import pytest

from ehs_runtime.errors import ParameterError
from ehs_runtime.params import FieldError, Params, as_finite, param


def _even(name: str, value: int) -> None:
    if value % 2:
        raise FieldError(name, 'must be even', value)


@dataclass(frozen=True)
class Knobs(Params):
    what: ClassVar[str] = 'knob'

    gain: float = param(1.0, 'a gain', unit='1/s', gt=0.0, le=10.0, runtime=True)
    level: float = param(0.0, 'a level', unit='m', ge=0.0)
    limit: float = param(math.inf, 'a limit; inf = none', unit='V', gt=0.0, le=math.inf)
    offset: float = param(0.0, 'any finite number')
    count: int = param(2, 'an even count', ge=1, le=100, rule=_even)
    law: str = param('sat', 'a law', choices=('sat', 'tanh'), runtime=True)
    on: bool = param(True, 'a switch')
    low: float = param(0.1, 'below high')
    high: float = param(0.9, 'above low')

    def validate(self) -> None:
        if not self.high > self.low:
            raise FieldError('high', f'must be greater than low ({self.low})', self.high)


@dataclass(frozen=True)
class Needs(Params):
    what: ClassVar[str] = 'needs'

    mass: float = param(description='a required mass', unit='kg', gt=0.0)
    spare: float = param(1.0, 'an optional one', gt=0.0)


@pytest.mark.parametrize(
    ('name', 'value'),
    [
        ('gain', 0.0),  # the open end itself
        ('gain', -1.0),
        ('gain', 10.0 + 1e-12),
        ('gain', math.nan),
        ('level', -1e-300),
        ('level', math.inf),  # unbounded above = finite
        ('offset', math.inf),
        ('offset', -math.inf),
        ('offset', math.nan),
        ('count', 0),
        ('count', 102),
        ('count', 3),  # the rule
        ('count', 2.0),
        ('count', True),
        ('law', 'bang'),
        ('law', 1),
        ('on', 1),
        ('gain', True),
        ('gain', None),
        ('gain', '1e5'),
    ],
)
def test_a_value_outside_its_field_is_refused_naming_the_field(name, value):
    with pytest.raises(FieldError) as info:
        Knobs(**{name: value})
    assert info.value.name == name
    assert str(info.value).startswith(f'{name} ')
    assert str(info.value).endswith(f'got {value!r}')


@pytest.mark.parametrize(
    ('name', 'value'),
    [
        ('gain', 1e-300),
        ('gain', 10.0),  # the closed end
        ('level', 0.0),
        ('limit', math.inf),  # le=inf admits inf
        ('offset', -1e300),
        ('count', 100),
        ('law', 'tanh'),
        ('on', False),
    ],
)
def test_a_value_inside_its_field_is_kept(name, value):
    assert getattr(Knobs(**{name: value}), name) == value


def test_the_message_names_the_value_and_the_allowed_range():
    with pytest.raises(FieldError, match=r'^gain must be a number in \(0, 10\] 1/s, got 0\.0$'):
        Knobs(gain=0.0)
    with pytest.raises(FieldError, match=r'^count must be an integer in \[1, 100\], got 0$'):
        Knobs(count=0)
    with pytest.raises(FieldError, match=r'^law must be one of sat, tanh, got .bang.$'):
        Knobs(law='bang')
    with pytest.raises(FieldError, match=r'^offset must be a number and finite, got inf$'):
        Knobs(offset=math.inf)


def test_an_integer_becomes_a_float_and_a_yaml_string_gets_a_hint():
    knobs = Knobs(gain=3, level=2)
    assert type(knobs.gain) is float
    assert knobs.gain == 3.0
    assert type(knobs.level) is float
    with pytest.raises(FieldError, match='signed exponent'):
        Knobs(gain='1e5')


def test_cross_field_checks_run_after_the_fields():
    with pytest.raises(FieldError, match=r'high must be greater than low \(0\.5\), got 0\.5'):
        Knobs(low=0.5, high=0.5)


def test_from_mapping_refuses_unknown_and_missing_keys_by_name():
    with pytest.raises(
        ParameterError, match=r'unknown knob parameter\(s\): gian, z \(known: gain,'
    ):
        Knobs.from_mapping({'gian': 1.0, 'z': 0})
    with pytest.raises(ParameterError, match=r'missing needs parameter\(s\): mass'):
        Needs.from_mapping({'spare': 2.0})
    with pytest.raises(ParameterError, match='must be a mapping'):
        Knobs.from_mapping([('gain', 1.0)])  # type: ignore[arg-type]
    assert Needs.from_mapping({'mass': 2}).mass == 2.0


def test_with_values_checks_like_a_new_instance():
    knobs = Knobs()
    changed = knobs.with_values({'gain': 5.0, 'law': 'tanh'})
    assert (changed.gain, changed.law, knobs.gain) == (5.0, 'tanh', 1.0)
    with pytest.raises(FieldError, match='gain'):
        knobs.with_values({'gain': 0.0})
    with pytest.raises(FieldError, match='high'):
        knobs.with_values({'low': 0.95})
    with pytest.raises(ParameterError, match='gian'):
        knobs.with_values({'gian': 1.0})


def test_as_dict_and_field_names_follow_the_declaration():
    knobs = Knobs(gain=2.0)
    assert list(knobs.as_dict()) == list(Knobs.field_names())
    assert Knobs.from_mapping(knobs.as_dict()) == knobs
    assert Knobs.runtime_fields() == {'gain', 'law'}


def test_as_finite_follows_the_unbounded_float_rule():
    assert as_finite('x', 3) == 3.0
    for bad in (math.nan, math.inf, True, '1.0'):
        with pytest.raises(FieldError, match=r'^x must be a number'):
            as_finite('x', bad)
