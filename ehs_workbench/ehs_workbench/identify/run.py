# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Identify a rig's model from its bags: read, check, fit, judge (docs/identification.md).

:func:`identify` is what ``ehs_identify`` runs: it reads the experiments
(:mod:`~ehs_workbench.identify.data`), fits the free parameters with every segment's state
(:mod:`~ehs_workbench.identify.fit`), gives their intervals and identifiability
(:mod:`~ehs_workbench.identify.uncertainty`), and measures the fit: the normalised RMS error
(NRMSE, ``RMS(simulated − measured)/RMS(measured − its mean)``) of the position and of both
chamber pressures for the identified and for the nominal model, each with its best segment
states, on the identification bags and on the validation bags (velocity only against
``sim/truth`` where a bag has it).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ehs_plant.simulator import ValveTruth
from ehs_runtime.model import ModelParams
from ehs_workbench.identify.data import Experiment, ExperimentError, read_experiment
from ehs_workbench.identify.fit import FitResult, Segments, fit_segments, make_segments
from ehs_workbench.identify.simulate import (
    FIT_NAMES,
    Fixed,
    bandwidth_of,
    fit_name,
    lag_of,
    simulate_segments,
)
from ehs_workbench.identify.uncertainty import Interval, intervals

__all__ = [
    'DEFAULT_FREE',
    'Identification',
    'check_excitation',
    'identify',
    'nrmse',
]

#: What is fitted unless told otherwise; Dm, Ps and Vt come from the datasheet (only βe/Vt is
#: identifiable: an error in Vt passes into βe).
DEFAULT_FREE = ('J', 'B', 'Af', 'beta_e', 'kt', 'Ct', 'valve_null_offset', 'valve_lag')
#: Where a free spool lag starts [s] (≈ 800 Hz), and the damping it assumes unless fixed
#: (the simulated valve's default).
LAG_START = 2.0e-4
DAMPING = ValveTruth().damping
#: The model fields among FIT_NAMES (the rest describe the valve).
MODEL_FIELDS = ('J', 'B', 'Af', 'beta_e', 'kt', 'Ct', 'Vt')
_LAG = 'valve_lag'
#: Segment length [s] and the fit's RK4 step bound [s].
DEFAULT_SEGMENT = 0.5
MAX_STEP = 2.0e-4
#: Least movement an experiment must have: valve input spread [V], encoder travel [rad].
_MIN_INPUT_STD = 1.0e-3
_MIN_TRAVEL = 1.0e-3


@dataclass
class Identification:
    """The outcome of :func:`identify` (what the report and MODEL.yaml are written from)."""

    nominal: ModelParams
    values: dict[str, float]
    free: tuple[str, ...]
    intervals: dict[str, Interval]
    correlation: np.ndarray
    fit: dict[str, Any]
    validation: dict[str, Any]
    bags: list[str]
    #: Per bag, the valve driver's board.yaml ('' = installed; None: the simulated plant).
    board_configs: list[str | None] = field(default_factory=list)
    wall_s: float = 0.0
    result: FitResult | None = None
    segments: Segments | None = None
    traces: dict[str, np.ndarray] = field(default_factory=dict)

    def model(self) -> ModelParams:
        """The identified model: the free, identifiable values over the nominal model."""
        keep = {
            name: self.values[name]
            for name in self.free
            if name in MODEL_FIELDS and self.intervals[name].identifiable
        }
        return self.nominal.with_overrides(keep)

    def valve(self) -> dict[str, float]:
        """The identified valve: ``null_offset`` [V], ``bandwidth`` [Hz], ``damping`` (each
        only where fitted and identifiable)."""
        out = {}
        for name, iv in self.intervals.items():
            if not iv.identifiable:
                continue
            if name == 'valve_null_offset':
                out['null_offset'] = iv.value
            elif name == _LAG:
                out['bandwidth'] = bandwidth_of(iv.value)
                out['damping'] = self.values['valve_damping']
        return out

    @property
    def null_offset(self) -> float | None:
        """The identified valve null offset [V] (None: not fitted or not identifiable)."""
        iv = self.intervals.get('valve_null_offset')
        return iv.value if iv is not None and iv.identifiable else None


#: Largest ``h·λ`` of the fit's RK4 step at the estimate for which its simulation (and so
#: its Jacobian) is trusted (RK4 is stable to 2.79 on the real axis; Table 1 gives 1.2 at
#: 0.2 ms, the fastest pole being the friction slope at rest, met only at reversals).
_MAX_STIFF = 2.0


def _stiffness(values: Mapping[str, float], fixed: Fixed) -> float:
    """The fastest pole of eq 4 at ``values`` [1/s]: the friction's slope at rest over the
    inertia, plus the hydraulic natural frequency."""
    j = values['J']
    mech = (values['B'] + values['Af'] * fixed.friction_gain) / j
    hyd = math.sqrt(4.0 * values['beta_e'] * fixed.Dm**2 / (j * values['Vt']))
    return mech + hyd


