# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Segmented output-error fit of the actuator model to recorded runs (docs/identification.md §3).

The record is cut into segments of ``segment`` seconds. Each segment is simulated from its own
initial state ``(θ0, θ0', P_L0)`` (free, like multiple shooting without the continuity
constraints) under the recorded applied input, so the integrating position cannot drift over
the whole run and a closed-loop record is fitted as consistently as an open-loop one: the
input is data, the controller plays no part. The residuals are the differences between the
simulated and the measured encoder and chamber pressures, each channel divided by its noise
level; samples the bag lost are left out.

The global parameters are fitted in logarithms of their ratio to the nominal model (the null
offset in volts), so every step is a relative one. scipy's ``least_squares`` (trust-region
reflective, LSMR on the sparse Jacobian: a row depends on the globals and on its own segment's
three states only) solves it; the Jacobian comes from forward differences computed as extra
lanes of one vectorised simulation (:mod:`ehs_workbench.identify.simulate`), every segment
perturbed at once for each local state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import sparse
from scipy.optimize import least_squares

from ehs_workbench.identify.data import Experiment, ExperimentError, substep_inputs
from ehs_workbench.identify.simulate import FIT_NAMES, Fixed, simulate_segments

__all__ = ['FitResult', 'Segments', 'fit_segments', 'make_segments']

#: Forward-difference steps: of the log-ratio of a positive parameter, and of the local
#: states (θ0 [rad], θ0' [rad/s], P_L0 [Pa]).
_STEP_LOG = 1.0e-6
#: The parameters solved on a linear scale: ``name: (unit, low, high, step)`` (the solved
#: variable is value/unit, bounded to [low, high], differenced by step): the null offset [V],
#: the spool's lag [ms] (0 = none: a bound, not a log) and its damping.
LINEAR = {
    'valve_null_offset': (1.0, -5.0, 5.0, 1.0e-6),
    'valve_lag': (1.0e-3, 0.0, 10.0, 1.0e-4),
    'valve_damping': (1.0, 0.05, 0.99, 1.0e-5),
}
_STEP_STATE = np.array([1.0e-7, 1.0e-5, 1.0])
#: Local states are solved in these units (so their steps and the globals' are alike).
_STATE_UNIT = np.array([1.0e-3, 1.0e-1, 1.0e5])
#: Bound of a log-ratio (a factor e³ ≈ 20 either way).
_LOG_BOUND = 3.0
#: Residual channels: the encoder and the load pressure ``P1 − P2`` (the model has
#: ``P1 + P2 = Ps``: their sum holds no information on it).
_CHANNELS = 2


@dataclass
class Segments:
    """The experiments cut into whole segments of ``length`` periods."""

    period: float
    length: int
    inputs: np.ndarray  # (L, substeps, S)
    theta: np.ndarray  # (S, L + 1)
    p_a: np.ndarray
    p_b: np.ndarray
    velocity: np.ndarray
    x0: np.ndarray  # (S, 3) initial guesses
    source: list[int] = field(default_factory=list)  # the experiment of each segment

    @property
    def count(self) -> int:
        return int(self.theta.shape[0])


def _initial_state(exp: Experiment, k: int, p_load: np.ndarray) -> tuple[float, float, float]:
    """``(θ, θ', P_L)`` near sample ``k`` from the measurements (a line through ±10 samples
    of the encoder, a mean of the load pressure)."""
    lo, hi = max(0, k - 10), min(exp.samples, k + 11)
    t = exp.t[lo:hi] - exp.t[k]
    th = exp.theta[lo:hi]
    ok = np.isfinite(th)
    slope, icpt = np.polyfit(t[ok], th[ok], 1) if ok.sum() >= 2 else (0.0, exp.theta[k])
    pl = p_load[max(0, k - 2) : k + 3]
    return float(icpt), float(slope), float(np.nanmean(pl)) if np.isfinite(pl).any() else 0.0


