# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The paper's figures (Figs 5-12) from recorded runs, several runs overlaid, as PNG.

Per scenario (the paper's Figs 5-8 are case 1, Figs 9-12 case 2), one file each:

- ``<scenario>_tracking.png``: the raw reference, the planner output and every run's
  position; below, a zoom on the reference jump (case 1's step) or on the start of the
  first metrics window (case 2's sine);
- ``<scenario>_error.png``: every run's tracking error ε1 = x1 − x1d with the paper's
  prescribed funnel ±ρ(t); below, the steady-state windows at a readable scale;
- ``<scenario>_input.png``: the valve command u of every run (the scale follows the bulk
  of the data; each run's peak |u| is in its legend);
- ``<scenario>_velocity.png``: the velocity estimate x̂2 of every run against the true x2,
  and the estimation error;
- ``<scenario>_disturbance.png``: d̂1 against d1 and d̂2 against d2 (SESO-BC has no d̂1).

Drawing uses matplotlib's object API on the Agg canvas: headless, no pyplot state.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ehs_bringup.bag.reader import BagRun

__all__ = ['FIGURES', 'plot_runs']

#: Figure kinds drawn per scenario, in file-name order.
FIGURES = ('tracking', 'error', 'input', 'velocity', 'disturbance')

_LABELS = {'proposed': 'Proposed', 'deso_bc': 'DESO-BC', 'seso_bc': 'SESO-BC'}
_COLORS = {'proposed': 'tab:red', 'deso_bc': 'tab:blue', 'seso_bc': 'tab:green'}
_DPI = 110


def _labels(runs: Sequence[BagRun]) -> list[str]:
    """Controller names; the bag name is added where a controller appears twice."""
    names = [_LABELS.get(r.controller, r.controller) for r in runs]
    return [
        f'{name} ({run.path.name})' if names.count(name) > 1 else name
        for name, run in zip(names, runs, strict=True)
    ]


def _color(run: BagRun, i: int) -> str:
    return _COLORS.get(run.controller, f'C{i % 10}')


def _figure(rows: int) -> tuple[Figure, list]:
    fig = Figure(figsize=(9.0, 3.2 * rows), layout='constrained')
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(rows, 1, i + 1) for i in range(rows)]
    return fig, axes


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=_DPI)
    return path


def _jumps(r: np.ndarray) -> np.ndarray:
    """Indices of reference jumps: a change > 1e-6 rad and > 10x its neighbours' changes
    (the rule of :func:`ehs_bringup.metrics.overshoot`: a sampled sine has no jump)."""
    d = np.abs(np.diff(r))
    side = np.maximum(np.concatenate(([0.0], d[:-1])), np.concatenate((d[1:], [0.0])))
    return np.flatnonzero((d > 1e-6) & (d > 10.0 * side))


def _event_window(run: BagRun) -> tuple[float, float]:
    """A zoom interval: around the last reference jump, else the start of the first window."""
    t, r = run.signals['t'], run.signals['r']
    jumps = _jumps(r)
    end = float(t[-1])
    if jumps.size:
        t0 = float(t[jumps[-1]])
        return t0 - 0.1, min(t0 + 1.0, end)
    if run.scenario.windows:
        lo, hi = run.scenario.windows[0]
        if lo < end:
            return lo, min(hi, lo + 0.5, end)
    return float(t[0]), end


def _in(t: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return (t >= lo) & (t <= hi)


def _tracking(runs: Sequence[BagRun], labels: list[str], path: Path) -> Path:
    fig, (full, zoom) = _figure(2)
    base = runs[0].signals
    lo, hi = _event_window(runs[0])
    for ax in (full, zoom):
        ax.plot(base['t'], base['r'], 'k--', lw=1.0, label='reference $x_r$')
        ax.plot(base['t'], base['planned'], color='0.5', lw=1.0, ls=':', label='planner $x_{1d}$')
        for i, (run, label) in enumerate(zip(runs, labels, strict=True)):
            s = run.signals
            ax.plot(s['t'], s['x1'], color=_color(run, i), lw=1.0, label=label)
        ax.set_ylabel('position [rad]')
        ax.grid(True, alpha=0.3)
    zoom.set_xlim(lo, hi)
    sel = _in(base['t'], lo, hi)
    values = np.concatenate(
        [base['r'][sel], *[r.signals['x1'][_in(r.signals['t'], lo, hi)] for r in runs]]
    )
    values = values[np.isfinite(values)]
    if values.size:
        pad = 0.05 * max(float(np.ptp(values)), 1e-6)
        zoom.set_ylim(float(values.min()) - pad, float(values.max()) + pad)
    full.set_title(f'{runs[0].scenario.name}: position tracking')
    zoom.set_title(f'zoom {lo:.2f}-{hi:.2f} s')
    zoom.set_xlabel('time [s]')
    full.legend(loc='best', fontsize=8)
    return _save(fig, path)


def _error(runs: Sequence[BagRun], labels: list[str], path: Path) -> Path:
    fig, (full, steady) = _figure(2)
    base = runs[0].signals
    windows = runs[0].scenario.windows
    peak = 0.0
    for ax in (full, steady):
        ax.plot(base['t'], base['rho_paper'], 'k--', lw=1.0, label=r'funnel $\pm\rho(t)$')
        ax.plot(base['t'], -base['rho_paper'], 'k--', lw=1.0)
    for i, (run, label) in enumerate(zip(runs, labels, strict=True)):
        s = run.signals
        err = s['x1'] - s['x1d']
        for ax in (full, steady):
            ax.plot(s['t'], err, color=_color(run, i), lw=0.8, label=label)
        mask = np.zeros_like(s['t'], dtype=bool)
        for lo, hi in windows or [(float(s['t'][0]), float(s['t'][-1]))]:
            mask |= _in(s['t'], lo, hi)
        if mask.any():
            peak = max(peak, float(np.nanmax(np.abs(err[mask]))))
    full.set_ylim(-1.1 * float(base['rho_paper'][0]), 1.1 * float(base['rho_paper'][0]))
    rho_inf = float(np.nanmin(base['rho_paper']))
    limit = 1.15 * max(peak, rho_inf)  # the funnel's floor stays in view
    if limit > 0.0:
        steady.set_ylim(-limit, limit)
    if windows:
        steady.set_xlim(windows[0][0], windows[-1][1])
        for lo, hi in windows:
            steady.axvspan(lo, hi, color='0.9', zorder=0)
    for ax in (full, steady):
        ax.set_ylabel(r'$\varepsilon_1$ [rad]')
        ax.grid(True, alpha=0.3)
    full.set_title(f'{runs[0].scenario.name}: tracking error and prescribed funnel')
    steady.set_title('steady-state windows (shaded: the metrics windows)')
    steady.set_xlabel('time [s]')
    full.legend(loc='upper right', fontsize=8)
    return _save(fig, path)


def _input(runs: Sequence[BagRun], labels: list[str], path: Path) -> Path:
    fig, (ax,) = _figure(1)
    bulk = []
    for i, (run, label) in enumerate(zip(runs, labels, strict=True)):
        u = run.signals['u']
        peak = float(np.nanmax(np.abs(u))) if u.size else 0.0
        ax.plot(
            run.signals['t'], u, color=_color(run, i), lw=0.8, label=f'{label} (peak {peak:.3g} V)'
        )
        bulk.append(np.nanpercentile(np.abs(u), 99.5))
    if bulk and max(bulk) > 0.0:
        ax.set_ylim(-1.3 * max(bulk), 1.3 * max(bulk))
    ax.set_title(f'{runs[0].scenario.name}: control input')
    ax.set_ylabel('u [V]')
    ax.set_xlabel('time [s]')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize=8)
    return _save(fig, path)


def _velocity(runs: Sequence[BagRun], labels: list[str], path: Path) -> Path:
    fig, (top, bottom) = _figure(2)
    base = runs[0].signals
    top.plot(base['t'], base['x2'], 'k-', lw=1.2, label='true $x_2$')
    for i, (run, label) in enumerate(zip(runs, labels, strict=True)):
        s = run.signals
        top.plot(s['t'], s['x2_hat'], color=_color(run, i), lw=0.8, ls='--', label=label)
        bottom.plot(s['t'], s['x2_hat'] - s['x2'], color=_color(run, i), lw=0.8, label=label)
    top.set_title(f'{runs[0].scenario.name}: velocity estimate')
    top.set_ylabel('velocity [rad/s]')
    bottom.set_ylabel(r'$\hat{x}_2 - x_2$ [rad/s]')
    bottom.set_xlabel('time [s]')
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
        ax.legend(loc='best', fontsize=8)
    return _save(fig, path)


def _disturbance(runs: Sequence[BagRun], labels: list[str], path: Path) -> Path:
    fig, (top, bottom) = _figure(2)
    base = runs[0].signals
    top.plot(base['t'], base['d1'], 'k-', lw=1.2, label='true $d_1$')
    bottom.plot(base['t'], base['d2'], 'k-', lw=1.2, label='true $d_2$')
    for i, (run, label) in enumerate(zip(runs, labels, strict=True)):
        s = run.signals
        if run.controller != 'seso_bc':  # SESO-BC estimates no d1 (d̂1 = 0)
            top.plot(s['t'], s['d1_hat'], color=_color(run, i), lw=0.8, ls='--', label=label)
        bottom.plot(s['t'], s['d2_hat'], color=_color(run, i), lw=0.8, ls='--', label=label)
    for ax, what, unit in ((top, 'd_1', 'rad/s$^2$'), (bottom, 'd_2', 'rad/s$^3$')):
        truth = base[what.replace('_', '')]
        span = float(np.nanmax(np.abs(truth))) if np.isfinite(truth).any() else 0.0
        if span > 0.0:
            ax.set_ylim(-2.0 * span, 2.0 * span)
        ax.set_ylabel(f'${what}$ [{unit}]')
        ax.grid(True, alpha=0.3)
        ax.legend(loc='best', fontsize=8)
    top.set_title(f'{runs[0].scenario.name}: disturbance estimates')
    bottom.set_xlabel('time [s]')
    return _save(fig, path)


_DRAW = {
    'tracking': _tracking,
    'error': _error,
    'input': _input,
    'velocity': _velocity,
    'disturbance': _disturbance,
}


def plot_runs(runs: Sequence[BagRun], folder: str | Path) -> list[Path]:
    """Draw every figure for every scenario of ``runs``; return the PNG paths."""
    out_dir = Path(folder)
    out_dir.mkdir(parents=True, exist_ok=True)
    by_scenario: dict[str, list[BagRun]] = {}
    for run in runs:
        by_scenario.setdefault(run.scenario.name, []).append(run)
    written = []
    order = {name: i for i, name in enumerate(_LABELS)}
    for name, group in by_scenario.items():
        group.sort(key=lambda run: order.get(run.controller, len(order)))
        labels = _labels(group)
        for kind in FIGURES:
            written.append(_DRAW[kind](group, labels, out_dir / f'{name}_{kind}.png'))
    return written
