# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""ehs_ppc's rosbag2 (Jazzy, version 9) MCAP bags, without ROS.

- :mod:`~ehs_workbench.bag.format`: the layout rosbag2 writes (metadata.yaml, schemas, channel
  metadata, offered QoS) and the run's ``custom_data``; topic names, types and QoS come from
  :mod:`ehs_runtime.contract`;
- :mod:`~ehs_workbench.bag.writer`: :class:`~ehs_workbench.bag.writer.BagWriter` (the
  recorder's and the offline bag's writer, on the ``mcap`` package);
- :mod:`~ehs_workbench.bag.reader`: a bag back into per-topic series
  (:func:`~ehs_workbench.bag.reader.read_topics`, loop topics decoded with
  :mod:`ehs_runtime.wire`) and its metadata;
- :mod:`~ehs_workbench.bag.recover`: ``ehs_bag_recover``, the salvage of a bag cut short;
- :mod:`~ehs_workbench.bag.errors`: the exception types.

These need neither the scenarios nor the closed loop. Two modules sit above them, on
:mod:`ehs_workbench.scenario` and :mod:`ehs_workbench.offline`:

- :mod:`~ehs_workbench.bag.run`: a recorded run rebuilt from its bag, per-sample signals
  aligned by stamp (:func:`~ehs_workbench.bag.run.load_run`);
- :mod:`~ehs_workbench.bag.offline`: an offline run written as the bag the node graph records.
"""
