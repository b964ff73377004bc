# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The paper's figures (Figs 5-12) from recorded runs of any scenario, several runs overlaid.

Per scenario (the paper's Figs 5-8 are case 1, Figs 9-12 case 2), each figure is written as
``<scenario>_<kind>.pdf``, ``.svg`` (vector) and ``.png`` (300 dpi), drawn at one journal
column's width in the style of :mod:`ehs_workbench.plot_style`:

- ``tracking``: the raw reference x_r, the planner output x_1d and every run's position x1,
  with a zoom inset at the largest reference jump (a step); below, every run's tracking
  error x1 − x1d (where the position lines overlap, e.g. on a sine);
- ``error``: every run's tracking error ε1 = x1 − x1d with the paper's prescribed funnel
  ±ρ(t); below, the steady-state (metrics) windows at a readable scale;
- ``input``: the valve command u of every run with the valve limits ±u_max drawn (the
  scenario's valve limit; for an unsaturated scenario, the valve's input range of the
  real-time plant, marked as not enforced); a command beyond the axis is marked at the axis
  edge and shown whole in an inset, its peak annotated (each run's peak |u| is in the legend);
- ``velocity``: the velocity estimate x̂2 of every run against the true x2, and x̂2 − x2;
- ``disturbance``: d̂1 against d1, d1 − d̂1, d̂2 against d2, d2 − d̂2 (SESO-BC estimates
  no d1, so it has no d̂1 line).

Nothing is clipped silently: an axis narrower than its data marks every excursion at its
edge (▲/▼ in the run's colour); an error panel whose peaks are far above the bulk of the
data switches to a symmetric-log scale (linear near zero), and says so.

A run that diverged (:func:`ehs_workbench.metrics.run_outcome` on the signals
:func:`ehs_workbench.analyze.run_result` judges) is drawn up to the sample before it
diverged, not out to its astronomical values: a dotted vertical line in its colour marks the
time on every panel, its legend entry says ``(diverged)`` and the legend's title
``Proposed diverged at t = … s``.

Drawing uses matplotlib's object API on the Agg canvas: headless, no pyplot state. Runs are
anything with ``scenario``, ``controller``, ``signals`` and ``path`` (:class:`PlotRun`, e.g.
:class:`ehs_workbench.bag.run.BagRun`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import (
    EngFormatter,
    FixedLocator,
    FuncFormatter,
    MaxNLocator,
    StrMethodFormatter,
)

from ehs_plant.defaults import load_plant_defaults
from ehs_workbench.analyze import OUTCOME_SIGNALS
from ehs_workbench.metrics import run_outcome
from ehs_workbench.plot_style import FORMATS, figure_style, new_figure, save_figure, series_style
from ehs_workbench.report import diverged_text
from ehs_workbench.scenario import Scenario

__all__ = ['FIGURES', 'FORMATS', 'PlotRun', 'diverged_at', 'draw', 'plot_runs', 'valve_limit']

#: Figure kinds drawn per scenario, in file-name order.
FIGURES = ('tracking', 'error', 'input', 'velocity', 'disturbance')

_LABELS = {'proposed': 'Proposed', 'deso_bc': 'DESO-BC', 'seso_bc': 'SESO-BC'}
_SYMLOG_RATIO = 20.0  # an error panel whose peak exceeds this x its bulk goes symmetric-log


class PlotRun(Protocol):
    """What a figure needs of one run (a :class:`~ehs_workbench.bag.run.BagRun` is one)."""

    @property
    def path(self) -> Path: ...
    @property
    def scenario(self) -> Scenario: ...
    @property
    def controller(self) -> str: ...
    @property
    def signals(self) -> Mapping[str, np.ndarray]: ...


def valve_limit(scenario: Scenario) -> tuple[float, bool]:
    """The valve limit drawn on the input plot [V] and whether the run enforced it.

    The scenario's ``plant.valve_limit`` when finite; else (the paper's unsaturated runs) the
    valve's input range of the real-time plant (``realtime.valve_limit`` of
    ``ehs_plant/config/plant.yaml``), which that run did not enforce.
    """
    limit = float(scenario.plant.valve_limit)
    if math.isfinite(limit):
        return limit, True
    return float(load_plant_defaults('realtime')['plant']['valve_limit']), False


def _labels(runs: Sequence[PlotRun]) -> list[str]:
    """Controller names; the bag name is added where a controller appears twice."""
    names = [_LABELS.get(r.controller, r.controller) for r in runs]
    return [
        f'{name} ({run.path.name})' if names.count(name) > 1 else name
        for name, run in zip(names, runs, strict=True)
    ]


def _styles(runs: Sequence[PlotRun]) -> list[dict[str, Any]]:
    """Each run's line style; a controller seen before gets one of the extra styles."""
    seen: set[str] = set()
    out = []
    for i, run in enumerate(runs):
        key = run.controller if run.controller not in seen else f'{run.controller}#{i}'
        seen.add(run.controller)
        out.append(series_style(key, i))
    return out


def _finite(values: np.ndarray) -> np.ndarray:
    values = np.asarray(values, dtype=float)
    return values[np.isfinite(values)]


def _abs_peak(values: np.ndarray) -> float:
    finite = _finite(values)
    return float(np.max(np.abs(finite))) if finite.size else 0.0


def _jumps(r: np.ndarray) -> np.ndarray:
    """Indices of reference jumps: a change > 1e-6 rad and > 10x its neighbours' changes
    (the rule of :func:`ehs_workbench.metrics.overshoot`: a sampled sine has no jump)."""
    d = np.abs(np.diff(r))
    side = np.maximum(np.concatenate(([0.0], d[:-1])), np.concatenate((d[1:], [0.0])))
    return np.flatnonzero((d > 1e-6) & (d > 10.0 * side))


def _step_window(runs: Sequence[PlotRun]) -> tuple[float, float] | None:
    """The zoom interval at the largest reference jump (None: no jump, e.g. a sine).

    From just before the jump until every run has settled within 2 % of the jump (1.5x
    that time, 0.1 s to 1 s).
    """
    s = runs[0].signals
    t, r = s['t'], s['r']
    jumps = _jumps(r)
    if not jumps.size:
        return None
    k = int(jumps[np.argmax(np.abs(r[jumps + 1] - r[jumps]))])
    t0, size = float(t[k]), abs(float(r[k + 1] - r[k]))
    nxt = jumps[jumps > k]
    end = float(t[nxt[0]]) if nxt.size else float(t[-1])
    settle = 0.0
    for run in runs:
        rt, x1, rr = run.signals['t'], run.signals['x1'], run.signals['r']
        after = (rt > t0) & (rt < end)
        off = np.flatnonzero(after & np.isfinite(x1) & ~(np.abs(x1 - rr) <= 0.02 * size))
        if off.size:
            settle = max(settle, float(rt[off[-1]]) - t0)
    width = min(max(1.5 * settle, 0.1), 1.0, end - t0)
    return t0 - 0.1 * width, t0 + width


def _free_corner(
    ax: Axes,
    series: Sequence[tuple[np.ndarray, np.ndarray]],
    w: float,
    h: float,
    avoid_lower_right: bool = False,
) -> tuple[float, float, float, float]:
    """The axes-fraction rectangle (x, y, w, h) in a corner that covers the fewest points
    (ties: the first of upper left, upper right, lower left, lower right, upper and lower
    centre)."""
    ax.get_xlim(), ax.get_ylim()  # settle autoscaled limits before transforming
    to_axes = ax.transAxes.inverted()
    points = []
    for x, y in series:
        ok = np.isfinite(x) & np.isfinite(y)
        if ok.any():
            xy = ax.transData.transform(np.column_stack((x[ok], y[ok])))
            points.append(to_axes.transform(xy))
    pts = np.concatenate(points) if points else np.empty((0, 2))
    m, left, low = 0.03, 0.13, 0.1  # room for the inset's own tick labels
    corners = [(left, 1 - m - h), (1 - m - w, 1 - m - h), (left, low), (1 - m - w, low)]
    corners += [(0.5 - w / 2, 1 - m - h), (0.5 - w / 2, low)]
    if avoid_lower_right:
        del corners[3]

    def covered(c: tuple[float, float]) -> int:
        x0, y0 = c
        # a margin around the rectangle keeps the tick labels off the data too
        inside = (pts[:, 0] > x0 - 0.06) & (pts[:, 0] < x0 + w + 0.02)
        inside &= (pts[:, 1] > y0 - 0.05) & (pts[:, 1] < y0 + h + 0.02)
        return int(np.count_nonzero(inside))

    x0, y0 = min(corners, key=covered)
    return x0, y0, w, h


def _mark_beyond(ax: Axes, t: np.ndarray, y: np.ndarray, style: Mapping[str, Any]) -> int:
    """Mark where ``y`` leaves the axis' y-range: ▲/▼ at the edge, one per excursion (at its
    peak). Returns the number of excursions."""
    lo, hi = ax.get_ylim()
    left, right = ax.get_xlim()
    shown = (t >= left) & (t <= right)
    count = 0
    for sign, edge, marker in ((1.0, hi, '^'), (-1.0, lo, 'v')):
        beyond = shown & np.isfinite(y) & (sign * (y - edge) > 0.0)
        if not beyond.any():
            continue
        idx = np.flatnonzero(beyond)
        starts = np.flatnonzero(np.diff(idx) > 1) + 1
        groups = np.split(idx, starts)
        times = [float(t[g[np.argmax(sign * y[g])]]) for g in groups]
        ax.plot(
            times,
            [edge] * len(times),
            linestyle='none',
            marker=marker,
            markersize=4.0,
            color=style['color'],
            markeredgecolor='black',
            markeredgewidth=0.4,
            clip_on=False,
            zorder=5,
            gid='beyond-axis',
        )
        count += len(groups)
    return count


def _nice_ceil(value: float) -> float:
    """The smallest 1, 2 or 5 x 10^k not below ``value`` (> 0)."""
    decade = 10.0 ** math.floor(math.log10(value))
    return next(m * decade for m in (1.0, 2.0, 5.0, 10.0) if m * decade >= value * (1 - 1e-12))


def _power_label(value: float, _pos: int | None = None) -> str:
    """``0``, ``$10^{3}$``, ``$-2{\\times}10^{-3}$``: a tick label of a symmetric-log axis."""
    if value == 0.0:
        return '0'
    exponent = math.floor(math.log10(abs(value)) + 1e-9)
    mantissa = round(abs(value) / 10.0**exponent)
    sign = '-' if value < 0 else ''
    body = f'10^{{{exponent}}}' if mantissa == 1 else rf'{mantissa}{{\times}}10^{{{exponent}}}'
    return f'${sign}{body}$'


def _error_scale(ax: Axes, arrays: Sequence[np.ndarray], floor: float = 0.0) -> None:
    """Linear when the data are of one size; symmetric-log (linear within the bulk) when a few
    samples are far larger, so that neither the bulk nor the peaks are lost."""
    values = np.concatenate([np.abs(_finite(a)) for a in arrays] or [np.zeros(1)])
    if not values.size:
        return
    bulk = max(float(np.percentile(values, 95.0)), floor)
    peak = float(values.max())
    if bulk > 0.0 and peak > _SYMLOG_RATIO * bulk:
        linthresh = _nice_ceil(1.2 * bulk)
        ax.set_yscale('symlog', linthresh=linthresh, linscale=2.0)
        top = 1.2 * peak
        ax.set_ylim(-top, top)
        first, last = math.ceil(math.log10(3.0 * linthresh)), math.floor(math.log10(top))
        decades = [10.0**k for k in range(last, first - 1, -1)]
        decades = decades[:: max(1, math.ceil(len(decades) / 2))]  # at most 2 a side
        ticks = sorted({0.0, linthresh, *decades} | {-v for v in (linthresh, *decades)})
        ax.yaxis.set_major_locator(FixedLocator(ticks))
        ax.yaxis.set_minor_locator(FixedLocator([]))
        ax.yaxis.set_major_formatter(FuncFormatter(_power_label))
        ax.text(
            0.01,
            0.97,
            f'linear within ±{_power_label(linthresh)}, logarithmic beyond',
            transform=ax.transAxes,
            fontsize=6,
            color='0.35',
            va='top',
        )
    elif peak > 0.0:
        ax.set_ylim(-1.1 * peak, 1.1 * peak)


def _time_axis(axes: Sequence[Axes], runs: Sequence[PlotRun]) -> None:
    t = runs[0].signals['t']
    if t.size > 1:
        axes[0].set_xlim(float(t[0]), float(t[-1]))
    axes[-1].set_xlabel('time [s]')


def _finish(
    fig: Figure, runs: Sequence[PlotRun], what: str, handles: Sequence[Any], ncol: int = 3
) -> Figure:
    """The legend above the axes, titled with the scenario and what the figure shows."""
    legend = fig.legend(
        handles=list(handles),
        loc='outside upper center',
        ncol=min(ncol, len(handles)),
        title=f'{runs[0].scenario.name}: {what}',
    )
    legend.get_title().set_fontweight('bold')
    return fig


def _units_on_ticks(ax: Axes, x_unit: str, y_unit: str) -> None:
    """Small tick labels that carry their unit (for insets, which have no room for labels)."""
    ax.xaxis.set_major_formatter(StrMethodFormatter('{x:g} ' + x_unit))
    if y_unit == 'V':
        ax.yaxis.set_major_formatter(EngFormatter(unit='V', places=0, sep=''))
    else:
        ax.yaxis.set_major_formatter(StrMethodFormatter('{x:g} ' + y_unit))
    ax.xaxis.set_major_locator(MaxNLocator(3))
    ax.yaxis.set_major_locator(MaxNLocator(4))
    ax.tick_params(labelsize=6.0, length=1.5, pad=1.0)
    ax.grid(True, alpha=0.3)


def _tracking(runs: Sequence[PlotRun], labels: list[str], styles: list[dict]) -> Figure:
    fig, (pos, err) = new_figure(2, row_height_in=1.55)
    base = runs[0].signals
    handles: list[Any] = []
    if np.isfinite(base['planned']).any():
        planner = series_style('planner')
        handles.append(pos.plot(base['t'], base['planned'], label='planner $x_{1d}$', **planner))
    handles.append(
        pos.plot(base['t'], base['r'], label='reference $x_r$', **series_style('reference'))
    )
    errors = []
    for run, label, style in zip(runs, labels, styles, strict=True):
        s = run.signals
        handles.append(pos.plot(s['t'], s['x1'], label=label, **style))
        errors.append(s['x1'] - s['x1d'])
        err.plot(s['t'], errors[-1], **style)
    pos.set_ylabel('position [rad]')
    err.set_ylabel('$x_1 - x_{1d}$ [rad]')
    _time_axis((pos, err), runs)
    _error_scale(err, errors)
    window = _step_window(runs)
    if window is not None:
        _zoom_inset(pos, runs, styles, window)
    return _finish(fig, runs, 'position tracking', [h[0] for h in handles])


def _zoom_inset(pos: Axes, runs: Sequence[PlotRun], styles: list[dict], window) -> None:
    lo, hi = window
    base = runs[0].signals
    series = [(base['t'], base['r'])] + [(r.signals['t'], r.signals['x1']) for r in runs]
    rect = _free_corner(pos, series, 0.42, 0.5)
    inset = pos.inset_axes(rect)
    inset.plot(base['t'], base['r'], **series_style('reference'))
    if np.isfinite(base['planned']).any():
        inset.plot(base['t'], base['planned'], **series_style('planner'))
    values = [base['r'][(base['t'] >= lo) & (base['t'] <= hi)]]
    for run, style in zip(runs, styles, strict=True):
        s = run.signals
        inset.plot(s['t'], s['x1'], **style)
        values.append(s['x1'][(s['t'] >= lo) & (s['t'] <= hi)])
    finite = _finite(np.concatenate(values))
    inset.set_xlim(lo, hi)
    if finite.size:
        pad = 0.06 * max(float(np.ptp(finite)), 1e-6)
        inset.set_ylim(float(finite.min()) - pad, float(finite.max()) + pad)
    _units_on_ticks(inset, 's', 'rad')
    pos.indicate_inset_zoom(inset, edgecolor='0.3', alpha=0.8, linewidth=0.6)


def _error(runs: Sequence[PlotRun], labels: list[str], styles: list[dict]) -> Figure:
    fig, (full, steady) = new_figure(2, row_height_in=1.55, sharex=False)
    base = runs[0].signals
    windows = runs[0].scenario.windows
    funnel = series_style('limit')
    handles: list[Any] = [
        full.plot(base['t'], base['rho_paper'], label=r'funnel $\pm\rho(t)$', **funnel)
    ]
    full.plot(base['t'], -base['rho_paper'], **funnel)
    steady.plot(base['t'], base['rho_paper'], **funnel)
    steady.plot(base['t'], -base['rho_paper'], **funnel)
    peak_all, peak_windows = 0.0, 0.0
    errors = []
    for run, label, style in zip(runs, labels, styles, strict=True):
        s = run.signals
        err = s['x1'] - s['x1d']
        errors.append((s['t'], err, style))
        handles.append(full.plot(s['t'], err, label=label, **style))
        steady.plot(s['t'], err, **style)
        peak_all = max(peak_all, _abs_peak(err))
        mask = np.zeros_like(s['t'], dtype=bool)
        for lo, hi in windows or [(float(s['t'][0]), float(s['t'][-1]))]:
            mask |= (s['t'] >= lo) & (s['t'] <= hi)
        peak_windows = max(peak_windows, _abs_peak(err[mask]))
    rho0 = _abs_peak(base['rho_paper'][:1])
    top = 1.1 * max(rho0, peak_all)
    if top > 0.0:
        full.set_ylim(-top, top)
    rho_inf = float(np.nanmin(base['rho_paper'])) if base['rho_paper'].size else 0.0
    limit = 1.15 * max(peak_windows, rho_inf)  # the funnel's floor stays in view
    if limit > 0.0:
        steady.set_ylim(-limit, limit)
    _time_axis((full,), runs)
    steady.set_xlabel('time [s]')
    if windows:
        steady.set_xlim(windows[0][0], windows[-1][1])
        for lo, hi in windows:
            steady.axvspan(lo, hi, color='0.9', zorder=0, lw=0)
        handles.append([Patch(color='0.9', label='metrics windows')])
    for t, err, style in errors:
        _mark_beyond(steady, t, err, style)
    full.set_ylabel(r'$\varepsilon_1$ [rad]')
    steady.set_ylabel(r'$\varepsilon_1$ [rad]')
    return _finish(fig, runs, 'tracking error and prescribed funnel', [h[0] for h in handles])


def _input(runs: Sequence[PlotRun], labels: list[str], styles: list[dict]) -> Figure:
    fig, (ax,) = new_figure(1, row_height_in=2.1)
    limit, enforced = valve_limit(runs[0].scenario)
    handles: list[Any] = []
    bulk = [limit]
    peaks: list[tuple[float, float, float]] = []
    for run, label, style in zip(runs, labels, styles, strict=True):
        t, u = run.signals['t'], run.signals['u']
        peak = _abs_peak(u)
        k = int(np.nanargmax(np.abs(u))) if _finite(u).size else 0
        peaks.append((peak, float(t[k]) if t.size else 0.0, float(u[k]) if u.size else 0.0))
        handles.append(ax.plot(t, u, label=f'{label}, peak |u| {peak:.4g} V', **style)[0])
        if _finite(u).size:
            bulk.append(float(np.percentile(np.abs(_finite(u)), 99.5)))
    lim_style = series_style('limit')
    for sign in (1.0, -1.0):
        ax.axhline(sign * limit, gid='valve-limit', **lim_style)
    what = 'valve limit' if enforced else 'valve input range (not enforced in this run)'
    ax.text(
        0.99,
        -limit,
        f'±{limit:g} V {what}',
        transform=ax.get_yaxis_transform(),
        ha='right',
        va='top',
        fontsize=6,
        color='0.2',
    )
    edge = 1.3 * max(bulk)
    ax.set_ylim(-edge, edge)
    ax.set_ylabel('valve command u [V]')
    _time_axis((ax,), runs)
    beyond = []
    for run, style, run_peak in zip(runs, styles, peaks, strict=True):
        if run_peak[0] > edge and _mark_beyond(ax, run.signals['t'], run.signals['u'], style):
            beyond.append((run, style, run_peak))
    if beyond:
        _excursion_inset(ax, runs, styles, beyond, edge)
        handles.append(
            Line2D(
                [],
                [],
                linestyle='none',
                marker='^',
                markersize=4.0,
                color='0.6',
                markeredgecolor='black',
                markeredgewidth=0.4,
                label='beyond the axis (inset)',
            )
        )
    return _finish(fig, runs, 'control input', handles, ncol=2)


def _excursion_inset(ax: Axes, runs, styles, beyond, edge: float) -> None:
    """The runs' whole command in an inset around where it leaves the axis; peak annotated."""
    times = []
    for run, _style, _peak in beyond:
        t, u = run.signals['t'], run.signals['u']
        times.append(t[np.isfinite(u) & (np.abs(u) > edge)])
    out = np.concatenate(times)
    t_all = runs[0].signals['t']
    span = float(t_all[-1] - t_all[0]) if t_all.size > 1 else 1.0
    lo, hi = float(out.min()), float(out.max())
    pad = max(0.25 * (hi - lo), 0.01 * span)
    lo, hi = max(lo - pad, float(t_all[0])), min(hi + 3.0 * pad, float(t_all[-1]))
    series = [(r.signals['t'], r.signals['u']) for r in runs]
    inset = ax.inset_axes(_free_corner(ax, series, 0.36, 0.36, avoid_lower_right=True))
    for run, style in zip(runs, styles, strict=True):
        inset.plot(run.signals['t'], run.signals['u'], **style)
    inset.set_xlim(lo, hi)
    peak, t_peak, u_peak = max((p for _r, _s, p in beyond), key=lambda p: p[0])
    inset.set_ylim(-1.15 * peak, 1.15 * peak)
    _units_on_ticks(inset, 's', 'V')
    owner = next(r for r, _s, p in beyond if p[0] == peak)
    name = _LABELS.get(owner.controller, owner.controller)
    inset.annotate(
        f'peak |u| = {peak:.4g} V\n{name}, t = {t_peak:.3f} s',
        xy=(t_peak, u_peak),
        xytext=(0.97, 0.06 if u_peak > 0 else 0.94),
        textcoords='axes fraction',
        ha='right',
        va='bottom' if u_peak > 0 else 'top',
        fontsize=6,
        arrowprops={'arrowstyle': '->', 'lw': 0.5, 'color': '0.2'},
        gid='peak-annotation',
    )
    ax.axvspan(lo, hi, color='0.9', zorder=0, lw=0)


def _velocity(runs: Sequence[PlotRun], labels: list[str], styles: list[dict]) -> Figure:
    fig, (top, bottom) = new_figure(2, row_height_in=1.55)
    base = runs[0].signals
    own = _LABELS.get(runs[0].controller, runs[0].controller)
    truth = series_style('truth')
    handles = [top.plot(base['t'], base['x2'], label=f'true $x_2$ ({own})', **truth)]
    errors = []
    for run, label, style in zip(runs, labels, styles, strict=True):
        s = run.signals
        handles.append(top.plot(s['t'], s['x2_hat'], label=rf'{label} $\hat{{x}}_2$', **style))
        errors.append(s['x2_hat'] - s['x2'])
        bottom.plot(s['t'], errors[-1], **style)
    top.set_ylabel('velocity [rad/s]')
    bottom.set_ylabel(r'$\hat{x}_2 - x_2$ [rad/s]')
    _time_axis((top, bottom), runs)
    _error_scale(bottom, errors)
    return _finish(fig, runs, 'velocity estimate', [h[0] for h in handles])


def _disturbance(runs: Sequence[PlotRun], labels: list[str], styles: list[dict]) -> Figure:
    fig, axes = new_figure(4, row_height_in=1.2)
    base = runs[0].signals
    truth = series_style('truth')
    handles = [axes[0].plot(base['t'], base['d1'], label='true $d_i$', **truth)[0]]
    axes[2].plot(base['t'], base['d2'], **truth)
    errors: dict[str, list[np.ndarray]] = {'d1': [], 'd2': []}
    for run, label, style in zip(runs, labels, styles, strict=True):
        s = run.signals
        for what, signal_ax, error_ax in (('d1', axes[0], axes[1]), ('d2', axes[2], axes[3])):
            if what == 'd1' and run.controller == 'seso_bc':
                continue  # SESO-BC estimates no d1 (d̂1 = 0)
            line = signal_ax.plot(s['t'], s[f'{what}_hat'], **style)[0]
            errors[what].append(s[what] - s[f'{what}_hat'])
            error_ax.plot(s['t'], errors[what][-1], **style)
            if what == 'd2':
                only = r' (no $\hat{d}_1$)' if run.controller == 'seso_bc' else ''
                line.set_label(label + r' $\hat{d}_i$' + only)
                handles.append(line)
    for i, (what, unit) in enumerate((('d_1', 'rad/s$^2$'), ('d_2', 'rad/s$^3$'))):
        signal_ax, error_ax = axes[2 * i], axes[2 * i + 1]
        key = what.replace('_', '')
        span = _abs_peak(base[key])
        signal_ax.set_ylabel(f'${what}$ [{unit}]')
        error_ax.set_ylabel(rf'${what} - \hat{{{what}}}$ [{unit}]')
        estimates = [r.signals[f'{key}_hat'] for r in runs]
        peak = max([_abs_peak(e) for e in estimates] + [span])
        if span > 0.0 and peak > 2.0 * span:  # an estimate's transient would squash the truth
            signal_ax.set_ylim(-1.6 * span, 1.6 * span)
            for run, style in zip(runs, styles, strict=True):
                if not (key == 'd1' and run.controller == 'seso_bc'):
                    _mark_beyond(signal_ax, run.signals['t'], run.signals[f'{key}_hat'], style)
        _error_scale(error_ax, errors[key], floor=1e-3 * span)
    _time_axis(axes, runs)
    return _finish(fig, runs, 'disturbance estimates', handles, ncol=2)


_DRAW: dict[str, Callable[[Sequence[PlotRun], list[str], list[dict]], Figure]] = {
    'tracking': _tracking,
    'error': _error,
    'input': _input,
    'velocity': _velocity,
    'disturbance': _disturbance,
}


def _ordered(runs: Sequence[PlotRun]) -> list[PlotRun]:
    order = {name: i for i, name in enumerate(_LABELS)}
    return sorted(runs, key=lambda run: order.get(run.controller, len(order)))


#: Signals of a run that depend on time only (the reference and the planner's output, the
#: funnel): drawn whole for a diverged run too.
_TIME_SIGNALS = ('t', 'r', 'r_dot', 'x1d', 'x1d_dot', 'x1d_ddot', 'planned', 'rho_paper')


@dataclass(frozen=True)
class _CutRun:
    """A diverged run as drawn: its state signals blank (NaN) from the diverging sample on."""

    path: Path
    scenario: Scenario
    controller: str
    signals: Mapping[str, np.ndarray]


def diverged_at(run: PlotRun) -> float | None:
    """When ``run`` diverged [s] (None: it did not)."""
    s = run.signals
    return run_outcome({k: s[k] for k in OUTCOME_SIGNALS}, run.controller).diverged_at


def _cut(run: PlotRun, at: float) -> _CutRun:
    t = np.asarray(run.signals['t'])
    k = int(np.searchsorted(t, at))
    signals = {}
    for name, values in run.signals.items():
        values = np.asarray(values, dtype=float)
        if name not in _TIME_SIGNALS:
            values = values.copy()
            values[k:] = np.nan
        signals[name] = values
    return _CutRun(run.path, run.scenario, run.controller, signals)


def _mark_divergence(fig: Figure, marks: Sequence[tuple[str, float, Mapping[str, Any]]]) -> None:
    """A dotted line at each diverged run's time on every panel; the legend's title says
    who diverged when."""
    for _name, at, style in marks:
        for ax in fig.axes:
            ax.axvline(at, color=style['color'], linestyle=':', linewidth=1.0, gid='diverged')
    title = fig.legends[0].get_title()
    notes = '; '.join(f'{name} {diverged_text(at)}' for name, at, _style in marks)
    title.set_text(f'{title.get_text()}\n{notes}')


def draw(kind: str, runs: Sequence[PlotRun]) -> Figure:
    """Figure ``kind`` (one of :data:`FIGURES`) of runs of one scenario, in the paper's
    controller order. Call it inside :func:`ehs_workbench.plot_style.figure_style`."""
    group = _ordered(runs)
    times = [diverged_at(run) for run in group]
    labels = [
        label if at is None else f'{label} (diverged)'
        for label, at in zip(_labels(group), times, strict=True)
    ]
    drawn: list[PlotRun] = [
        run if at is None else _cut(run, at) for run, at in zip(group, times, strict=True)
    ]
    styles = _styles(group)
    fig = _DRAW[kind](drawn, labels, styles)
    marks = [
        (_LABELS.get(run.controller, run.controller), at, style)
        for run, at, style in zip(group, times, styles, strict=True)
        if at is not None
    ]
    if marks:
        _mark_divergence(fig, marks)
    return fig


def plot_runs(runs: Sequence[PlotRun], folder: str | Path) -> list[Path]:
    """Draw every figure for every scenario of ``runs`` into ``folder``; return the files
    (``<scenario>_<kind>.<fmt>`` for each of :data:`FIGURES` and :data:`FORMATS`)."""
    out_dir = Path(folder)
    by_scenario: dict[str, list[PlotRun]] = {}
    for run in runs:
        by_scenario.setdefault(run.scenario.name, []).append(run)
    written: list[Path] = []
    with figure_style():
        for name, group in by_scenario.items():
            for kind in FIGURES:
                written += save_figure(draw(kind, group), out_dir / f'{name}_{kind}')
    return written
