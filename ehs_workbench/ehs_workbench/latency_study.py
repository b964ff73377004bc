# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Me, μ and the funnel ratio against a fixed command latency (docs/realtime.md).

Offline, deterministic: each controller on case 1 and case 2 with ``latency: {fixed: τ,
dac_update: immediate}`` for τ in 0 … 3 ms (``ehs_workbench.latency``); a run that diverges
(non-finite command or state) is reported as such. Prints the table and writes the figure
(``ehs_workbench.plot_style``: PDF, SVG, PNG)::

    python -m ehs_workbench.latency_study --out results/figures/latency
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

from ehs_controller.variants import VARIANTS
from ehs_workbench.latency import LatencyParams
from ehs_workbench.offline import run_offline
from ehs_workbench.scenario import load_scenario

__all__ = ['LATENCIES', 'latency_table', 'main']

#: The latencies studied [s].
LATENCIES = (0.0, 2.5e-4, 5.0e-4, 1.0e-3, 1.5e-3, 2.0e-3, 2.5e-3, 3.0e-3)


def latency_table(
    cases: Sequence[str] = ('case1', 'case2'), latencies: Sequence[float] = LATENCIES
) -> dict[str, dict[str, list[dict[str, Any]]]]:
    """``{case: {controller: [{tau, Me, mu, ratio, diverged}, ...]}}``."""
    out: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for case in cases:
        base = load_scenario(case)
        out[case] = {}
        for controller in VARIANTS:
            rows = []
            for tau in latencies:
                scenario = replace(base, latency=LatencyParams(fixed=tau))
                try:
                    metrics = run_offline(scenario, controller).metrics
                    ok = all(math.isfinite(metrics[k]) for k in ('Me', 'mu', 'funnel_max_ratio'))
                except ValueError:  # an estimator refusing a non-finite state: diverged
                    metrics, ok = {}, False
                rows.append(
                    {
                        'tau': tau,
                        'Me': metrics.get('Me') if ok else None,
                        'mu': metrics.get('mu') if ok else None,
                        'ratio': metrics.get('funnel_max_ratio') if ok else None,
                        'diverged': not ok,
                    }
                )
            out[case][controller] = rows
    return out


def _format(table: dict[str, dict[str, list[dict[str, Any]]]]) -> str:
    lines = []
    for case, runs in table.items():
        lines.append(f'== {case}: Me / mu [1e-4 rad], max |e1|/rho, against latency [ms] ==')
        taus = [row['tau'] for row in next(iter(runs.values()))]
        lines.append('controller ' + ''.join(f'{t * 1e3:>17.2f}' for t in taus))
        for controller, rows in runs.items():
            cells = [
                'diverged'.rjust(17)
                if row['diverged']
                else f'{row["Me"] * 1e4:.2f}/{row["mu"] * 1e4:.2f} {row["ratio"]:.3g}'.rjust(17)
                for row in rows
            ]
            lines.append(f'{controller:10} ' + ''.join(cells))
    return '\n'.join(lines)


def _plot(table: dict[str, dict[str, list[dict[str, Any]]]], stem: str) -> list[Any]:
    from ehs_workbench.plot_style import figure_style, new_figure, save_figure, series_style

    written = []
    with figure_style():
        for case, runs in table.items():
            fig, axes = new_figure(rows=3, row_height_in=1.3)
            for i, (controller, rows) in enumerate(runs.items()):
                tau = [r['tau'] * 1e3 for r in rows if not r['diverged']]
                style = series_style(controller, i)
                style.pop('label', None)
                for ax, key, scale in zip(
                    axes, ('Me', 'mu', 'ratio'), (1e4, 1e4, 1.0), strict=True
                ):
                    ax.plot(
                        tau,
                        [r[key] * scale for r in rows if not r['diverged']],
                        marker='o',
                        label=controller,
                        **style,
                    )
            axes[0].set_ylabel('Me [1e-4 rad]')
            axes[1].set_ylabel('μ [1e-4 rad]')
            axes[2].set_ylabel('max |ε1|/ρ')
            axes[2].set_xlabel('command latency [ms]')
            for ax in axes:
                ax.set_yscale('log')
            axes[0].set_title(case)
            axes[0].legend(fontsize='x-small')
            written += save_figure(fig, f'{stem}_{case}')
    return written


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--out', help='figure stem (writes <stem>_<case>.pdf/.svg/.png)')
    args = parser.parse_args(argv)
    table = latency_table()
    print(_format(table))
    if args.out:
        for path in _plot(table, args.out):
            print(f'wrote {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
