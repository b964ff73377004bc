# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Statistics and figures of a finished (or partial) campaign.

- per controller: runs, outcomes, the failure rate with its 95 % Wilson score interval, and
  the distribution (median, 5th/95th percentile, maximum) of Me, μ (eqs 61-62) and the funnel
  ratio max |ε1|/ρ over the runs that neither diverged nor raised (a diverged run's figures
  are no tracking figures; its outcome is counted instead);
- the paper's claim on paired draws: the fraction of draws (same plant for all three) where
  μ(Proposed) < μ(DESO-BC) < μ(SESO-BC) holds, with its Wilson interval, the same for Me, each
  pair on its own, and the paired ratios μ(DESO-BC)/μ(Proposed), μ(SESO-BC)/μ(DESO-BC). A draw
  where a run diverged or raised (no μ) counts as not holding;
- sensitivity of μ to each factor: Spearman's rank correlation over the draws (Monte Carlo),
  or μ at each level of the factor with the others at base (one at a time), with the swing
  ``(max − min)/μ(base)``.

Figures (PDF, SVG and PNG each): ``distributions`` (violin and box plots), ``ecdf``,
``failure_rate``, ``sensitivity`` and, for Monte Carlo campaigns, ``mu_vs_factors``.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import NullFormatter
from scipy import stats

from ehs_workbench.metrics import METRIC_KEYS
from ehs_workbench.plot_style import figure_style, save_figure, series_style

__all__ = ['FIGURE_NAMES', 'draw_figures', 'format_summary', 'summarize', 'wilson']

FIGURE_NAMES = ('distributions', 'ecdf', 'failure_rate', 'sensitivity', 'mu_vs_factors')
_PAPER_ORDER = ('proposed', 'deso_bc', 'seso_bc')
_LABELS = {'proposed': 'Proposed', 'deso_bc': 'DESO-BC', 'seso_bc': 'SESO-BC'}
#: Distribution metrics: (column, axis label, scale to the plotted unit).
_METRICS = (
    ('Me', 'Me = max |ε1| [mrad]', 1e3),
    ('mu', 'μ = mean |ε1| [mrad]', 1e3),
    ('funnel_max_ratio', 'max |ε1|/ρ [–]', 1.0),
)
Columns = dict[str, np.ndarray]
Meta = Mapping[str, Any]
#: Outcomes whose metrics are left out of the statistics.
_BROKEN = ('diverged', 'raised', 'lost')


