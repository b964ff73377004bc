# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Prescribed-performance command-filtered backstepping controller (PPC CF-BSC, eqs 34-58).

One ROS-free core (:mod:`ehs_controller.controller`) serves the proposed controller and the
DESO-BC / SESO-BC baselines (:mod:`ehs_controller.variants`).
"""
