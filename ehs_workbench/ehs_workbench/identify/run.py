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

from ehs_runtime.model import ModelParams
from ehs_workbench.identify.data import Experiment, ExperimentError, read_experiment
from ehs_workbench.identify.fit import FitResult, Segments, fit_segments, make_segments
from ehs_workbench.identify.simulate import FIT_NAMES, Fixed, simulate_segments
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
DEFAULT_FREE = FIT_NAMES[:-1]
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
    wall_s: float = 0.0
    result: FitResult | None = None
    segments: Segments | None = None
    traces: dict[str, np.ndarray] = field(default_factory=dict)

    def model(self) -> ModelParams:
        """The identified model: the free, identifiable values over the nominal model."""
        keep = {
            name: self.values[name]
            for name in self.free
            if name != 'valve_null_offset' and self.intervals[name].identifiable
        }
        return self.nominal.with_overrides(keep)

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


def _noise(experiments: Sequence[Experiment]) -> dict[str, float]:
    """The channels' first weights: the encoder quantum's and the stated pressure noise."""
    steps = np.concatenate([np.abs(np.diff(e.theta)) for e in experiments])
    steps = steps[np.isfinite(steps) & (steps > 1e-12)]
    quantum = float(np.min(steps)) if steps.size else 1e-5
    variance = max(e.pressure_variance for e in experiments)
    p_sigma = math.sqrt(2.0 * variance) if variance > 0 else 2.0e4
    return {'theta': max(quantum / math.sqrt(12.0), 1e-7), 'p_load': p_sigma}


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
    fix = dict(fix or {})
    nominal = nominal.with_overrides({k: v for k, v in fix.items() if k != 'valve_null_offset'})
    start = {n: float(getattr(nominal, n)) for n in FIT_NAMES if n != 'valve_null_offset'}
    start['valve_null_offset'] = float(fix.get('valve_null_offset', 0.0))
    free_t = tuple(name for name in FIT_NAMES if name in free and name not in fix)
    experiments = [read_experiment(p) for p in paths]
    for exp in experiments:
        check_excitation(exp)
    fixed = _fixed(nominal)
    period = experiments[0].period
    substeps = max(1, math.ceil(period / MAX_STEP - 1e-9))
    seg = make_segments(experiments, segment, substeps)
    say(f'fitting {len(free_t)} parameters and {seg.count} segments of {segment:g} s')
    result = fit_segments(seg, fixed, start, free_t, _noise(experiments))
    found, corr = intervals(result)
    say(f'solved in {result.nfev} evaluations: {result.status}')
    stiff = period / substeps * _stiffness(result.values, fixed)
    if stiff > _MAX_STIFF:
        say(f'warning: at the estimate the model is too stiff for the fit step (h·λ {stiff:.2g})')
    models = {'identified': result.values, 'nominal': start}
    judged = _judge(seg, fixed, models, result.sigma, {'identified': result.states})
    validation: dict[str, Any] = {}
    if validate:
        val_exps = [read_experiment(p) for p in validate]
        val_seg = make_segments(val_exps, segment, substeps)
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
        wall_s=time.perf_counter() - began,
        result=result,
        segments=seg,
        traces={k: v['traces'] for k, v in judged.items()},
    )


def _strip(measured: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in measured.items() if k != 'traces'}
