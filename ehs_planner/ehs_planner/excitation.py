# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Excitation references for identifying a rig's model (docs/spec.md §3.5), with analytic
derivatives like the paper's references (:mod:`ehs_planner.references`).

Each runs from ``start`` for ``duration`` [s] around ``offset`` [rad] and rests at ``offset``
outside that interval. A raised-cosine window of ``fade`` [s] at both ends brings it in and
out smoothly (position, velocity and acceleration continuous at the ends):
``w(τ) = (1 − cos(π τ / fade)) / 2`` over the first ``fade`` seconds, mirrored over the
last, 1 in between.

- :class:`Chirp` – ``r = offset + w·A·sin φ(τ)``, the frequency swept from ``f_start`` to
  ``f_end`` [Hz], linearly (``f = f0 + (f1 − f0) τ/D``, ``φ = 2π (f0 τ + (f1 − f0) τ²/2D)``)
  or logarithmically (``f = f0 (f1/f0)^(τ/D)``, ``φ = 2π f0 D (f/f0 − 1)/ln(f1/f0)``).
- :class:`Multisine` – ``r = offset + w·Σ_k a·sin(2π k τ/P + φ_k)`` over every harmonic
  ``k/P`` of the base period ``P`` inside ``[f_min, f_max]``, with Schroeder's phases
  ``φ_k = −π k'(k' − 1)/K`` (``k' = 1 … K``: a low crest factor) and ``a`` set so that the
  sum peaks at ``amplitude``; :attr:`Multisine.crest_factor` is its peak over its RMS.
- :class:`Aprbs` – an amplitude-modulated pseudo-random binary sequence: levels drawn
  uniformly in ``[low, high]`` (``binary``: alternating ``low`` and ``high``, a PRBS), each
  held a random whole number of ``min_hold`` up to ``max_hold`` [s] (seeded, reproducible),
  ``r = offset + w·(level − offset)``. Piecewise constant between the fades: its jumps are
  what the planner smooths (as for :class:`~ehs_planner.references.Sequence`).

**Bounds.** Every excitation stays inside its ``travel`` range ``[low, high]`` [rad] (refused
at construction otherwise). :func:`check_capability` refuses one whose peak velocity or
acceleration (:attr:`peak_velocity`, :attr:`peak_acceleration`: bounds from the formulas
above) exceeds the planner's bounds: the planner would cut it, and the rig would see another
excitation than the one designed. The message names the largest amplitude that fits.
"""

from __future__ import annotations

import bisect
import math
import random
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ehs_planner.planner import PlannerParams
from ehs_planner.references import ReferencePoint
from ehs_runtime.errors import ParameterError
from ehs_runtime.params import as_finite

__all__ = ['SUM_TERMS', 'Aprbs', 'Chirp', 'Multisine', 'Sum', 'check_capability']

_TWO_PI = 2.0 * math.pi
#: Samples per base period on which a multisine's peak is found (its components are
#: harmonics of the period: the sum repeats with it).
_PEAK_GRID = 8192


def _window(tau: float, duration: float, fade: float) -> tuple[float, float, float]:
    """``(w, ẇ, ẅ)`` of the raised-cosine fade at ``τ`` ∈ [0, duration]."""
    if fade <= 0.0:
        return 1.0, 0.0, 0.0
    if tau < fade:
        sign, x = 1.0, tau
    elif tau > duration - fade:
        sign, x = -1.0, duration - tau
    else:
        return 1.0, 0.0, 0.0
    k = math.pi / fade
    return (
        0.5 * (1.0 - math.cos(k * x)),
        sign * 0.5 * k * math.sin(k * x),
        0.5 * k * k * math.cos(k * x),
    )


def _window_peaks(fade: float) -> tuple[float, float]:
    """``max |ẇ|``, ``max |ẅ|`` of the fade (0, 0 without one)."""
    if fade <= 0.0:
        return 0.0, 0.0
    k = math.pi / fade
    return 0.5 * k, 0.5 * k * k


def _travel(what: str, value: Any) -> tuple[float, float]:
    """``[low, high]`` [rad] (either may be infinite: no limit that side)."""
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ParameterError(f'{what} travel must be [low, high] in rad, got {value!r}')
    for bound in value:
        if isinstance(bound, bool) or not isinstance(bound, (int, float)) or math.isnan(bound):
            raise ParameterError(f'{what} travel must be two numbers [rad], got {value!r}')
    low, high = float(value[0]), float(value[1])
    if not low < high:
        raise ParameterError(f'{what} travel must have low < high, got {value!r}')
    return low, high


def _check_span(what: str, low: float, high: float, travel: tuple[float, float]) -> None:
    if low < travel[0] or high > travel[1]:
        raise ParameterError(
            f'{what} spans [{low:g}, {high:g}] rad, outside its travel '
            f'[{travel[0]:g}, {travel[1]:g}] rad'
        )


@dataclass(frozen=True, slots=True)
class _Timing:
    """When an excitation runs: ``start``, ``duration``, ``fade`` [s], checked."""

    what: str
    start: float
    duration: float
    fade: float

    def __post_init__(self) -> None:
        for name in ('start', 'duration', 'fade'):
            as_finite(f'{self.what} {name}', getattr(self, name))
        if self.duration <= 0.0:
            raise ParameterError(f'{self.what} duration must be > 0 s, got {self.duration!r}')
        if not 0.0 <= 2.0 * self.fade <= self.duration:
            raise ParameterError(
                f'{self.what} fade must be in [0, duration/2] s, got {self.fade!r}'
            )

    def local(self, t: float) -> float | None:
        """``τ = t − start`` inside the run, None outside it."""
        tau = t - self.start
        return tau if 0.0 <= tau <= self.duration else None


@dataclass(frozen=True, slots=True)
class Chirp:
    """A swept sine (see the module doc). Frequencies in Hz, ``amplitude`` in rad."""

    amplitude: float
    f_start: float
    f_end: float
    duration: float
    start: float = 0.0
    offset: float = 0.0
    sweep: str = 'linear'
    fade: float = 0.0
    travel: tuple[float, float] = (-math.inf, math.inf)
    _timing: _Timing = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ('amplitude', 'f_start', 'f_end', 'offset'):
            object.__setattr__(self, name, as_finite(f'chirp {name}', getattr(self, name)))
        object.__setattr__(self, '_timing', _Timing('chirp', self.start, self.duration, self.fade))
        if self.amplitude <= 0.0:
            raise ParameterError(f'chirp amplitude must be > 0 rad, got {self.amplitude!r}')
        if self.f_start <= 0.0 or self.f_end <= 0.0:
            raise ParameterError('chirp f_start and f_end must be > 0 Hz')
        if self.sweep not in ('linear', 'logarithmic'):
            raise ParameterError(f'chirp sweep must be linear or logarithmic, got {self.sweep!r}')
        if self.sweep == 'logarithmic' and self.f_start == self.f_end:
            raise ParameterError('a logarithmic chirp needs f_start != f_end')
        travel = _travel('chirp', self.travel)
        object.__setattr__(self, 'travel', travel)
        span = (self.offset - self.amplitude, self.offset + self.amplitude)
        _check_span('chirp', *span, travel)

    def _phase(self, tau: float) -> tuple[float, float, float]:
        """``(φ, φ̇, φ̈)`` at ``τ``."""
        f0, f1, d = self.f_start, self.f_end, self.duration
        if self.sweep == 'linear':
            rate = (f1 - f0) / d
            f = f0 + rate * tau
            return _TWO_PI * (f0 * tau + 0.5 * rate * tau * tau), _TWO_PI * f, _TWO_PI * rate
        growth = math.log(f1 / f0) / d
        f = f0 * math.exp(growth * tau)
        return _TWO_PI * (f - f0) / growth, _TWO_PI * f, _TWO_PI * f * growth

    def at(self, t: float) -> ReferencePoint:
        tau = self._timing.local(t)
        if tau is None:
            return ReferencePoint(self.offset, 0.0, 0.0)
        w, dw, ddw = _window(tau, self.duration, self.fade)
        phi, dphi, ddphi = self._phase(tau)
        s, c, a = math.sin(phi), math.cos(phi), self.amplitude
        return ReferencePoint(
            self.offset + a * w * s,
            a * (dw * s + w * dphi * c),
            a * (ddw * s + 2.0 * dw * dphi * c + w * ddphi * c - w * dphi * dphi * s),
        )

    def _peak_rates(self) -> tuple[float, float]:
        f_max = max(self.f_start, self.f_end)
        rate = abs(self.f_end - self.f_start) / self.duration
        if self.sweep == 'logarithmic':
            rate = f_max * abs(math.log(self.f_end / self.f_start)) / self.duration
        return _TWO_PI * f_max, _TWO_PI * rate

    @property
    def span(self) -> tuple[float, float]:
        """``[min r, max r]`` bounds [rad]."""
        return self.offset - self.amplitude, self.offset + self.amplitude

    @property
    def peak_velocity(self) -> float:
        """A bound of ``max |ṙ|`` [rad/s]."""
        dphi, _ = self._peak_rates()
        return self.amplitude * (_window_peaks(self.fade)[0] + dphi)

    @property
    def peak_acceleration(self) -> float:
        """A bound of ``max |r̈|`` [rad/s²]."""
        dphi, ddphi = self._peak_rates()
        dw, ddw = _window_peaks(self.fade)
        return self.amplitude * (ddw + 2.0 * dw * dphi + ddphi + dphi * dphi)


@dataclass(frozen=True, slots=True)
class Multisine:
    """A sum of harmonics of ``period`` in ``[f_min, f_max]`` [Hz] with Schroeder's phases,
    peaking at ``amplitude`` [rad] (see the module doc)."""

    amplitude: float
    f_min: float
    f_max: float
    period: float
    duration: float
    start: float = 0.0
    offset: float = 0.0
    fade: float = 0.0
    travel: tuple[float, float] = (-math.inf, math.inf)
    harmonics: tuple[int, ...] = field(init=False, compare=False)
    phases: tuple[float, ...] = field(init=False, compare=False)
    component: float = field(init=False, compare=False)
    crest_factor: float = field(init=False, compare=False)
    _timing: _Timing = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ('amplitude', 'f_min', 'f_max', 'period', 'offset'):
            object.__setattr__(self, name, as_finite(f'multisine {name}', getattr(self, name)))
        object.__setattr__(
            self, '_timing', _Timing('multisine', self.start, self.duration, self.fade)
        )
        if self.amplitude <= 0.0 or self.period <= 0.0:
            raise ParameterError('multisine amplitude and period must be > 0')
        if not 0.0 < self.f_min <= self.f_max:
            raise ParameterError(
                f'multisine band must have 0 < f_min <= f_max, got [{self.f_min}, {self.f_max}]'
            )
        ks = tuple(
            range(math.ceil(self.f_min * self.period), math.floor(self.f_max * self.period) + 1)
        )
        if not ks or ks[0] <= 0:
            raise ParameterError(
                f'no harmonic of period {self.period:g} s lies in [{self.f_min:g}, '
                f'{self.f_max:g}] Hz: a longer period gives finer harmonics'
            )
        n = len(ks)
        phases = tuple(-math.pi * j * (j - 1) / n for j in range(1, n + 1))
        object.__setattr__(self, 'harmonics', ks)
        object.__setattr__(self, 'phases', phases)
        grid = np.arange(_PEAK_GRID) * (self.period / _PEAK_GRID)
        unit = np.zeros(_PEAK_GRID)
        for k, phase in zip(ks, phases, strict=True):
            unit += np.sin(_TWO_PI * k / self.period * grid + phase)
        peak = float(np.max(np.abs(unit)))
        rms = math.sqrt(n / 2.0)  # n unit sines: each has mean square 1/2
        object.__setattr__(self, 'component', self.amplitude / peak)
        object.__setattr__(self, 'crest_factor', peak / rms)
        travel = _travel('multisine', self.travel)
        object.__setattr__(self, 'travel', travel)
        _check_span(
            'multisine', self.offset - self.amplitude, self.offset + self.amplitude, travel
        )

    def _sum(self, tau: float, a: float) -> tuple[float, float, float]:
        """``(s, ṡ, s̈)`` of the sum with component amplitude ``a``."""
        s = ds = dds = 0.0
        for k, phase in zip(self.harmonics, self.phases, strict=True):
            w = _TWO_PI * k / self.period
            x = w * tau + phase
            sin_x, cos_x = math.sin(x), math.cos(x)
            s += sin_x
            ds += w * cos_x
            dds -= w * w * sin_x
        return a * s, a * ds, a * dds

    def at(self, t: float) -> ReferencePoint:
        tau = self._timing.local(t)
        if tau is None:
            return ReferencePoint(self.offset, 0.0, 0.0)
        w, dw, ddw = _window(tau, self.duration, self.fade)
        s, ds, dds = self._sum(tau, self.component)
        return ReferencePoint(
            self.offset + w * s, dw * s + w * ds, ddw * s + 2.0 * dw * ds + w * dds
        )

    @property
    def span(self) -> tuple[float, float]:
        """``[min r, max r]`` bounds [rad]."""
        return self.offset - self.amplitude, self.offset + self.amplitude

    @property
    def peak_velocity(self) -> float:
        """A bound of ``max |ṙ|`` [rad/s]."""
        rate = sum(_TWO_PI * k / self.period for k in self.harmonics) * self.component
        return _window_peaks(self.fade)[0] * self.amplitude + rate

    @property
    def peak_acceleration(self) -> float:
        """A bound of ``max |r̈|`` [rad/s²]."""
        ws = [_TWO_PI * k / self.period for k in self.harmonics]
        dw, ddw = _window_peaks(self.fade)
        c = self.component
        return ddw * self.amplitude + 2.0 * dw * c * sum(ws) + c * sum(w * w for w in ws)


@dataclass(frozen=True, slots=True)
class Aprbs:
    """Random levels in ``[low, high]`` [rad] held whole multiples of ``min_hold`` up to
    ``max_hold`` [s]; ``binary``: alternating ``low``/``high`` (see the module doc)."""

    low: float
    high: float
    min_hold: float
    duration: float
    max_hold: float = 0.0
    start: float = 0.0
    offset: float = 0.0
    fade: float = 0.0
    seed: int = 0
    binary: bool = False
    travel: tuple[float, float] = (-math.inf, math.inf)
    switches: tuple[tuple[float, float], ...] = field(init=False, compare=False)
    _times: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _timing: _Timing = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ('low', 'high', 'min_hold', 'max_hold', 'offset'):
            object.__setattr__(self, name, as_finite(f'aprbs {name}', getattr(self, name)))
        object.__setattr__(self, '_timing', _Timing('aprbs', self.start, self.duration, self.fade))
        if not self.low < self.high:
            raise ParameterError(f'aprbs needs low < high, got [{self.low}, {self.high}]')
        if self.min_hold <= 0.0:
            raise ParameterError(f'aprbs min_hold must be > 0 s, got {self.min_hold!r}')
        max_hold = self.max_hold or self.min_hold
        if max_hold < self.min_hold:
            raise ParameterError('aprbs max_hold must be >= min_hold (0: min_hold)')
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise ParameterError(f'aprbs seed must be an integer, got {self.seed!r}')
        travel = _travel('aprbs', self.travel)
        object.__setattr__(self, 'travel', travel)
        _check_span('aprbs', min(self.low, self.offset), max(self.high, self.offset), travel)
        rng = random.Random(self.seed)
        steps = max(1, math.floor(max_hold / self.min_hold + 1e-9))
        switches, t, n = [], 0.0, 0
        while t < self.duration:
            if self.binary:
                level = self.high if n % 2 == 0 else self.low
            else:
                level = rng.uniform(self.low, self.high)
            switches.append((t, level))
            t += self.min_hold * rng.randint(1, steps)
            n += 1
        object.__setattr__(self, 'switches', tuple(switches))
        object.__setattr__(self, '_times', tuple(t for t, _level in switches))

    def level(self, tau: float) -> float:
        """The level held at ``τ`` ∈ [0, duration]."""
        i = bisect.bisect_right(self._times, tau) - 1
        return self.switches[max(i, 0)][1]

    def at(self, t: float) -> ReferencePoint:
        tau = self._timing.local(t)
        if tau is None:
            return ReferencePoint(self.offset, 0.0, 0.0)
        w, dw, ddw = _window(tau, self.duration, self.fade)
        d = self.level(tau) - self.offset
        return ReferencePoint(self.offset + w * d, dw * d, ddw * d)

    @property
    def span(self) -> tuple[float, float]:
        """``[min r, max r]`` [rad]."""
        return min(self.low, self.offset), max(self.high, self.offset)

    @property
    def peak_velocity(self) -> float:
        """``max |ṙ|`` [rad/s] between the jumps (the fades'; the jumps are the planner's)."""
        return _window_peaks(self.fade)[0] * max(
            abs(self.low - self.offset), abs(self.high - self.offset)
        )

    @property
    def peak_acceleration(self) -> float:
        """``max |r̈|`` [rad/s²] between the jumps."""
        return _window_peaks(self.fade)[1] * max(
            abs(self.low - self.offset), abs(self.high - self.offset)
        )


#: The reference types a :class:`Sum` adds up.
SUM_TERMS = ('chirp', 'multisine', 'aprbs')


@dataclass(frozen=True, slots=True)
class Sum:
    """The sum of excitations (``terms``: mappings of the types in :data:`SUM_TERMS`),
    e.g. a slow chirp for large strokes plus a small fast multisine; its span, peak velocity
    and peak acceleration are the sums of the terms' (bounds), checked against ``travel``."""

    terms: tuple[Any, ...]
    travel: tuple[float, float] = (-math.inf, math.inf)

    def __post_init__(self) -> None:
        from ehs_planner.references import reference_from_mapping

        raw = self.terms
        if not isinstance(raw, (list, tuple)) or not raw:
            raise ParameterError(f'sum terms must be a non-empty list of excitations, got {raw!r}')
        terms = []
        for i, term in enumerate(raw):
            kind = term.get('type') if isinstance(term, dict) else None
            if kind not in SUM_TERMS:
                raise ParameterError(
                    f'sum term {i} must be a mapping of type {", ".join(SUM_TERMS)}, got {term!r}'
                )
            terms.append(reference_from_mapping(term))
        object.__setattr__(self, 'terms', tuple(terms))
        travel = _travel('sum', self.travel)
        object.__setattr__(self, 'travel', travel)
        _check_span('sum', *self.span, travel)

    def at(self, t: float) -> ReferencePoint:
        r = v = a = 0.0
        for term in self.terms:
            point = term.at(t)
            r += point.position
            v += point.velocity
            a += point.acceleration
        return ReferencePoint(r, v, a)

    @property
    def span(self) -> tuple[float, float]:
        """``[min r, max r]`` bounds [rad]."""
        return sum(t.span[0] for t in self.terms), sum(t.span[1] for t in self.terms)

    @property
    def peak_velocity(self) -> float:
        """A bound of ``max |ṙ|`` [rad/s]."""
        return sum(t.peak_velocity for t in self.terms)

    @property
    def peak_acceleration(self) -> float:
        """A bound of ``max |r̈|`` [rad/s²]."""
        return sum(t.peak_acceleration for t in self.terms)


def check_capability(reference: Any, params: PlannerParams) -> None:
    """Refuse an excitation whose peak velocity or acceleration exceeds the planner's bounds
    (``params``; the smaller of each pair, an excitation swings both ways); other
    references pass."""
    v_max = min(params.v_max, -params.v_min)
    a_max = min(params.a_max, -params.a_min)
    v = getattr(reference, 'peak_velocity', None)
    a = getattr(reference, 'peak_acceleration', None)
    if v is None or a is None:
        return
    scale = min(v_max / v if v > 0 else math.inf, a_max / a if a > 0 else math.inf)
    if scale < 1.0:
        kind = type(reference).__name__.lower()
        raise ParameterError(
            f'{kind}: peak velocity {v:.3g} rad/s and acceleration {a:.3g} rad/s² exceed the '
            f"planner's bounds ({v_max:g} rad/s, {a_max:g} rad/s²): scale its amplitude by "
            f'{scale:.3g} or less'
        )