def make_segments(experiments: list[Experiment], segment: float, substeps: int) -> Segments:
    """Cut every experiment into whole segments whose input is known throughout."""
    period = experiments[0].period
    length = max(2, round(segment / period))
    blocks: dict[str, list[np.ndarray]] = {'u': [], 'th': [], 'pa': [], 'pb': [], 'v': []}
    x0, source = [], []
    for i, exp in enumerate(experiments):
        if not math.isclose(exp.period, period, rel_tol=1e-9):
            raise ExperimentError(
                f'{exp.path}: period {exp.period:g} s, the first bag has {period:g} s'
            )
        inputs = substep_inputs(exp, substeps)
        p_load = exp.p_a - exp.p_b
        for start in range(0, exp.samples - length, length):
            u = inputs[start : start + length]
            if not np.isfinite(u).all():
                continue
            span = slice(start, start + length + 1)
            if np.isfinite(exp.theta[span]).sum() < length // 2:
                continue
            blocks['u'].append(u)
            blocks['th'].append(exp.theta[span])
            blocks['pa'].append(exp.p_a[span])
            blocks['pb'].append(exp.p_b[span])
            blocks['v'].append(exp.velocity[span])
            x0.append(_initial_state(exp, start, p_load))
            source.append(i)
    if len(x0) < 4:
        raise ExperimentError(
            f'{len(x0)} whole segment(s) of {segment:g} s with a known valve input: a cut bag? '
            'the identification needs at least 4 (docs/identification.md)'
        )
    return Segments(
        period=period,
        length=length,
        inputs=np.stack(blocks['u'], axis=-1),
        theta=np.stack(blocks['th']),
        p_a=np.stack(blocks['pa']),
        p_b=np.stack(blocks['pb']),
        velocity=np.stack(blocks['v']),
        x0=np.array(x0),
        source=source,
    )


@dataclass
class FitResult:
    """The solved fit: every parameter set, the residual scales and the final Jacobian."""

    values: dict[str, float]  # every FIT_NAMES value (free and fixed)
    free: tuple[str, ...]
    z: np.ndarray  # the free parameters as solved (log-ratios, the null in V)
    states: np.ndarray  # (S, 3) the segments' initial states
    sigma: dict[str, float]  # residual scale per channel: theta [rad], pressure [Pa]
    jacobian: sparse.csr_matrix  # at the solution, of the weighted residuals
    residuals: np.ndarray  # weighted
    segment_rows: np.ndarray  # the segment of each residual row
    nfev: int
    status: str


class _Problem:
    """Residuals and Jacobian of the weighted output error, as ``least_squares`` wants them."""

    def __init__(
        self,
        seg: Segments,
        fixed: Fixed,
        base: dict[str, float],
        free: tuple[str, ...],
        sigma: dict[str, float],
    ) -> None:
        self.seg, self.fixed, self.base, self.free, self.sigma = seg, fixed, base, free, sigma
        self.n_free = len(free)
        s, n = seg.count, seg.length + 1
        p_load = seg.p_a - seg.p_b
        self.masks = [np.isfinite(a) for a in (seg.theta, p_load)]
        self.meas = [np.nan_to_num(a) for a in (seg.theta, p_load)]
        rows = np.arange(_CHANNELS * s * n).reshape(s, _CHANNELS * n)
        self.segment_rows = np.repeat(np.arange(s), _CHANNELS * n)
        glob_r, glob_c = np.meshgrid(rows.ravel(), np.arange(self.n_free), indexing='ij')
        loc_r = np.repeat(rows, 3, axis=0).reshape(s, 3, _CHANNELS * n)
        loc_c = self.n_free + 3 * np.arange(s)[:, None, None] + np.arange(3)[None, :, None]
        loc_c = np.broadcast_to(loc_c, loc_r.shape)
        self.j_rows = np.concatenate([glob_r.ravel(), loc_r.ravel()])
        self.j_cols = np.concatenate([glob_c.ravel(), loc_c.ravel()])
        self.shape = (_CHANNELS * s * n, self.n_free + 3 * s)
        self._cache: tuple[bytes, np.ndarray, np.ndarray] | None = None

    def params(self, z: np.ndarray) -> np.ndarray:
        """The FIT_NAMES row of the free parameters ``z``."""
        row = np.array([self.base[name] for name in FIT_NAMES])
        for i, name in enumerate(self.free):
            j = FIT_NAMES.index(name)
            row[j] = z[i] * LINEAR[name][0] if name in LINEAR else self.base[name] * math.exp(z[i])
        return row

    def initial_z(self) -> np.ndarray:
        """The solved variables at the start values (log-ratios 0)."""
        return np.array(
            [self.base[n] / LINEAR[n][0] if n in LINEAR else 0.0 for n in self.free], dtype=float
        )

    def _weighted(self, th: np.ndarray, pl: np.ndarray) -> np.ndarray:
        """``(V, rows)`` weighted residuals of simulated ``θ``, ``P_L`` of shape (V, S, n)."""
        sim = (th, pl)
        scales = (self.sigma['theta'], self.sigma['p_load'])
        parts = [
            np.where(mask, (x - meas) / scale, 0.0)
            for x, meas, mask, scale in zip(sim, self.meas, self.masks, scales, strict=True)
        ]
        return np.stack(parts, axis=2).reshape(th.shape[0], -1)

    def _evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = x.tobytes()
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1], self._cache[2]
        nf, s = self.n_free, self.seg.count
        z, states = x[:nf], x[nf:].reshape(s, 3) * _STATE_UNIT
        variants = 1 + nf + 3
        params = np.repeat(self.params(z)[None, :], variants, axis=0)
        steps = np.empty(nf)
        for i, name in enumerate(self.free):
            zi = z.copy()
            steps[i] = LINEAR[name][3] if name in LINEAR else _STEP_LOG
            zi[i] += steps[i]
            params[1 + i] = self.params(zi)
        x0 = np.repeat(states[None], variants, axis=0)
        for j in range(3):
            x0[1 + nf + j, :, j] += _STEP_STATE[j]
        th, _w, pl = simulate_segments(params, x0, self.seg.inputs, self.seg.period, self.fixed)
        r = self._weighted(th, pl)
        base = r[0]
        d_glob = (r[1 : 1 + nf] - base) / steps[:, None]  # (nf, rows)
        d_loc = (r[1 + nf :] - base) * (_STATE_UNIT / _STEP_STATE)[:, None]  # (3, rows)
        rows_per_seg = base.size // s
        loc = d_loc.reshape(3, s, rows_per_seg).transpose(1, 0, 2)  # (S, 3, rows/seg)
        data = np.concatenate([d_glob.T.ravel(), loc.ravel()])
        self._cache = (key, base, data)
        return base, data

    def residuals(self, x: np.ndarray) -> np.ndarray:
        return self._evaluate(x)[0]

    def jacobian(self, x: np.ndarray) -> sparse.csr_matrix:
        data = self._evaluate(x)[1]
        return sparse.csr_matrix((data, (self.j_rows, self.j_cols)), shape=self.shape)

    def x0(self, z0: np.ndarray, states: np.ndarray) -> np.ndarray:
        return np.concatenate([z0, (states / _STATE_UNIT).ravel()])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo = [LINEAR[n][1] if n in LINEAR else -_LOG_BOUND for n in self.free]
        hi = [LINEAR[n][2] if n in LINEAR else _LOG_BOUND for n in self.free]
        inf = np.full(3 * self.seg.count, np.inf)
        return np.concatenate([lo, -inf]), np.concatenate([hi, inf])


