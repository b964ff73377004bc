# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The real actuator side of ehs_ppc, as ros2_control separates hardware from controllers.

- :mod:`~ehs_hardware.actuator`: the actuator contract (arming, stamp checks, latched faults,
  safe state) that the valve driver and the simulated plant's real-time mode both run;
- :mod:`~ehs_hardware.backend`: what an actuator drives (``ActuatorBackend``);
  :mod:`~ehs_hardware.safety`: the supervisor's limits;
- :mod:`~ehs_hardware.board`: the I/O board's UDP protocol, the driver-side link, its
  settings and calibration (docs/hardware.md);
- :mod:`~ehs_hardware.board_backend`: the board as a backend;
  :mod:`~ehs_hardware.valve_driver_node`: the ``valve_driver`` node.

A rig's control PC installs it without ehs_plant: nothing here imports the simulated plant.
"""
