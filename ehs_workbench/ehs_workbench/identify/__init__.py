# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Identify a rig's model from its recorded runs (docs/identification.md).

- :mod:`~ehs_workbench.identify.data`: a bag's sensors and applied valve input on its grid;
- :mod:`~ehs_workbench.identify.simulate`: eq 4 (and a spool) on numpy lanes;
- :mod:`~ehs_workbench.identify.fit`: the segmented output-error fit (scipy least_squares);
- :mod:`~ehs_workbench.identify.uncertainty`: 95 % intervals, correlations, identifiability;
- :mod:`~ehs_workbench.identify.run`: all of it for a list of bags, and the fit's NRMSE;
- :mod:`~ehs_workbench.identify.report`, :mod:`~ehs_workbench.identify.plots`: MODEL.yaml,
  REPORT.json, the table and the figures;
- :mod:`~ehs_workbench.identify.cli`: the ``ehs_identify`` console script.
"""
