# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The three controllers as data and the paper's Tables 2 and 3 (docs/spec.md §5)."""

from __future__ import annotations

import pytest

from ehs_controller.variants import PAPER_TABLES, VARIANTS, Variant
from ehs_runtime.errors import ParameterError


def test_variants_wire_the_papers_three_controllers():
    assert dict(VARIANTS) == {
        'proposed': Variant('esmo_leso', True, 'planned', 'measured'),
        'deso_bc': Variant('deso', False, 'raw', 'measured'),
        'seso_bc': Variant('seso', False, 'raw', 'estimated'),
    }


def test_variant_table_is_read_only():
    with pytest.raises(TypeError):
        VARIANTS['other'] = VARIANTS['proposed']  # type: ignore[index]


# The paper's Tables 2 (case1) and 3 (case2), typed in from the paper (restated in
# docs/spec.md §5.6), in units of 1e-4 rad: (Me, mu, sigma).
SPEC_TABLES = {
    'case1': {
        'proposed': (7.5795, 4.7642, 2.0903),
        'deso_bc': (23.0193, 15.3353, 7.0569),
        'seso_bc': (57.6372, 38.8567, 17.4823),
    },
    'case2': {
        'proposed': (7.7322, 5.0029, 2.2030),
        'deso_bc': (27.1048, 16.4598, 7.7958),
        'seso_bc': (67.3774, 39.7416, 18.6279),
    },
}


@pytest.mark.parametrize('case', ['case1', 'case2'])
@pytest.mark.parametrize('name', ['proposed', 'deso_bc', 'seso_bc'])
def test_paper_tables_hold_spec_values_in_rad(case, name):
    me, mu, sigma = (v * 1e-4 for v in SPEC_TABLES[case][name])
    row = PAPER_TABLES[case][name]
    assert row.me == pytest.approx(me, rel=1e-12)
    assert row.mu == pytest.approx(mu, rel=1e-12)
    assert row.sigma == pytest.approx(sigma, rel=1e-12)


@pytest.mark.parametrize('case', ['case1', 'case2'])
def test_paper_ranks_proposed_below_deso_below_seso_in_every_metric(case):
    t = PAPER_TABLES[case]
    for metric in ('me', 'mu', 'sigma'):
        values = [getattr(t[n], metric) for n in ('proposed', 'deso_bc', 'seso_bc')]
        assert values == sorted(values), metric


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
