# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The foundation every ehs_ppc package stands on: the nominal model and the node runtime.

ROS-free foundation (imported by the cores too):

- :mod:`~ehs_runtime.model`: the nominal model (eqs 1-4, Table 1) and its parameters;
  :mod:`~ehs_runtime.config` finds and reads the installed YAML files (``model.yaml``,
  ``loop.yaml``: the shared control period).
- :mod:`~ehs_runtime.params`: the one parameter mechanism (``Params`` with ``param`` fields).
- :mod:`~ehs_runtime.timebase` (integer-ns stamps), :mod:`~ehs_runtime.errors`,
  :mod:`~ehs_runtime.version`, :mod:`~ehs_runtime.engagement` (a real-time run's start).
- :mod:`~ehs_runtime.contract`: topic names, types, QoS, joint labels, stamps: the node-graph
  contract (docs/topic_contract.md), stated once; :mod:`~ehs_runtime.wire`: the raw CDR codec
  of its messages; :mod:`~ehs_runtime.stamp_join`: the exact-stamp join.

The ROS 2 node runtime (rclpy; imported by nodes, hardware and bring-up, never by a core):

- :mod:`~ehs_runtime.spinner`: the reused wait set (``Spinner``) and the steady clock
  (:mod:`~ehs_runtime.wait_set`: what it waits on, its rarely ready entities);
  :mod:`~ehs_runtime.lifecycle`: the ``main()`` lifecycle of a node process or container
  (``run_nodes``); :mod:`~ehs_runtime.node_help`: its ``--help``, without DDS.
- :mod:`~ehs_runtime.ros_params`: ROS parameters declared and changed at run time from the
  field specs of :mod:`ehs_runtime.params`; :mod:`~ehs_runtime.node_parameters`: a node's
  declarations stated once, for its ``__init__`` and its ``--help``.
- :mod:`~ehs_runtime.diagnostics`: the ``/diagnostics`` reporter;
  :mod:`~ehs_runtime.throttled_log`: per-sample log messages, throttled before the logger.
- :mod:`~ehs_runtime.graph_guard`: a second node of the same name refused, incompatible-QoS
  peers reported; :mod:`~ehs_runtime.intra_process` and :mod:`~ehs_runtime.record_feed`:
  in-process delivery between composed nodes and the recorder's batched feed;
  :mod:`~ehs_runtime.dds_profile`: the Fast DDS profile every process starts with.
"""
