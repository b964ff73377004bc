# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Discrete-time minimum-time nonlinear-filter trajectory planner with velocity and acceleration
bounds (Zanasi et al. 2000; eqs 31-33 of the PPC paper), plus the planner node.

ROS-free cores: :mod:`ehs_planner.planner` (``PlannerParams``, ``TrajectoryPlanner``),
:mod:`ehs_planner.references` (reference signals), :mod:`ehs_planner.capability` (bounds the
plant can follow) and :mod:`ehs_planner.config` (``load_planner_params``).
"""
