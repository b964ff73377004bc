# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""``--version`` of the ehs_bringup console scripts: the installed package's version.

The version is read once from the package metadata (``version`` in setup.py), so the
commands never disagree with what pip installed.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from importlib.metadata import PackageNotFoundError, version

__all__ = ['add_version_argument', 'bag_recover_main', 'package_version']


def package_version(package: str = 'ehs_bringup') -> str:
    """The installed version of ``package`` ('unknown' when it is not installed)."""
    try:
        return version(package)
    except PackageNotFoundError:
        return 'unknown'


def add_version_argument(parser: argparse.ArgumentParser, package: str = 'ehs_bringup') -> None:
    """Add ``--version`` (prints ``<prog> <version>`` and exits 0) to ``parser``."""
    parser.add_argument(
        '--version', action='version', version=f'%(prog)s {package_version(package)}'
    )


def bag_recover_main(argv: Sequence[str] | None = None) -> int:
    """``ehs_bag_recover``: its ``main`` with ``--version`` answered first."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args == ['--version']:
        print(f'ehs_bag_recover {package_version()}')
        return 0
    from ehs_bringup.bag_recover import main

    return main(args)
