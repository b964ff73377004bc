# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The simulated electro-hydraulic rotary actuator: the plant (eqs 1-4 with the eq-60
disturbances, deviations and sensor effects), its node, its backend for the actuator
contract, and the emulated I/O board."""
