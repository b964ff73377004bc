# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Simulated electro-hydraulic rotary actuator and the nominal model (Table 1)."""