def check_excitation(exp: Experiment) -> None:
    """Refuse a bag whose valve input or position never moves (nothing to identify from)."""
    u = exp.u_after[np.isfinite(exp.u_after)]
    th = exp.theta[np.isfinite(exp.theta)]
    spread = float(np.std(u)) if u.size else 0.0
    travel = float(np.ptp(th)) if th.size else 0.0
    if u.size < 2 or spread < _MIN_INPUT_STD or travel < _MIN_TRAVEL:
        raise ExperimentError(
            f'{exp.path}: no excitation (the valve input varies by {spread:.2g} V, the '
            f'position by {travel:.2g} rad): record the '
            '`identify` scenario (docs/identification.md)'
        )


def nrmse(simulated: np.ndarray, measured: np.ndarray) -> float | None:
    """``RMS(sim − meas)/RMS(meas − mean(meas))`` over the finite samples (None: none)."""
    ok = np.isfinite(simulated) & np.isfinite(measured)
    if ok.sum() < 2:
        return None
    spread = float(np.std(measured[ok]))
    if spread == 0.0:
        return None
    return float(np.sqrt(np.mean((simulated[ok] - measured[ok]) ** 2)) / spread)


def _fixed(nominal: ModelParams) -> Fixed:
    return Fixed(nominal.Dm, nominal.Ps, nominal.friction_gain, nominal.sqrt_floor)


#: The first pass's channel weights where the bags do not state them: the encoder's noise
#: floor [rad] and a chamber's pressure noise [Pa] (the second pass replaces both by the
#: first pass's residual scales, so they only set where the solver starts).
_MIN_THETA_SIGMA = 1.0e-7
_DEFAULT_PRESSURE_SIGMA = 2.0e4


def _noise(experiments: Sequence[Experiment]) -> dict[str, float]:
    """The channels' first weights: the encoder quantum's (its smallest step, uniform error
    q/√12) and the stated pressure noise (of P1 − P2: √2 a chamber's)."""
    steps = np.concatenate([np.abs(np.diff(e.theta)) for e in experiments])
    steps = steps[np.isfinite(steps) & (steps > 0.0)]
    theta = float(np.min(steps)) / math.sqrt(12.0) if steps.size else _MIN_THETA_SIGMA
    variance = max(e.pressure_variance for e in experiments)
    chamber = math.sqrt(variance) if variance > 0 else _DEFAULT_PRESSURE_SIGMA
    return {'theta': max(theta, _MIN_THETA_SIGMA), 'p_load': math.sqrt(2.0) * chamber}


def _measure(
    seg: Segments, fixed: Fixed, values: Mapping[str, float], states: np.ndarray
) -> dict[str, Any]:
    """NRMSE of each channel for a parameter set with its segment states."""
    row = np.array([values[name] for name in FIT_NAMES])
    th, w, pl = simulate_segments(row[None, :], states[None], seg.inputs, seg.period, fixed)
    p_a, p_b = 0.5 * (fixed.Ps + pl[0]), 0.5 * (fixed.Ps - pl[0])
    return {
        'position': nrmse(th[0], seg.theta),
        'pressure_a': nrmse(p_a, seg.p_a),
        'pressure_b': nrmse(p_b, seg.p_b),
        'velocity': nrmse(w[0], seg.velocity),
        'traces': (th[0], w[0], p_a, p_b),
    }


def _states_only(
    seg: Segments, fixed: Fixed, values: dict[str, float], sigma: dict[str, float]
) -> FitResult:
    """The segments' best states for fixed parameters (to judge a model on data)."""
    return fit_segments(seg, fixed, values, (), sigma, max_nfev=20)


def _judge(
    seg: Segments,
    fixed: Fixed,
    models: Mapping[str, dict[str, float]],
    sigma: dict[str, float],
    states: dict[str, np.ndarray] | None = None,
) -> dict[str, dict[str, Any]]:
    out = {}
    for label, values in models.items():
        found = states.get(label) if states else None
        if found is None:
            found = _states_only(seg, fixed, values, sigma).states
        out[label] = _measure(seg, fixed, values, found)
    return out


def _starting_point(
    nominal: ModelParams, fix: Mapping[str, float], free: Sequence[str]
) -> tuple[ModelParams, dict[str, float], tuple[str, ...]]:
    """The nominal model with ``fix``'s model values, every quantity's start value, and the
    free ones (the spool's lag as users give it, a bandwidth [Hz]; 0: no spool dynamics)."""
    fixed = {fit_name(k): v for k, v in fix.items()}
    if _LAG in fixed:
        fixed[_LAG] = lag_of(fixed[_LAG])
    wanted = tuple(fit_name(n) for n in free)
    datasheet = (*MODEL_FIELDS, 'Dm', 'Ps', 'friction_gain')
    nominal = nominal.with_overrides({k: v for k, v in fixed.items() if k in datasheet})
    free_t = tuple(name for name in FIT_NAMES if name in wanted and name not in fixed)
    start = {n: float(getattr(nominal, n)) for n in MODEL_FIELDS}
    start['valve_null_offset'] = float(fixed.get('valve_null_offset', 0.0))
    start['valve_damping'] = float(fixed.get('valve_damping', DAMPING))
    start[_LAG] = float(fixed.get(_LAG, LAG_START if _LAG in free_t else 0.0))
    return nominal, start, free_t


