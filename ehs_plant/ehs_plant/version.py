# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The installed version of an ehs_ppc package, for every command's ``--version``.

Read from the package metadata (``version`` in each setup.py), so a command never disagrees
with what pip or colcon installed.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

__all__ = ['package_version']


def package_version(package: str) -> str:
    """The installed version of ``package`` ('unknown' when it is not installed)."""
    try:
        return version(package)
    except PackageNotFoundError:
        return 'unknown'
