# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The Fast DDS profile every ehs_ppc process starts with (``config/fastdds_profiles.xml``).

Fast DDS reads ``FASTRTPS_DEFAULT_PROFILES_FILE`` when the process creates its first
participant. :func:`use_default_profile` sets it to the installed file, unless the
environment already names one, before ``rclpy.init``: :func:`~ehs_runtime.lifecycle.
run_nodes` (every node process, ``ros2 run`` too), the launcher and the tests' own clients
call it. What the file changes and why is written in it: a writer's periodic heartbeat every
100 ms instead of 3 s, so that a wait for every reader's acknowledgement (the end of a
lockstep run, any process's exit) takes about 0.1 s instead of up to 3 s.
"""

from __future__ import annotations

import os
import sys
from collections.abc import MutableMapping

from ehs_runtime.config import config_path
from ehs_runtime.errors import ConfigError

__all__ = ['PROFILES_ENV', 'PROFILE_FILE', 'use_default_profile']

#: The environment variable Fast DDS 2.x reads its default profiles from.
PROFILES_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'
#: The file in ``ehs_runtime``'s config folder.
PROFILE_FILE = 'fastdds_profiles.xml'


def use_default_profile(env: MutableMapping[str, str] | None = None) -> str:
    """Point ``env`` (default: this process's environment) at the installed profile unless
    it names one already; the file in effect ('' when the installed one is missing: Fast
    DDS's defaults then, said once on stderr)."""
    target = os.environ if env is None else env
    if not target.get(PROFILES_ENV):
        try:
            target[PROFILES_ENV] = str(config_path('ehs_runtime', PROFILE_FILE))
        except ConfigError as exc:
            print(f'ehs_plant: {exc}; Fast DDS runs with its own defaults', file=sys.stderr)
            return ''
    return target[PROFILES_ENV]