def identify(
    paths: Sequence[str | Path],
    nominal: ModelParams,
    *,
    fix: Mapping[str, float] | None = None,
    free: Sequence[str] = DEFAULT_FREE,
    validate: Sequence[str | Path] = (),
    segment: float = DEFAULT_SEGMENT,
    log: Callable[[str], None] | None = None,
) -> Identification:
    """Identify the free parameters from the bags ``paths`` (see the module docstring)."""
    import time

    say = log or (lambda _msg: None)
    began = time.perf_counter()
    nominal, start, free_t = _starting_point(nominal, fix or {}, free)
    experiments = [read_experiment(p) for p in paths]
    for exp in experiments:
        check_excitation(exp)
    fixed = _fixed(nominal)
    period = experiments[0].period
    substeps = max(1, math.ceil(period / MAX_STEP - 1e-9))
    seg = make_segments(experiments, segment, substeps)
    say(f'fitting {len(free_t)} parameters and {seg.count} segments of {segment:g} s')
    result, found, corr = _fit_with_lag(seg, fixed, start, free_t, _noise(experiments), say)
    say(f'solved in {result.nfev} evaluations: {result.status}')
    stiff = period / substeps * _stiffness(result.values, fixed)
    if stiff > _MAX_STIFF:
        say(f'warning: at the estimate the model is too stiff for the fit step (h·λ {stiff:.2g})')
    models = {'identified': result.values, 'nominal': {**start, _LAG: 0.0}}
    judged = _judge(seg, fixed, models, result.sigma, {'identified': result.states})
    validation: dict[str, Any] = {}
    if validate:
        val_seg = make_segments([read_experiment(p) for p in validate], segment, substeps)
        validation = {
            'bags': [str(p) for p in validate],
            **{k: _strip(v) for k, v in _judge(val_seg, fixed, models, result.sigma).items()},
        }
    fit_doc = {
        'segments': seg.count,
        'segment_s': segment,
        'substeps': substeps,
        'evaluations': result.nfev,
        'status': result.status,
        'residual_rms': result.sigma,
        'step_stiffness': stiff,
        'trustworthy': stiff <= _MAX_STIFF,
        **{k: _strip(v) for k, v in judged.items()},
    }
    return Identification(
        nominal=nominal,
        values=result.values,
        free=free_t,
        intervals=found,
        correlation=corr,
        fit=fit_doc,
        validation=validation,
        bags=[str(p) for p in paths],
        board_configs=[e.board_config for e in experiments],
        wall_s=time.perf_counter() - began,
        result=result,
        segments=seg,
        traces={k: v['traces'] for k, v in judged.items()},
    )


def _fit_with_lag(
    seg: Segments,
    fixed: Fixed,
    start: dict[str, float],
    free: tuple[str, ...],
    noise: dict[str, float],
    say: Callable[[str], None],
) -> tuple[FitResult, dict[str, Interval], np.ndarray]:
    """Fit without the spool's lag, then, when it is free, again with it from there: the lag
    model is kept only where the data determines the lag. (Near no lag its effect vanishes
    faster than the lag, so a lag fitted to a valve the data cannot resolve wanders and drags
    βe and J with it: measured, +1.2 % and −0.5 % on a plant without one.)"""
    first = fit_segments(seg, fixed, {**start, _LAG: 0.0}, tuple(n for n in free if n != _LAG),
                         noise)  # fmt: skip
    found, corr = intervals(first)
    if _LAG not in free:
        return first, found, corr
    say('fitting again with the spool lag free')
    second = fit_segments(
        seg, fixed, {**first.values, _LAG: start[_LAG]}, free, first.sigma, max_nfev=30,
        states=first.states, passes=1,
    )  # fmt: skip
    found2, corr2 = intervals(second)
    if found2[_LAG].identifiable:
        return second, found2, corr2
    # reported with the lag, flagged; the values are the first fit's
    lost = [n for n in free if n not in first.free]
    first.free = free
    for name in lost:
        k = free.index(name)
        corr = np.insert(np.insert(corr, k, np.nan, axis=0), k, np.nan, axis=1)
        corr[k, k] = 1.0
    return first, {**found, **{n: found2[n] for n in lost}}, corr


def _strip(measured: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in measured.items() if k != 'traces'}
