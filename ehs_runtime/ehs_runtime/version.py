# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The installed version of an ehs_ppc package, for every command's ``--version``.

Read from the package metadata (``version`` in each setup.py), so a command never disagrees
with what pip or colcon installed. The nodes answer ``--version`` in
:func:`ehs_runtime.lifecycle.run_nodes`; the console scripts of the tooling and bring-up
packages add it with :func:`add_version_argument` or :func:`command_parser`.
"""

from __future__ import annotations

import argparse
from importlib.metadata import PackageNotFoundError, version

__all__ = ['EHS_PACKAGES', 'add_version_argument', 'command_parser', 'package_version']

#: Every ehs_ppc package, in dependency order: each imports only packages before it.
EHS_PACKAGES = (
    'ehs_runtime',
    'ehs_observers',
    'ehs_planner',
    'ehs_controller',
    'ehs_hardware',
    'ehs_plant',
    'ehs_workbench',
    'ehs_bringup',
)


def package_version(package: str) -> str:
    """The installed version of ``package`` ('unknown' when it is not installed)."""
    try:
        return version(package)
    except PackageNotFoundError:
        return 'unknown'


def add_version_argument(parser: argparse.ArgumentParser, package: str) -> None:
    """Add ``--version`` (prints ``<prog> <version of package>`` and exits 0) to ``parser``."""
    parser.add_argument(
        '--version', action='version', version=f'%(prog)s {package_version(package)}'
    )


def command_parser(prog: str, doc: str | None, package: str) -> argparse.ArgumentParser:
    """The argument parser of a console script of ``package``, with ``--version``; its
    description is the first paragraph of ``doc`` (the command module's docstring)."""
    description = doc.strip().split('\n\n')[0] if doc else None
    parser = argparse.ArgumentParser(prog=prog, description=description)
    add_version_argument(parser, package)
    return parser