def _solve(problem: _Problem, x0: np.ndarray, max_nfev: int) -> tuple[np.ndarray, int, str]:
    sol = least_squares(
        problem.residuals,
        x0,
        jac=problem.jacobian,
        bounds=problem.bounds(),
        method='trf',
        tr_solver='lsmr',
        tr_options={'atol': 1e-12, 'btol': 1e-12},
        max_nfev=max_nfev,
        ftol=1e-12,
        xtol=1e-12,
        gtol=1e-10,
    )
    return sol.x, int(sol.nfev), str(sol.message)


def _channel_sigma(problem: _Problem, r: np.ndarray) -> dict[str, float]:
    """The RMS residual per channel, in that channel's units."""
    s, n = problem.seg.count, problem.seg.length + 1
    parts = r.reshape(s, _CHANNELS, n)
    out = {}
    for i, name in enumerate(('theta', 'p_load')):
        values = parts[:, i][problem.masks[i]] * problem.sigma[name]
        out[name] = float(np.sqrt(np.mean(values**2)))
    return out


def fit_segments(
    seg: Segments,
    fixed: Fixed,
    start: dict[str, float],
    free: tuple[str, ...],
    sigma: dict[str, float],
    max_nfev: int = 60,
    states: np.ndarray | None = None,
    passes: int = 2,
) -> FitResult:
    """Fit the ``free`` parameters (the rest held at ``start``) and every segment's state
    (from ``states``, default the measurements' guesses).

    Two passes: the first weighs the channels by ``sigma`` (the sensors' stated noise), the
    second by the first pass's residual scales, so neither channel's weight is a guess.
    """
    problem = _Problem(seg, fixed, start, free, sigma)
    x = problem.x0(problem.initial_z(), seg.x0 if states is None else states)
    for _pass in range(passes):
        x, nfev, status = _solve(problem, x, max_nfev)
        r = problem.residuals(x)
        sigma = _channel_sigma(problem, r)
        problem = _Problem(seg, fixed, start, free, sigma)
    r = problem.residuals(x)
    z = x[: len(free)]
    row = problem.params(z)
    return FitResult(
        values=dict(zip(FIT_NAMES, map(float, row), strict=True)),
        free=free,
        z=z,
        states=x[len(free) :].reshape(seg.count, 3) * _STATE_UNIT,
        sigma=sigma,
        jacobian=problem.jacobian(x),
        residuals=r,
        segment_rows=problem.segment_rows,
        nfev=nfev,
        status=status,
    )
