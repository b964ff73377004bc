# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Tables of a study: our metrics beside the paper's Tables 2 and 3, with the ratio.

Shared by ``ehs_offline``, ``ehs_launch`` and ``ehs_analyze`` so the three print the same
thing for the same numbers. A diverged run (``outcome: diverged``,
:func:`ehs_workbench.metrics.run_outcome`) has no figures: its rows say ``diverged at t = … s``
and it is left out of the ratios. A number too large for its column is printed with an
exponent, never with hundreds of digits.
"""

from __future__ import annotations

import datetime as _dt
import platform
from collections.abc import Mapping, Sequence
from typing import Any

from ehs_controller.variants import PAPER_TABLES
from ehs_workbench.provenance import git_revision

__all__ = ['PAPER_SCALE', 'diverged_text', 'format_study', 'study_meta']

#: The paper reports errors in units of 1e-4 rad.
PAPER_SCALE = 1e-4

_LABELS = {'proposed': 'Proposed', 'deso_bc': 'DESO-BC', 'seso_bc': 'SESO-BC'}


def study_meta(scenarios: Sequence[Any], source: str, **extra: Any) -> dict[str, Any]:
    """The ``meta`` block of a study document."""
    return {
        'source': source,
        'created': _dt.datetime.now(_dt.timezone.utc).isoformat(timespec='seconds'),
        'git': git_revision(),
        'python': platform.python_version(),
        'units': {'Me': 'rad', 'mu': 'rad', 'sigma': 'rad', 'peak_u': 'V', 'wall_s': 's'},
        'scenarios': {s.name: s.source for s in scenarios},
        **extra,
    }


#: A fixed-point cell longer than its column by more than this is printed with an exponent.
_SPILL = 4


def _fmt(value: Any, scale: float = 1.0, width: int = 9, digits: int = 4) -> str:
    if value is None:
        return '—'.rjust(width)
    text = f'{value / scale:{width}.{digits}f}'
    return text if len(text) <= width + _SPILL else f'{value / scale:{width}.4g}'


def _ratio(value: float) -> str:
    text = f'{value:.2f}'
    return text if len(text) <= 6 + _SPILL else f'{value:.3g}'


def diverged_text(at: float | None) -> str:
    """``diverged at t = 1.234 s`` (``diverged`` when the time is unknown)."""
    return 'diverged' if at is None else f'diverged at t = {at:.3f} s'


def _diverged(m: Mapping[str, Any]) -> bool:
    return m.get('outcome') == 'diverged'


def format_study(doc: Mapping[str, Any]) -> str:
    """Plain-text tables of a study document (see ``ehs_offline --json``)."""
    lines: list[str] = []
    for scenario, runs in doc.items():
        if scenario == 'meta' or not isinstance(runs, Mapping):
            continue
        paper = PAPER_TABLES.get(scenario, {})
        lines.append('')
        lines.append(f'== {scenario}: tracking error in 1e-4 rad (ours | paper | ours/paper) ==')
        lines.append(
            f'{"controller":<10} {"Me":>8} {"mu":>8} {"sigma":>8} | {"Me":>8} {"mu":>8} '
            f'{"sigma":>8} | {"Me":>6} {"mu":>6} {"sigma":>6}'
        )
        for controller, m in runs.items():
            if _diverged(m):
                lines.append(_diverged_row(controller, m))
                continue
            p = paper.get(controller)
            ours = [m.get('Me'), m.get('mu'), m.get('sigma')]
            row = f'{_LABELS.get(controller, controller):<10} '
            row += ' '.join(_fmt(v, PAPER_SCALE, 8) for v in ours)
            if p is not None:
                theirs = [p.me, p.mu, p.sigma]
                row += ' | ' + ' '.join(_fmt(v, PAPER_SCALE, 8) for v in theirs)
                row += ' | ' + ' '.join(
                    _fmt(a / b if a is not None else None, 1.0, 6, 3)
                    for a, b in zip(ours, theirs, strict=True)
                )
            lines.append(row)
        lines.append(
            f'{"controller":<10} {"Me_raw":>8} {"mu_raw":>8} {"sd_raw":>8} | {"max|e|/rho":>10} '
            f'{"peak|u| V":>10} {"overshoot":>10} {"violations":>10}'
        )
        for controller, m in runs.items():
            if _diverged(m):
                lines.append(_diverged_row(controller, m))
                continue
            lines.append(
                f'{_LABELS.get(controller, controller):<10} '
                + ' '.join(
                    _fmt(m.get(k), PAPER_SCALE, 8) for k in ('Me_raw', 'mu_raw', 'sigma_raw')
                )
                + f' | {_fmt(m.get("funnel_max_ratio"), 1.0, 10, 3)}'
                + f' {_fmt(m.get("peak_u"), 1.0, 10, 2)}'
                + f' {_fmt(m.get("overshoot"), 1.0, 10, 6)}'
                + f' {m.get("funnel_violations", 0):>10}'
            )
        ratios = _controller_ratios(runs, paper)
        if ratios:
            lines.append('ratios to Proposed (ours | paper), Me/mu/sigma: ' + '; '.join(ratios))
    return '\n'.join(lines).lstrip('\n')


def _diverged_row(controller: str, m: Mapping[str, Any]) -> str:
    return f'{_LABELS.get(controller, controller):<10} {diverged_text(m.get("diverged_at"))}'


def _controller_ratios(runs: Mapping[str, Any], paper: Mapping[str, Any]) -> list[str]:
    base = runs.get('proposed')
    if not base or _diverged(base):
        return []
    out = []
    for controller, m in runs.items():
        if controller == 'proposed' or _diverged(m):
            continue
        ours = '/'.join(_ratio(m[k] / base[k]) for k in ('Me', 'mu', 'sigma') if base.get(k))
        text = f'{_LABELS.get(controller, controller)} {ours}'
        if controller in paper and 'proposed' in paper:
            theirs = '/'.join(
                f'{a / b:.2f}' for a, b in zip(paper[controller], paper['proposed'], strict=True)
            )
            text += f' | {theirs}'
        out.append(text)
    return out
