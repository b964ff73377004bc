# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The identification's figures, in the study's style (:mod:`ehs_workbench.plot_style`):

- ``identify_fit``: measured and simulated position and load pressure over the first
  segments, identified and nominal model, and the identified model's residuals;
- ``identify_intervals``: each free parameter's estimate and 95 % interval relative to its
  nominal value (the null offset in volts).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ehs_workbench import plot_style
from ehs_workbench.identify.run import Identification

__all__ = ['plot_identification']

#: Segments drawn in the fit figure.
_SHOWN = 6


def _concat(values: np.ndarray, shown: int) -> np.ndarray:
    """The first ``shown`` segments' samples end to end, NaN between segments."""
    rows = values[:shown]
    gap = np.full((rows.shape[0], 1), np.nan)
    return np.concatenate([rows, gap], axis=1).ravel()


def _fit_figure(ident: Identification, folder: Path) -> list[Path]:
    seg = ident.segments
    assert seg is not None
    shown = min(_SHOWN, seg.count)
    n = seg.length + 2
    t = np.arange(shown * n) * seg.period
    meas_th, meas_pl = _concat(seg.theta, shown), _concat(seg.p_a - seg.p_b, shown)
    fig, axes = plot_style.new_figure(rows=3)
    axes[0].plot(t, meas_th, label='measured', **plot_style.series_style('truth'))
    axes[1].plot(t, meas_pl * 1e-6, label='measured', **plot_style.series_style('truth'))
    for i, label in enumerate(('identified', 'nominal')):
        th, _w, p_a, p_b = ident.traces[label]
        style = plot_style.series_style('proposed' if i == 0 else 'deso_bc')
        axes[0].plot(t, _concat(th, shown), label=label, **style)
        axes[1].plot(t, _concat(p_a - p_b, shown) * 1e-6, label=label, **style)
    th, _w, p_a, p_b = ident.traces['identified']
    residual = (_concat(p_a - p_b, shown) - meas_pl) * 1e-6
    axes[2].plot(t, residual, **plot_style.series_style('proposed'))
    axes[0].set_ylabel('θ [rad]')
    axes[1].set_ylabel('P₁ − P₂ [MPa]')
    axes[2].set_ylabel('residual [MPa]')
    axes[2].set_xlabel(f'time in the first {shown} segments [s]')
    axes[0].legend(loc='best')
    return plot_style.save_figure(fig, folder / 'identify_fit')


def _interval_figure(ident: Identification, folder: Path) -> list[Path]:
    names = list(ident.free)
    fig, axes = plot_style.new_figure(rows=1, row_height_in=0.3 * len(names) + 0.6)
    ax = axes[0]
    for i, name in enumerate(names):
        iv = ident.intervals[name]
        if name == 'valve_null_offset':
            lo, mid, hi = iv.low, iv.value, iv.high
            label = 'null offset [V]'
        elif name == 'valve_lag':
            lo, mid, hi = iv.low * 1e3, iv.value * 1e3, iv.high * 1e3
            label = 'spool lag 1/ω [ms]'
        elif name == 'valve_damping':
            lo, mid, hi = iv.low, iv.value, iv.high
            label = 'spool damping'
        else:
            nominal = float(getattr(ident.nominal, name))
            lo, mid, hi = iv.low / nominal, iv.value / nominal, iv.high / nominal
            label = f'{name} / nominal'
        ax.errorbar(
            [mid],
            [i],
            xerr=[[mid - lo], [hi - mid]],
            fmt='o',
            ms=3,
            capsize=2,
            color='black' if iv.identifiable else '0.6',
        )
        ax.annotate(
            label if iv.identifiable else f'{label} (not identifiable)',
            (mid, i),
            textcoords='offset points',
            xytext=(4, 4),
            fontsize=6,
        )
    ax.axvline(1.0, **plot_style.series_style('limit'))
    ax.set_yticks([])
    ax.set_xlabel('estimate and 95 % interval')
    return plot_style.save_figure(fig, folder / 'identify_intervals')


def plot_identification(ident: Identification, folder: str | Path) -> list[Path]:
    """Draw both figures into ``folder`` (PDF, SVG, PNG each)."""
    folder = Path(folder)
    with plot_style.figure_style():
        return _fit_figure(ident, folder) + _interval_figure(ident, folder)
