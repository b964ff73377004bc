# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Import the real packages before pytest collects their test folders; share test helpers.

With ``--import-mode=importlib`` pytest registers a folder such as ``<repo>/ehs_plant`` as a
stand-in package named ``ehs_plant`` that hides the real one (pytest issue #13257);
importing the real packages first makes every test see the installed code.

``test/`` holds the helpers the tests of every folder import by name (``bag_check``, the
rosbag2 layout oracle; ``ros_harness``), so it goes on ``sys.path``.
"""

import sys
from pathlib import Path

import ehs_bringup  # noqa: F401
import ehs_controller  # noqa: F401
import ehs_hardware  # noqa: F401
import ehs_observers  # noqa: F401
import ehs_planner  # noqa: F401
import ehs_plant  # noqa: F401
import ehs_runtime  # noqa: F401
import ehs_workbench  # noqa: F401

sys.path.insert(0, str(Path(__file__).resolve().parent / 'test'))
