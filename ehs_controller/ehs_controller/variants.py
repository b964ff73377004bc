# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The three controllers of the paper as data, and the paper's result tables (docs/spec.md §5).

All three run the same :class:`~ehs_controller.controller.BacksteppingController`; a
:class:`Variant` says how the caller wires it:

- ``proposed``: ESMO (eq 12) + LESO (eq 24), PPC on, tracks the planner output (eqs 31-33),
  measured ``x3``.
- ``deso_bc``: third-order linear ESO + LESO, no PPC, tracks the raw reference, measured ``x3``.
- ``seso_bc``: one fourth-order ESO from ``x1`` only, no PPC, tracks the raw reference, uses
  ``x̂3`` for ``x3`` and ``d̂2 = x̂4`` (its ``d̂1`` is 0).

:data:`PAPER_TABLES` holds Tables 2 (case 1, step) and 3 (case 2, sine) in rad: maximum
``Me``, mean ``μ`` and standard deviation ``σ`` of ``|ε1|`` (eqs 61-63).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import NamedTuple, TypeVar

from ehs_runtime.errors import ParameterError

_T = TypeVar('_T')

__all__ = ['ESTIMATORS', 'PAPER_TABLES', 'VARIANTS', 'PaperMetrics', 'Variant']

ESTIMATORS = ('deso', 'esmo_leso', 'seso')
_TRACKS = ('planned', 'raw')
_X3_SOURCES = ('estimated', 'measured')


@dataclass(frozen=True)
class Variant:
    """How one controller of the comparison is assembled.

    Attributes
    ----------
    estimator : str
        Estimator kind: ``'esmo_leso'``, ``'deso'`` or ``'seso'`` (docs/spec.md §2).
    ppc : bool
        Prescribed performance on (the proposed controller) or off (the baselines).
    tracks : str
        ``'planned'``: ``x1d`` is the planner output; ``'raw'``: the raw reference.
    x3_source : str
        ``'measured'``: ``x3`` from the pressures; ``'estimated'``: the estimator's ``x̂3``.
    """

    estimator: str
    ppc: bool
    tracks: str
    x3_source: str

    def __post_init__(self) -> None:
        if self.estimator not in ESTIMATORS:
            raise ParameterError(
                f'estimator must be one of {", ".join(ESTIMATORS)}, got {self.estimator!r}'
            )
        if not isinstance(self.ppc, bool):
            raise ParameterError(f'ppc must be true or false, got {self.ppc!r}')
        if self.tracks not in _TRACKS:
            raise ParameterError(
                f'tracks must be one of {", ".join(_TRACKS)}, got {self.tracks!r}'
            )
        if self.x3_source not in _X3_SOURCES:
            raise ParameterError(
                f'x3_source must be one of {", ".join(_X3_SOURCES)}, got {self.x3_source!r}'
            )

    # The one place that maps a variant to its inputs: the offline loop, the controller node,
    # the launcher's monitor and the bag's run loader (bag.run) all pick with these two.

    def tracked(self, raw: _T, planned: _T) -> _T:
        """Of the raw reference and the planner output, the one this controller tracks (x1d)."""
        return planned if self.tracks == 'planned' else raw

    def x3(self, measured: _T, estimated: _T) -> _T:
        """Of the measured ``x3`` and the estimator's ``x̂3``, the one this controller uses."""
        return measured if self.x3_source == 'measured' else estimated


VARIANTS: Mapping[str, Variant] = MappingProxyType(
    {
        'proposed': Variant(
            estimator='esmo_leso', ppc=True, tracks='planned', x3_source='measured'
        ),
        'deso_bc': Variant(estimator='deso', ppc=False, tracks='raw', x3_source='measured'),
        'seso_bc': Variant(estimator='seso', ppc=False, tracks='raw', x3_source='estimated'),
    }
)


class PaperMetrics(NamedTuple):
    """Steady-state error metrics of one controller in one case [rad] (eqs 61-63)."""

    me: float
    """Maximum ``|ε1|``."""
    mu: float
    """Mean ``|ε1|``."""
    sigma: float
    """Standard deviation of ``|ε1|``."""


PAPER_TABLES: Mapping[str, Mapping[str, PaperMetrics]] = MappingProxyType(
    {
        'case1': MappingProxyType(
            {
                'proposed': PaperMetrics(7.5795e-4, 4.7642e-4, 2.0903e-4),
                'deso_bc': PaperMetrics(23.0193e-4, 15.3353e-4, 7.0569e-4),
                'seso_bc': PaperMetrics(57.6372e-4, 38.8567e-4, 17.4823e-4),
            }
        ),
        'case2': MappingProxyType(
            {
                'proposed': PaperMetrics(7.7322e-4, 5.0029e-4, 2.2030e-4),
                'deso_bc': PaperMetrics(27.1048e-4, 16.4598e-4, 7.7958e-4),
                'seso_bc': PaperMetrics(67.3774e-4, 39.7416e-4, 18.6279e-4),
            }
        ),
    }
)
