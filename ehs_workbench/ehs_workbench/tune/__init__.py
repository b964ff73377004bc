# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Tune a controller for a rig (``ehs_tune``): robust gains over plant draws, batch engine."""
