# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Simulated electro-hydraulic rotary actuator, the nominal model (Table 1), the parameter
mechanism every package uses (:mod:`ehs_plant.params`) and the shared node runtime."""
