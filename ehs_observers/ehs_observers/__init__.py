# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Extended sliding-mode observer (ESMO), linear ESO (LESO) and the baselines' dual linear ESO and single fourth-order ESO, plus the estimator node."""
