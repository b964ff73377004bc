# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""State and disturbance estimators of the ehs_ppc actuator (paper section 3.1).

The extended sliding-mode observer (ESMO, eq 12), the linear ESO (LESO, eq 24) and the
baselines' dual linear ESO (DESO-BC) and single fourth-order ESO (SESO-BC), ROS-free; the
estimator node only converts messages. Entry point for the controllers:
:func:`ehs_observers.estimators.make_estimator`.
"""
