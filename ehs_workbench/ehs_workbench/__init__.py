# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The control engineer's bench, without ROS: scenarios, the offline closed loop, metrics,
the latency model, rosbag2 MCAP bags (read and write), analysis, plots and campaigns.

The same cores as the node graph run here, so an offline run and a recorded bag agree
number for number. Nothing here imports rclpy.
"""
