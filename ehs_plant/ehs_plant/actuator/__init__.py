# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Actuator backends: what an actuator node drives (the simulated plant or the I/O board)."""
