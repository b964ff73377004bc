# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Where a result comes from: the revision of the code that produced it.

Imports nothing of ehs_workbench, so every layer (the bag format included) may use it.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

__all__ = ['git_revision']


def git_revision(start: Path | None = None) -> str:
    """``git describe --always --dirty`` of the checkout holding this file, or 'unknown'."""
    here = start or Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ['git', 'describe', '--always', '--dirty', '--abbrev=12'],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return 'unknown'
    return out.stdout.strip() or 'unknown'
