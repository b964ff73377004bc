# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The actuator model of eqs 1-4 simulated over many segments and parameter sets at once.

The identification's output error needs the model's response to the *recorded* input over
every segment, for the current parameters and for each finite-difference perturbation of
them. Those runs are independent, so they are lanes of one numpy computation: arrays of shape
``(variants, segments)``, stepped together through the same fixed-step RK4 as the simulated
plant (:func:`ehs_plant.simulator.rk4_step`), the input held over each sub-step.

The states are ``(θ, θ', P_L)`` [rad, rad/s, Pa] (eq 4 with ``x3 = Dm·P_L/J``), and the
spool ``s`` where the valve has a lag:

- ``θ'' = (Dm·P_L − B·θ' − Af·tanh(friction_gain·θ'))/J`` (eqs 1, 4),
- ``P_L' = (4βe/Vt)·(kt·sqrt(Ps − sgn(v)·P_L)·v − Dm·θ' − Ct·P_L)`` with the spool input
  ``v = s − valve_null_offset`` (eqs 2-3; the root's argument floored at ``sqrt_floor``);
- the spool ``s̈ = ω²(u − s) − 2ζω·ṡ`` (``ω = 1/valve_lag``, the plant's
  :class:`~ehs_plant.simulator.ValveTruth` with ``bandwidth = ω/2π``), solved exactly over each
  sub-step under its held input (so a lag of 0, ``s = u``, is the limit of the same formula),
  its values at the RK4 stages feeding eq 4. Each segment's spool starts at rest at its first
  input.

Why numpy and not the plant's scalar loop: the fit runs ~10⁵ segment-periods per evaluation;
lanes amortise the interpreter over all of them (docs/performance.md, *Identification*).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

__all__ = [
    'FIT_NAMES',
    'Fixed',
    'bandwidth_of',
    'fit_name',
    'lag_of',
    'public_name',
    'simulate_segments',
]

#: The model quantities a fit can free, in the order of a parameter array's columns (``Vt``
#: only to show that it is not identifiable beside βe: only βe/Vt is). ``valve_lag`` is the
#: spool's time scale ``1/ω`` [s] (0: no spool dynamics), ``valve_damping`` its ``ζ`` (< 1).
FIT_NAMES = (
    'J', 'B', 'Af', 'beta_e', 'kt', 'Ct', 'valve_null_offset', 'Vt', 'valve_lag', 'valve_damping',
)  # fmt: skip


#: The quantities users give and reports show under another name: the spool's lag ``1/ω``
#: [s] as its bandwidth ``ω/2π`` [Hz] (what a valve's datasheet states).
_PUBLIC = {'valve_lag': 'valve_bandwidth'}


def public_name(name: str) -> str:
    """The name users and reports know a FIT_NAMES quantity by."""
    return _PUBLIC.get(name, name)


def fit_name(name: str) -> str:
    """The FIT_NAMES quantity a user's name stands for (the inverse of public_name)."""
    return next((k for k, v in _PUBLIC.items() if v == name), name)


def bandwidth_of(lag: float) -> float:
    """The spool's bandwidth [Hz] of a lag [s]; inf for none (0, or an interval below 0)."""
    return 1.0 / (2.0 * math.pi * lag) if lag > 0.0 else math.inf


def lag_of(bandwidth: float) -> float:
    """The spool's lag [s] of a bandwidth [Hz]; 0 (no spool dynamics) for 0."""
    return 1.0 / (2.0 * math.pi * bandwidth) if bandwidth > 0.0 else 0.0


@dataclass(frozen=True)
class Fixed:
    """The model quantities taken from the datasheet (``Vt`` is a parameter column)."""

    Dm: float
    Ps: float
    friction_gain: float
    sqrt_floor: float


def _derivative(
    w: np.ndarray,
    pl: np.ndarray,
    spool: np.ndarray,
    c: Mapping[str, np.ndarray],
    fixed: Fixed,
) -> tuple[np.ndarray, np.ndarray]:
    """``(θ'', P_L')`` of the module docstring on lanes, ``spool`` = ``v``."""
    sgn = np.where(spool >= 0.0, 1.0, -1.0)
    arg = np.maximum(fixed.Ps - sgn * pl, fixed.sqrt_floor)
    dw = (fixed.Dm * pl - c['B'] * w - c['Af'] * np.tanh(fixed.friction_gain * w)) * c['inv_J']
    dpl = c['k'] * (c['kt'] * np.sqrt(arg) * spool - fixed.Dm * w - c['Ct'] * pl)
    return dw, dpl


def _spool_map(lag: np.ndarray, zeta: np.ndarray, tau: float) -> tuple[np.ndarray, ...]:
    """``(a11, a12, a21, a22)``: the spool's deviation from a held input and its rate after
    ``tau`` [s], linear in their values before (underdamped ``ζ < 1``; all 0 for lag 0)."""
    with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
        w = 1.0 / lag
        wd = w * np.sqrt(1.0 - zeta**2)
        decay = np.exp(-zeta * w * tau)
        c, s = np.cos(wd * tau), np.sin(wd * tau)
        maps = (
            decay * (c + zeta * w / wd * s),
            decay * s / wd,
            -decay * w * w / wd * s,
            decay * (c - zeta * w / wd * s),
        )
    return tuple(np.where(lag > 0.0, np.nan_to_num(m), 0.0) for m in maps)


def simulate_segments(
    params: np.ndarray,
    x0: np.ndarray,
    inputs: np.ndarray,
    period: float,
    fixed: Fixed,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Simulate every segment under every parameter set.

    Parameters
    ----------
    params : ``(V, len(FIT_NAMES))`` parameter sets, or ``(V, S, len(FIT_NAMES))`` per lane.
    x0 : ``(V, S, 3)`` initial ``(θ, θ', P_L)`` of each lane.
    inputs : ``(L, n, S)`` the applied input [V] on ``n`` sub-steps of each of the ``L``
        periods of each segment.
    period : T [s].

    Returns
    -------
    theta, omega, p_load : ``(V, S, L + 1)`` the states at the sample instants (index 0 is
        ``x0``).
    """
    n_periods, substeps, _ = inputs.shape
    p = params if params.ndim == 3 else params[:, None, :]
    col = {name: p[..., i] for i, name in enumerate(FIT_NAMES)}
    c = {
        'inv_J': 1.0 / col['J'],
        'B': col['B'],
        'Af': col['Af'],
        'kt': col['kt'],
        'Ct': col['Ct'],
        'k': 4.0 * col['beta_e'] / col['Vt'],
    }
    null = col['valve_null_offset']
    lagged = bool(np.any(col['valve_lag'] > 0.0))
    if lagged:
        half = _spool_map(col['valve_lag'], col['valve_damping'], 0.5 * period / inputs.shape[1])
        full = _spool_map(col['valve_lag'], col['valve_damping'], period / inputs.shape[1])
        spool = np.broadcast_to(inputs[0, 0][None, :], x0.shape[:2]).copy()
        rate = np.zeros_like(spool)
    th, w, pl = (np.array(x0[..., i], dtype=float) for i in range(3))
    shape = th.shape
    out = [np.empty((*shape, n_periods + 1)) for _ in range(3)]
    for arr, value in zip(out, (th, w, pl), strict=True):
        arr[..., 0] = value
    h = period / substeps
    h2, h6 = 0.5 * h, h / 6.0
    for k in range(n_periods):
        for j in range(substeps):
            u = inputs[k, j][None, :]
            if lagged:
                e0 = spool - u
                v0 = spool - null
                vh = u + half[0] * e0 + half[1] * rate - null
                spool = u + full[0] * e0 + full[1] * rate
                rate = full[2] * e0 + full[3] * rate
                v1 = spool - null
            else:
                v0 = vh = v1 = u - null
            a_w, a_p = _derivative(w, pl, v0, c, fixed)
            b_w, b_p = _derivative(w + h2 * a_w, pl + h2 * a_p, vh, c, fixed)
            c_w, c_p = _derivative(w + h2 * b_w, pl + h2 * b_p, vh, c, fixed)
            d_w, d_p = _derivative(w + h * c_w, pl + h * c_p, v1, c, fixed)
            th = th + h6 * (w + 2.0 * (w + h2 * a_w) + 2.0 * (w + h2 * b_w) + (w + h * c_w))
            w = w + h6 * (a_w + 2.0 * b_w + 2.0 * c_w + d_w)
            pl = pl + h6 * (a_p + 2.0 * b_p + 2.0 * c_p + d_p)
        out[0][..., k + 1] = th
        out[1][..., k + 1] = w
        out[2][..., k + 1] = pl
    return out[0], out[1], out[2]
