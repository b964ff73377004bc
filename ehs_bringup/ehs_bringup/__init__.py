# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Launcher, scenarios, offline closed-loop simulator, MCAP bag recorder and analysis.

The analysis prints the paper's metrics tables and draws its figures.
"""
