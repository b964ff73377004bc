# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""``--version`` of the ehs_bringup console scripts: the installed package's version.

The version comes from the package metadata (:func:`ehs_plant.version.package_version`); the
nodes answer ``--version`` in :func:`ehs_plant.runtime.node_runtime.run_nodes` the same way.
"""

from __future__ import annotations

import argparse

from ehs_plant.version import package_version

__all__ = ['add_version_argument', 'command_parser']


def add_version_argument(parser: argparse.ArgumentParser, package: str = 'ehs_bringup') -> None:
    """Add ``--version`` (prints ``<prog> <version>`` and exits 0) to ``parser``."""
    parser.add_argument(
        '--version', action='version', version=f'%(prog)s {package_version(package)}'
    )


def command_parser(prog: str, doc: str | None) -> argparse.ArgumentParser:
    """The argument parser of an ehs_bringup command, with ``--version``; its description is
    the first paragraph of ``doc`` (the command module's docstring)."""
    description = doc.strip().split('\n\n')[0] if doc else None
    parser = argparse.ArgumentParser(prog=prog, description=description)
    add_version_argument(parser)
    return parser
