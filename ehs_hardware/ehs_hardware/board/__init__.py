# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The I/O board seen from the driver: its UDP protocol (frames, MACs, claims), the link, the
rig's key file, settings and calibration.

Nothing here imports ROS; docs/hardware.md is the reference a board firmware implements. The
emulated board is :mod:`ehs_plant.emulator`.
"""
