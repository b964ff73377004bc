# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The I/O board: its UDP protocol, the driver-side link, calibration and the emulated board.

Nothing here imports ROS; docs/hardware.md is the reference a board firmware implements.
"""
