# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Robustness campaigns: Monte Carlo and one-factor-at-a-time runs over uncertain plants.

- :mod:`~ehs_workbench.campaign.spec`: the campaign YAML, its factors and distributions;
- :mod:`~ehs_workbench.campaign.sampling`: the draws (Latin hypercube, Sobol, one at a time);
- :mod:`~ehs_workbench.campaign.execute`: one run and its outcome, the local pool, Dask;
- :mod:`~ehs_workbench.campaign.store`: the Parquet results, keyed for ``--resume``;
- :mod:`~ehs_workbench.campaign.report`: statistics, the paper's claim on paired draws, figures;
- :mod:`~ehs_workbench.campaign.cli`: the ``ehs_campaign`` console script.
"""
