# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The one matplotlib style of every ehs_ppc figure, and how figures are created and saved.

Figures are drawn for a single journal column (:data:`COLUMN_WIDTH_IN`, 3.5 in) with 8 pt
text, so they stay readable printed at that width; each controller has a colour *and* a
line style (readable in greyscale, colour-blind-safe Okabe-Ito colours). Every figure is
saved as vector PDF and SVG (text kept as text, TrueType fonts in the PDF) beside a 300-dpi
PNG, without time stamps, so the same data give the same files.

Use::

    from ehs_workbench import plot_style

    with plot_style.figure_style():
        fig, axes = plot_style.new_figure(rows=2)
        axes[0].plot(t, x, **plot_style.series_style('proposed'))
        plot_style.save_figure(fig, folder / 'name')   # name.pdf, name.svg, name.png

The style is active only inside :func:`figure_style` (no global matplotlib state changes);
saving must happen inside it too (the save settings are part of the style).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import matplotlib as mpl
from cycler import cycler
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = [
    'COLUMN_WIDTH_IN',
    'FORMATS',
    'RC_PARAMS',
    'SERIES',
    'figure_style',
    'new_figure',
    'save_figure',
    'series_style',
]

#: Width of one journal column [in]; every figure is drawn at this width.
COLUMN_WIDTH_IN = 3.5

#: File formats written for every figure, in this order (PNG at ``savefig.dpi``).
FORMATS = ('pdf', 'svg', 'png')

# Okabe & Ito's colour-blind-safe palette.
_VERMILLION, _BLUE, _GREEN = '#D55E00', '#0072B2', '#009E73'
_ORANGE, _PURPLE, _SKY, _YELLOW = '#E69F00', '#CC79A7', '#56B4E9', '#F0E442'

#: Line style of each named series: the three controllers and the reference signals.
SERIES: dict[str, dict[str, Any]] = {
    'proposed': {'color': _VERMILLION, 'linestyle': '-', 'linewidth': 1.0},
    'deso_bc': {'color': _BLUE, 'linestyle': (0, (5, 1.5)), 'linewidth': 1.0},
    'seso_bc': {'color': _GREEN, 'linestyle': (0, (5, 1.5, 1, 1.5)), 'linewidth': 1.0},
    'reference': {'color': 'black', 'linestyle': (0, (1, 1.2)), 'linewidth': 1.0},
    'planner': {'color': '0.6', 'linestyle': '-', 'linewidth': 2.2},
    'truth': {'color': 'black', 'linestyle': '-', 'linewidth': 1.6},
    'limit': {'color': 'black', 'linestyle': (0, (6, 2, 1, 2, 1, 2)), 'linewidth': 0.8},
}

# Further runs (a controller twice, a controller of your own) cycle through these.
_EXTRA = [
    {'color': c, 'linestyle': ls, 'linewidth': 1.0}
    for c, ls in (
        (_ORANGE, (0, (1, 1))),
        (_PURPLE, (0, (3, 1, 1, 1, 1, 1))),
        (_SKY, (0, (8, 2))),
        (_YELLOW, '-'),
    )
]

#: The rcParams of every figure (see :func:`figure_style`).
RC_PARAMS: dict[Any, Any] = {
    'font.family': 'DejaVu Sans',
    'mathtext.fontset': 'dejavusans',
    'font.size': 8.0,
    'axes.titlesize': 8.0,
    'axes.labelsize': 8.0,
    'xtick.labelsize': 7.0,
    'ytick.labelsize': 7.0,
    'legend.fontsize': 7.0,
    'figure.titlesize': 8.0,
    'axes.linewidth': 0.6,
    'axes.grid': True,
    'grid.linewidth': 0.4,
    'grid.alpha': 0.35,
    'xtick.major.width': 0.6,
    'ytick.major.width': 0.6,
    'xtick.major.size': 2.5,
    'ytick.major.size': 2.5,
    'lines.linewidth': 1.0,
    'axes.prop_cycle': cycler(
        color=[s['color'] for s in (SERIES['proposed'], SERIES['deso_bc'], SERIES['seso_bc'])]
    ),
    'legend.frameon': True,
    'legend.framealpha': 0.85,
    'legend.edgecolor': '0.8',
    'legend.handlelength': 2.8,
    'legend.borderpad': 0.3,
    'legend.labelspacing': 0.25,
    'legend.columnspacing': 1.0,
    'axes.formatter.limits': (-3, 4),
    'axes.formatter.use_mathtext': True,
    'figure.constrained_layout.use': True,
    'figure.constrained_layout.h_pad': 0.02,
    'figure.constrained_layout.w_pad': 0.02,
    'savefig.dpi': 300,
    'savefig.facecolor': 'white',
    'pdf.fonttype': 42,
    'ps.fonttype': 42,
    'svg.fonttype': 'none',
    'svg.hashsalt': 'ehs_ppc',
    'path.simplify': True,
}

# No creation dates: the same data give byte-identical PDF and SVG files.
_METADATA = {'pdf': {'CreationDate': None}, 'svg': {'Date': None}, 'png': {}}


@contextmanager
def figure_style() -> Iterator[None]:
    """Apply :data:`RC_PARAMS` for the block (drawing *and* saving happen inside it)."""
    with mpl.rc_context(RC_PARAMS):
        yield


def new_figure(
    rows: int = 1,
    row_height_in: float = 1.7,
    width_in: float = COLUMN_WIDTH_IN,
    sharex: bool = True,
) -> tuple[Figure, list[Axes]]:
    """A figure of ``rows`` stacked axes on a headless Agg canvas; with ``sharex`` they
    share the time axis (tick labels on the lowest only)."""
    fig = Figure(figsize=(width_in, row_height_in * rows + 0.45))
    FigureCanvasAgg(fig)
    first = fig.add_subplot(rows, 1, 1)
    shared = first if sharex else None
    axes = [first] + [fig.add_subplot(rows, 1, i + 1, sharex=shared) for i in range(1, rows)]
    if sharex:
        for ax in axes[:-1]:
            ax.tick_params(labelbottom=False)
    return fig, axes


def series_style(name: str, index: int = 0) -> dict[str, Any]:
    """Line keywords of a named series (:data:`SERIES`); other names by their ``index``."""
    if name in SERIES:
        return dict(SERIES[name])
    return dict(_EXTRA[index % len(_EXTRA)])


def save_figure(fig: Figure, stem: str | Path) -> list[Path]:
    """Write ``<stem>.pdf``, ``<stem>.svg`` and ``<stem>.png``; return the paths."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    written = []
    for fmt in FORMATS:
        path = stem.with_name(f'{stem.name}.{fmt}')
        fig.savefig(path, format=fmt, metadata=_METADATA[fmt])
        written.append(path)
    return written
