# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The excitation references against independent expectations: finite differences of their
own positions, the cycles a sweep must make (the integral of its frequency), the spectrum of
one multisine period (numpy's FFT), the hold rules of an APRBS, and the bounds."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from ehs_planner.config import load_planner_params
from ehs_planner.excitation import Aprbs, Chirp, Multisine, check_capability
from ehs_planner.references import reference_from_mapping
from ehs_runtime.errors import ParameterError

CHIRPS = [
    Chirp(0.2, 0.5, 3.0, 8.0, start=1.0, offset=0.3, fade=1.0),
    Chirp(0.2, 0.5, 3.0, 8.0, start=1.0, offset=0.3, sweep='logarithmic', fade=1.0),
    Chirp(0.1, 4.0, 0.2, 6.0, sweep='logarithmic'),  # downwards, no fade
]
MULTISINE = Multisine(0.15, 0.2, 5.0, period=5.0, duration=10.0, start=0.5, fade=1.0)


def _times(ref, n=4000):
    start, end = ref.start, ref.start + ref.duration
    return np.linspace(start + 1e-3, end - 1e-3, n)


@pytest.mark.parametrize('ref', [*CHIRPS, MULTISINE], ids=['lin', 'log', 'log-down', 'multi'])
def test_derivatives_are_those_of_the_position(ref):
    h = 1e-6
    for t in _times(ref, 400):
        p0, p1, p2 = (ref.at(t + d) for d in (-h, 0.0, h))
        velocity = (p2.position - p0.position) / (2 * h)
        acceleration = (p2.velocity - p0.velocity) / (2 * h)
        assert p1.velocity == pytest.approx(velocity, rel=1e-5, abs=1e-6)
        assert p1.acceleration == pytest.approx(acceleration, rel=1e-5, abs=1e-4)


@pytest.mark.parametrize('ref', CHIRPS, ids=['lin', 'log', 'log-down'])
def test_a_sweep_makes_the_cycles_its_frequency_integrates_to(ref):
    f0, f1, d = ref.f_start, ref.f_end, ref.duration
    if ref.sweep == 'linear':
        cycles = 0.5 * (f0 + f1) * d
    else:
        cycles = f0 * d * (f1 / f0 - 1.0) / math.log(f1 / f0)
    t = np.linspace(ref.start, ref.start + d, 400_001)
    r = np.array([ref.at(x).position for x in t]) - ref.offset
    crossings = np.count_nonzero(np.diff(np.signbit(r[1:-1])))  # ends sit at 0
    assert crossings == pytest.approx(2.0 * cycles, abs=2.0)
    assert np.max(np.abs(r)) <= ref.amplitude * (1.0 + 1e-12)


def test_a_multisine_period_has_its_harmonics_only_at_equal_amplitudes():
    ref = Multisine(0.1, 0.4, 3.0, period=5.0, duration=20.0)
    n = 5000  # samples of one period
    t = np.arange(n) * (ref.period / n)
    r = np.array([ref.at(x).position for x in t])
    spectrum = np.abs(np.fft.rfft(r)) * 2.0 / n
    band = np.arange(2, 16)  # 0.4-3.0 Hz at 0.2 Hz spacing: bins 2 .. 15
    assert list(ref.harmonics) == list(band)
    np.testing.assert_allclose(spectrum[band], ref.component, rtol=1e-9)
    outside = np.delete(spectrum, band)
    assert np.max(outside) < 1e-9 * ref.component
    assert np.max(np.abs(r)) == pytest.approx(ref.amplitude, rel=1e-3)  # peaks at amplitude
    rms = math.sqrt(np.mean(r**2))
    assert ref.crest_factor == pytest.approx(np.max(np.abs(r)) / rms, rel=1e-3)
    assert ref.crest_factor < 2.0  # Schroeder's phases (random ones: about 3)


def test_an_aprbs_holds_whole_multiples_of_its_minimum_within_its_levels():
    ref = Aprbs(-0.4, 0.6, min_hold=0.2, max_hold=1.0, duration=30.0, seed=7)
    times = np.array([s[0] for s in ref.switches])
    levels = np.array([s[1] for s in ref.switches])
    holds = np.diff(times) / 0.2
    np.testing.assert_allclose(holds, np.round(holds), atol=1e-9)
    assert set(np.round(holds).astype(int)) <= {1, 2, 3, 4, 5}
    assert len(set(np.round(holds).astype(int))) >= 4  # the holds vary
    assert np.all((levels >= -0.4) & (levels <= 0.6))
    assert levels.std() > 0.2  # amplitude-modulated, spread over the range
    assert ref.switches == replace(ref).switches  # the seed fixes it
    assert ref.switches != replace(ref, seed=8).switches
    prbs = Aprbs(-0.1, 0.1, min_hold=0.1, duration=2.0, binary=True)
    assert [lv for _, lv in prbs.switches][:4] == [0.1, -0.1, 0.1, -0.1]


@pytest.mark.parametrize(
    'ref',
    [CHIRPS[0], MULTISINE, Aprbs(0.1, 0.5, 0.2, 10.0, start=2.0, offset=0.3, fade=0.5)],
    ids=['chirp', 'multisine', 'aprbs'],
)
def test_it_fades_in_and_out_at_rest_at_its_offset(ref):
    for t in (ref.start - 1.0, ref.start, ref.start + ref.duration, ref.start + ref.duration + 1):
        p = ref.at(t)
        assert p.position == pytest.approx(ref.offset, abs=1e-12)
        assert p.velocity == pytest.approx(0.0, abs=1e-12)
    edge = ref.start + ref.fade
    before, after = ref.at(edge - 1e-9), ref.at(edge + 1e-9)
    assert before.position == pytest.approx(after.position, abs=1e-6)
    assert before.velocity == pytest.approx(after.velocity, abs=1e-4)


def test_an_excitation_outside_its_travel_is_refused():
    with pytest.raises(ParameterError, match=r'chirp spans \[0.1, 0.5\] rad, outside its travel'):
        Chirp(0.2, 1.0, 2.0, 5.0, offset=0.3, travel=[0.0, 0.45])
    with pytest.raises(ParameterError, match='aprbs spans'):
        Aprbs(-1.0, 1.0, 0.1, 5.0, travel=(-0.5, 0.5))
    Chirp(0.2, 1.0, 2.0, 5.0, offset=0.3, travel=[0.0, 0.5])  # just inside


def test_an_excitation_beyond_the_planners_bounds_is_refused_naming_the_scale():
    params = load_planner_params()  # ±30 rad/s, ±40 rad/s²
    fast = Chirp(0.2, 0.5, 10.0, 10.0)  # 0.2·(2π·10)² = 790 rad/s² at 10 Hz
    with pytest.raises(ParameterError, match=r'scale its amplitude by (\S+) or less') as exc:
        check_capability(fast, params)
    scale = float(str(exc.value).split('scale its amplitude by ')[1].split()[0])
    check_capability(replace(fast, amplitude=0.2 * scale * 0.999), params)
    check_capability(
        reference_from_mapping({'type': 'step', 'time': 1.0, 'amplitude': 9.0}), params
    )


def test_the_excitations_build_from_a_scenario_mapping():
    chirp = reference_from_mapping(
        {
            'type': 'chirp',
            'amplitude': 0.2,
            'f_start': 0.1,
            'f_end': 2.0,
            'duration': 10.0,
            'sweep': 'logarithmic',
            'fade': 1.0,
            'travel': [-1.0, 1.0],
        }
    )
    assert isinstance(chirp, Chirp)
    assert chirp.travel == (-1.0, 1.0)
    multi = reference_from_mapping(
        {
            'type': 'multisine',
            'amplitude': 0.1,
            'f_min': 0.2,
            'f_max': 2.0,
            'period': 5.0,
            'duration': 10.0,
        }
    )
    assert isinstance(multi, Multisine)
    aprbs = reference_from_mapping(
        {'type': 'aprbs', 'low': -0.2, 'high': 0.2, 'min_hold': 0.3, 'duration': 10.0, 'seed': 3}
    )
    assert isinstance(aprbs, Aprbs)
    for bad, message in [
        ({'type': 'chirp', 'amplitude': 0.2, 'f_start': 0.1, 'f_end': 2.0}, 'missing.*duration'),
        (
            {
                'type': 'chirp',
                'amplitude': 0.2,
                'f_start': 0.1,
                'f_end': 2.0,
                'duration': 1.0,
                'sweep': 'cubic',
            },
            'linear or logarithmic',
        ),
        (
            {
                'type': 'multisine',
                'amplitude': 0.1,
                'f_min': 0.21,
                'f_max': 0.29,
                'period': 5.0,
                'duration': 10.0,
            },
            'no harmonic',
        ),
        (
            {'type': 'aprbs', 'low': 0.2, 'high': -0.2, 'min_hold': 0.3, 'duration': 1.0},
            'low < high',
        ),
        (
            {
                'type': 'aprbs',
                'low': -0.2,
                'high': 0.2,
                'min_hold': 0.3,
                'duration': 1.0,
                'seed': 1.5,
            },
            'seed must be an integer',
        ),
        (
            {
                'type': 'chirp',
                'amplitude': 0.2,
                'f_start': 0.1,
                'f_end': 2.0,
                'duration': 1.0,
                'fade': 0.6,
            },
            r'fade must be in \[0, duration/2\]',
        ),
        (
            {
                'type': 'chirp',
                'amplitude': 0.2,
                'f_start': 0.1,
                'f_end': 2.0,
                'duration': 1.0,
                'travel': 'wide',
            },
            'travel must be',
        ),
    ]:
        with pytest.raises(ParameterError, match=message):
            reference_from_mapping(bad)


def test_a_sum_adds_its_terms_and_their_bounds() -> None:
    """r, ṙ, r̈ of a sum are the terms' sums (analytic derivatives of each term); its span and
    peaks are the sums of the terms' bounds, and its travel refuses a sum that leaves it."""
    chirp = {'type': 'chirp', 'amplitude': 0.3, 'f_start': 0.1, 'f_end': 1.0, 'duration': 10.0}
    multi = {'type': 'multisine', 'amplitude': 0.01, 'f_min': 1.0, 'f_max': 5.0,
             'period': 1.0, 'duration': 10.0}  # fmt: skip
    total = reference_from_mapping({'type': 'sum', 'terms': [chirp, multi]})
    a, b = reference_from_mapping(chirp), reference_from_mapping(multi)
    for t in (0.0, 1.37, 4.2, 9.9):
        expected = [x + y for x, y in zip(a.at(t), b.at(t), strict=True)]
        assert list(total.at(t)) == pytest.approx(expected, rel=1e-15, abs=1e-15)
    assert total.span == pytest.approx((-0.31, 0.31))
    assert total.peak_velocity == pytest.approx(a.peak_velocity + b.peak_velocity)
    with pytest.raises(ParameterError, match='outside its travel'):
        reference_from_mapping({'type': 'sum', 'terms': [chirp, multi], 'travel': [-0.3, 0.3]})
    with pytest.raises(ParameterError, match='sum term 0'):
        reference_from_mapping({'type': 'sum', 'terms': [{'type': 'step', 'time': 1.0}]})