def wilson(successes: int, trials: int, level: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (nan, nan without trials)."""
    if trials == 0:
        return math.nan, math.nan
    ci = stats.binomtest(successes, trials).proportion_ci(level, method='wilson')
    return float(ci.low), float(ci.high)


def _label(controller: str) -> str:
    return _LABELS.get(controller, controller)


def _color(controller: str, i: int) -> str:
    """The controller's colour in the study's figures (:mod:`ehs_workbench.plot_style`)."""
    return str(series_style(controller, i)['color'])


def _columns(table: pa.Table) -> dict[str, np.ndarray]:
    """The table as numpy columns; the metrics of runs that diverged, raised or were lost
    are NaN (what they computed is no tracking figure), so every statistic skips them."""
    out = {}
    for name in table.column_names:
        col = table[name]
        if pa.types.is_integer(col.type):
            out[name] = np.asarray(col.to_numpy(zero_copy_only=False), dtype=float)
        elif pa.types.is_floating(col.type) or pa.types.is_boolean(col.type):
            out[name] = col.to_numpy(zero_copy_only=False)
        else:
            out[name] = np.asarray(col.to_pylist(), dtype=object)
    broken = np.isin(out['outcome'], _BROKEN)
    for name in (*METRIC_KEYS, 'max_abs_eps1'):
        out[name] = np.where(broken, np.nan, out[name].astype(float))
    return out


def _spread(values: np.ndarray) -> dict[str, float]:
    v = values[np.isfinite(values)]
    if v.size == 0:
        return {'median': math.nan, 'p05': math.nan, 'p95': math.nan, 'max': math.nan}
    p05, med, p95 = np.percentile(v, [5, 50, 95])
    return {'median': float(med), 'p05': float(p05), 'p95': float(p95), 'max': float(v.max())}


def _paired(cols: dict[str, np.ndarray], controllers: Sequence[str], metric: str) -> np.ndarray:
    """``draws × controllers`` of a metric, only draws where every controller has a row."""
    by_draw: dict[int, dict[str, float]] = {}
    for d, c, v in zip(cols['draw'], cols['controller'], cols[metric], strict=True):
        by_draw.setdefault(int(d), {})[c] = float(v)
    rows = [
        [runs[c] for c in controllers]
        for _d, runs in sorted(by_draw.items())
        if all(c in runs for c in controllers)
    ]
    return np.asarray(rows, dtype=float).reshape(-1, len(controllers))


def _claim(values: np.ndarray) -> dict[str, Any]:
    """How often each row is strictly increasing (non-finite: does not hold)."""
    n = values.shape[0]
    finite = np.isfinite(values).all(axis=1)
    holds = finite & np.all(np.diff(values, axis=1) > 0, axis=1)
    k = int(holds.sum())
    low, high = wilson(k, n)
    return {
        'draws': n,
        'holds': k,
        'fraction': k / n if n else math.nan,
        'ci95': [low, high],
        'draws_without_mu': int((~finite).sum()),
    }


def _claims(cols: dict[str, np.ndarray], controllers: Sequence[str]) -> dict[str, Any]:
    if not all(c in controllers for c in _PAPER_ORDER):
        return {}
    out: dict[str, Any] = {}
    for metric in ('mu', 'Me'):
        values = _paired(cols, _PAPER_ORDER, metric)
        entry = {'order': _claim(values)}
        for i, j in ((0, 1), (1, 2), (0, 2)):
            pair = f'{_PAPER_ORDER[i]}<{_PAPER_ORDER[j]}'
            entry[pair] = _claim(values[:, [i, j]])
        with np.errstate(divide='ignore', invalid='ignore'):
            for i, j in ((1, 0), (2, 1)):
                ratio = values[:, i] / values[:, j]
                entry[f'{_PAPER_ORDER[i]}/{_PAPER_ORDER[j]}'] = _spread(ratio)
        out[metric] = entry
    return out


def _sensitivity(
    cols: dict[str, np.ndarray], meta: Mapping[str, Any]
) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    method = meta['method']
    for c in meta['controllers']:
        sel = (cols['controller'] == c) & np.isfinite(cols['mu'])
        per: dict[str, Any] = {}
        if method == 'oat':
            base = sel & (cols['oat_factor'] == '')
            mu_base = float(cols['mu'][base][0]) if base.any() else math.nan
            for name in meta['factor_names']:
                m = sel & (cols['oat_factor'] == name)
                order = np.argsort(cols[name][m])
                levels = cols[name][m][order]
                mus = cols['mu'][m][order]
                swing = float((mus.max() - mus.min()) / mu_base) if mus.size else math.nan
                per[name] = {
                    'levels': levels.tolist(),
                    'mu': mus.tolist(),
                    'mu_base': mu_base,
                    'swing': swing,
                }
        else:
            for name in meta['factor_names']:
                x, y = cols[name][sel], cols['mu'][sel]
                if x.size < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
                    per[name] = {'spearman': math.nan, 'p_value': math.nan}
                    continue
                res = stats.spearmanr(x, y)
                per[name] = {'spearman': float(res.statistic), 'p_value': float(res.pvalue)}
        out[c] = per
    return out


def summarize(table: pa.Table, meta: Mapping[str, Any]) -> dict[str, Any]:
    """Everything the report states, as a JSON-ready document."""
    cols = _columns(table)
    controllers = list(meta['controllers'])
    expected = len(meta['draws'])
    per: dict[str, Any] = {}
    for c in controllers:
        sel = cols['controller'] == c
        n = int(sel.sum())
        outcomes = dict(Counter(cols['outcome'][sel].tolist()))
        k = int(np.sum(cols['failed'][sel]))
        low, high = wilson(k, n)
        per[c] = {
            'runs': n,
            'outcomes': outcomes,
            'failures': k,
            'failure_rate': k / n if n else math.nan,
            'failure_ci95': [low, high],
            **{m: _spread(cols[m][sel]) for m, _label, _s in _METRICS},
        }
    return {
        'campaign': meta['name'],
        'hash': meta['hash'],
        'scenario': meta['scenario'],
        'method': meta['method'],
        'draws_expected': expected,
        'runs_recorded': int(table.num_rows),
        'runs_expected': expected * len(controllers),
        'divergence_bound': meta['divergence_bound'],
        'factors': meta['factors'],
        'controllers': per,
        'claim': _claims(cols, controllers),
        'sensitivity': _sensitivity(cols, meta),
        'versions': meta.get('versions', {}),
    }


def _pct(x: float) -> str:
    return '–' if not math.isfinite(x) else f'{100 * x:.1f} %'


def format_summary(doc: Mapping[str, Any]) -> str:
    """The summary as Markdown tables (what ``ehs_campaign report`` prints)."""
    lines = [
        f'Campaign {doc["campaign"]} ({doc["hash"]}), scenario {doc["scenario"]}, '
        f'{doc["method"]}: {doc["runs_recorded"]} of {doc["runs_expected"]} runs '
        f'({doc["draws_expected"]} draws). Diverged: |ε1| > {doc["divergence_bound"]:g} rad '
        'or non-finite.',
        '',
        '| controller | runs | failed | failure rate [95 % CI] | outcomes | '
        'μ median [p05, p95] [mrad] | Me median [p05, p95] [mrad] | max ratio max [–] |',
        '|---|---|---|---|---|---|---|---|',
    ]
    for c, s in doc['controllers'].items():
        lo, hi = s['failure_ci95']
        outcomes = ', '.join(f'{k} {v}' for k, v in sorted(s['outcomes'].items()))
        mu, me, fr = s['mu'], s['Me'], s['funnel_max_ratio']
        lines.append(
            f'| {_label(c)} | {s["runs"]} | {s["failures"]} | {_pct(s["failure_rate"])} '
            f'[{_pct(lo)}, {_pct(hi)}] | {outcomes} | '
            f'{1e3 * mu["median"]:.3f} [{1e3 * mu["p05"]:.3f}, {1e3 * mu["p95"]:.3f}] | '
            f'{1e3 * me["median"]:.3f} [{1e3 * me["p05"]:.3f}, {1e3 * me["p95"]:.3f}] | '
            f'{fr["max"]:.3g} |'
        )
    claim = doc['claim']
    if claim:
        lines += [
            '',
            '| paired draws: does it hold? | μ: fraction [95 % CI] | Me: fraction [95 % CI] |',
            '|---|---|---|',
        ]
        names = {
            'order': 'Proposed < DESO-BC < SESO-BC',
            'proposed<deso_bc': 'Proposed < DESO-BC',
            'deso_bc<seso_bc': 'DESO-BC < SESO-BC',
            'proposed<seso_bc': 'Proposed < SESO-BC',
        }
        for key, text in names.items():
            cells = []
            for metric in ('mu', 'Me'):
                e = claim[metric][key]
                lo, hi = e['ci95']
                cells.append(
                    f'{e["holds"]}/{e["draws"]} = {_pct(e["fraction"])} [{_pct(lo)}, {_pct(hi)}]'
                )
            lines.append(f'| {text} | {cells[0]} | {cells[1]} |')
        for key in ('deso_bc/proposed', 'seso_bc/deso_bc'):
            r = claim['mu'][key]
            a, b = key.split('/')
            lines.append(
                f'| μ({_label(a)})/μ({_label(b)}): median [p05, p95] over draws | '
                f'{r["median"]:.2f} [{r["p05"]:.2f}, {r["p95"]:.2f}] | |'
            )
    lines += ['', _format_sensitivity(doc)]
    return '\n'.join(lines)


def _format_sensitivity(doc: Mapping[str, Any]) -> str:
    sens = doc['sensitivity']
    controllers = list(sens)
    oat = doc['method'] == 'oat'
    what = 'swing of μ, (max − min)/μ(base)' if oat else "Spearman's ρ(factor, μ) [p-value]"
    head = f'| sensitivity: {what} | ' + ' | '.join(_label(c) for c in controllers) + ' |'
    lines = [head, '|---' * (len(controllers) + 1) + '|']
    for name, f in doc['factors'].items():
        cells = []
        for c in controllers:
            e = sens[c][name]
            if oat:
                cells.append(_pct(e['swing']))
            elif math.isfinite(e['spearman']):
                cells.append(f'{e["spearman"]:+.2f} [{e["p_value"]:.1g}]')
            else:
                cells.append('–')
        lines.append(f'| {f["label"]} ({f["dist"]}) | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


# --- figures --------------------------------------------------------------------------------


def _figure(rows: int, cols: int, width: float, height: float) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=(width, height), layout='constrained')
    FigureCanvasAgg(fig)
    axes = np.asarray(fig.subplots(rows, cols, squeeze=False))
    return fig, axes


def _save(fig: Figure, folder: Path, name: str) -> list[Path]:
    return save_figure(fig, folder / name)


def _by_controller(
    cols: Columns, meta: Meta, metric: str
) -> Iterator[tuple[int, str, np.ndarray]]:
    """(index, controller, its positive finite values of ``metric``) per controller."""
    for i, c in enumerate(meta['controllers']):
        v = cols[metric][cols['controller'] == c]
        yield i, c, v[np.isfinite(v) & (v > 0)]


def _distributions(cols: Columns, meta: Meta, folder: Path) -> list[Path]:
    fig, axes = _figure(1, len(_METRICS), 11.0, 3.8)
    for ax, (metric, label, scale) in zip(axes[0], _METRICS, strict=True):
        data, names, colors = [], [], []
        for i, c, v in _by_controller(cols, meta, metric):
            if v.size:
                data.append(v * scale)
                names.append(_label(c))
                colors.append(_color(c, i))
        if data:
            pos = np.arange(1, len(data) + 1)
            parts = ax.violinplot(data, pos, showextrema=False)
            for body, color in zip(parts['bodies'], colors, strict=True):
                body.set_facecolor(color)
                body.set_alpha(0.35)
            ax.boxplot(data, positions=pos, widths=0.25, showfliers=True, flierprops={'ms': 2})
            ax.set_xticks(pos, names)
        ax.set_yscale('log')
        ax.set_ylabel(label)
        ax.set_xlabel('controller')
        ax.grid(True, which='both', alpha=0.3)
    fig.suptitle(f'{meta["name"]}: distributions over {len(meta["draws"])} draws')
    return _save(fig, folder, 'distributions')


def _ecdf(cols: Columns, meta: Meta, folder: Path) -> list[Path]:
    """ECDFs over every run of a controller: a run that diverged or raised never arrives, so
    its curve tops out below 1 by the share of such runs."""
    fig, axes = _figure(1, len(_METRICS), 11.0, 3.6)
    for ax, (metric, label, scale) in zip(axes[0], _METRICS, strict=True):
        for i, c, v in _by_controller(cols, meta, metric):
            if v.size:
                x = np.sort(v * scale)
                y = np.arange(1, x.size + 1) / np.sum(cols['controller'] == c)
                ax.step(x, y, where='post', label=_label(c), **series_style(c, i))
        ax.set_xscale('log')
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(label)
        ax.set_ylabel('fraction of all runs [–]')
        ax.grid(True, which='both', alpha=0.3)
        ax.legend(fontsize='small', loc='lower right')
    fig.suptitle(f'{meta["name"]}: empirical CDFs (diverged runs never arrive)')
    return _save(fig, folder, 'ecdf')


def _failure_rate(doc: Meta, meta: Meta, folder: Path) -> list[Path]:
    fig, axes = _figure(1, 1, 5.0, 3.4)
    ax = axes[0, 0]
    for i, c in enumerate(meta['controllers']):
        s = doc['controllers'][c]
        rate = s['failure_rate'] if s['runs'] else 0.0
        lo, hi = s['failure_ci95'] if s['runs'] else (0.0, 0.0)
        ax.bar(i, 100 * rate, color=_color(c, i), alpha=0.6)
        ax.errorbar(
            i, 100 * rate, [[100 * (rate - lo)], [100 * (hi - rate)]], color='k', capsize=4
        )
    ax.set_xticks(range(len(meta['controllers'])), [_label(c) for c in meta['controllers']])
    ax.set_xlabel('controller')
    ax.set_ylabel('failed runs [%] (95 % Wilson CI)')
    ax.set_ylim(bottom=0)
    ax.grid(True, axis='y', alpha=0.3)
    return _save(fig, folder, 'failure_rate')


def _sensitivity_figure(doc: Meta, meta: Meta, folder: Path) -> list[Path]:
    names = meta['factor_names']
    controllers = meta['controllers']
    sens = doc['sensitivity']
    if meta['method'] != 'oat':
        fig, axes = _figure(1, 1, max(5.0, 1.2 * len(names) + 2), 3.6)
        ax = axes[0, 0]
        width = 0.8 / len(controllers)
        x = np.arange(len(names))
        for i, c in enumerate(controllers):
            rho = [sens[c][n]['spearman'] for n in names]
            ax.bar(
                x + (i - (len(controllers) - 1) / 2) * width,
                rho,
                width,
                color=_color(c, i),
                label=_label(c),
            )
        ax.axhline(0.0, color='k', lw=0.8)
        ax.set_xticks(x, [meta['factors'][n]['label'] for n in names], rotation=20)
        ax.set_xlabel('factor')
        ax.set_ylabel("Spearman's ρ(factor, μ) [–]")
        ax.set_ylim(-1, 1)
        ax.grid(True, axis='y', alpha=0.3)
        ax.legend(fontsize='small')
        return _save(fig, folder, 'sensitivity')
    fig, panels = _factor_grid(meta)
    for ax, name in panels:
        for i, c in enumerate(controllers):
            e = sens[c][name]
            ax.plot(
                e['levels'],
                1e3 * np.asarray(e['mu']),
                marker='o',
                label=_label(c),
                **series_style(c, i),
            )
    panels[0][0].legend(fontsize='small')
    fig.suptitle(f'{meta["name"]}: μ, one factor at a time')
    return _save(fig, folder, 'sensitivity')


def _factor_grid(meta: Mapping[str, Any]) -> tuple[Figure, list[tuple[Any, str]]]:
    """One panel per factor (3 a row; x: the factor, y: μ on a log scale), spares hidden."""
    names = meta['factor_names']
    ncols = min(3, len(names))
    nrows = math.ceil(len(names) / ncols)
    fig, axes = _figure(nrows, ncols, 3.8 * ncols, 3.0 * nrows)
    for ax in axes.flat[len(names) :]:
        ax.set_visible(False)
    for ax, name in zip(axes.flat, names, strict=False):
        f = meta['factors'][name]
        ax.set_yscale('log')
        ax.set_xlabel(f'{f["label"]} [{f["unit"]}]')
        ax.set_ylabel('μ [mrad]')
        ax.grid(True, which='both', alpha=0.3)
    return fig, list(zip(axes.flat, names, strict=False))


def _mu_vs_factors(cols: Columns, meta: Meta, folder: Path) -> list[Path]:
    fig, panels = _factor_grid(meta)
    for ax, name in panels:
        for i, c in enumerate(meta['controllers']):
            sel = (cols['controller'] == c) & np.isfinite(cols['mu'])
            ax.scatter(
                cols[name][sel],
                1e3 * cols['mu'][sel],
                s=5,
                color=_color(c, i),
                label=_label(c),
                alpha=0.6,
                rasterized=True,
            )
    panels[0][0].legend(fontsize='small', markerscale=2)
    fig.suptitle(f'{meta["name"]}: μ against each drawn factor')
    return _save(fig, folder, 'mu_vs_factors')


def draw_figures(
    table: pa.Table, meta: Mapping[str, Any], doc: Mapping[str, Any], folder: str | Path
) -> list[Path]:
    """Draw every figure into ``folder``; returns the files."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    cols = _columns(table)
    with figure_style():  # the study's style: fonts, colours, line styles, 300-dpi PNG
        files = _distributions(cols, meta, folder)
        files += _ecdf(cols, meta, folder)
        files += _failure_rate(doc, meta, folder)
        files += _sensitivity_figure(doc, meta, folder)
        if meta['method'] != 'oat':
            files += _mu_vs_factors(cols, meta, folder)
    return files
