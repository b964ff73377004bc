# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The three controllers as data and the paper's Tables 2 and 3 (docs/spec.md §5).

How our results compare with the tables (ordering, ratios between controllers) is tested on
the offline study: ``ehs_workbench/test/test_offline_study.py``.
"""

from __future__ import annotations

import pytest

from ehs_controller.variants import PAPER_TABLES, VARIANTS, Variant
from ehs_runtime.errors import ParameterError


def test_variants_wire_the_papers_three_controllers():
    """Section 4.1: DESO-BC is the proposed controller without PPC (and so without the planner,
    there for the funnel's sake) and with two ESOs; SESO-BC has one ESO from x1 that estimates
    x2, the load pressure (x3) and the matched lumped disturbance."""
    assert dict(VARIANTS) == {
        'proposed': Variant('esmo_leso', True, 'planned', 'measured'),
        'deso_bc': Variant('deso', False, 'raw', 'measured'),
        'seso_bc': Variant('seso', False, 'raw', 'estimated'),
    }


def test_variant_table_is_read_only():
    with pytest.raises(TypeError):
        VARIANTS['other'] = VARIANTS['proposed']  # type: ignore[index]


@pytest.mark.parametrize('name', ['proposed', 'deso_bc', 'seso_bc'])
def test_each_controller_gets_the_inputs_its_variant_names(name):
    v = VARIANTS[name]
    raw, planned = object(), object()
    assert v.tracked(raw, planned) is (planned if v.tracks == 'planned' else raw)
    measured, estimated = object(), object()
    assert v.x3(measured, estimated) is (measured if v.x3_source == 'measured' else estimated)


def test_paper_tables_have_one_row_per_controller_in_each_case():
    assert list(PAPER_TABLES) == ['case1', 'case2']
    for case, rows in PAPER_TABLES.items():
        assert list(rows) == list(VARIANTS), case


@pytest.mark.parametrize('case', ['case1', 'case2'])
@pytest.mark.parametrize('name', ['proposed', 'deso_bc', 'seso_bc'])
def test_paper_rows_are_in_rad(case, name):
    """The paper prints 2.09e-4 … 67.4e-4 rad: a row kept in its printed unit (1e-4 rad) or in
    mrad falls outside 1e-4 … 1e-2 rad."""
    for value in PAPER_TABLES[case][name]:
        assert 1e-4 < value < 1e-2, (case, name, value)


@pytest.mark.parametrize('case', ['case1', 'case2'])
@pytest.mark.parametrize('name', ['proposed', 'deso_bc', 'seso_bc'])
def test_paper_rows_are_statistics_of_one_absolute_error(case, name):
    """Me, μ and σ of one ``|ε1|`` in ``[0, Me]`` (eqs 61-63): ``0 < μ < Me`` and, by the
    Bhatia-Davis inequality, ``σ² ≤ μ·(Me − μ)``; columns in the wrong order fail it."""
    row = PAPER_TABLES[case][name]
    assert 0.0 < row.mu < row.me, row
    assert 0.0 < row.sigma
    assert row.sigma**2 <= row.mu * (row.me - row.mu), row


@pytest.mark.parametrize(
    ('kwargs', 'field'),
    [
        ({'estimator': 'kalman'}, 'estimator'),
        ({'ppc': 'true'}, 'ppc'),
        ({'tracks': 'planner'}, 'tracks'),
        ({'x3_source': 'guessed'}, 'x3_source'),
    ],
)
def test_bad_variant_rejected_naming_field(kwargs, field):
    base = {'estimator': 'deso', 'ppc': False, 'tracks': 'raw', 'x3_source': 'measured'}
    with pytest.raises(ParameterError, match=field):
        Variant(**{**base, **kwargs})
