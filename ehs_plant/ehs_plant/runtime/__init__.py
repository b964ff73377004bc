# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The shared ROS 2 node runtime of ehs_ppc: what every node (plant, estimator, planner,
controller, recorder, monitor, composed container) stands on, and nothing else.

- :mod:`~ehs_plant.runtime.contract`: topic names, types, QoS, joint labels, stamps: the
  node-graph contract (docs/topic_contract.md), stated once.
- :mod:`~ehs_plant.runtime.wire`: the raw CDR codec of the contract's messages.
- :mod:`~ehs_plant.runtime.node_runtime`: the reused wait set (``Spinner``), steady clock and
  the ``main()`` lifecycle of a node process or container.
- :mod:`~ehs_plant.runtime.ros_params`: ROS parameters declared and changed at run time from
  the field specs of :mod:`ehs_plant.params`.
- :mod:`~ehs_plant.runtime.diagnostics`: the ``/diagnostics`` reporter.
- :mod:`~ehs_plant.runtime.graph_guard`: a second node of the same name refused, and
  incompatible-QoS peers reported (``run_nodes`` applies it to every node).

It lives in ehs_plant because ehs_plant is the root of the package dependency graph; it holds
no physics and imports no node. The ROS-free cores (model, simulator, observers, planner,
controller) never import it.
"""
