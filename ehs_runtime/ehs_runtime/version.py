# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The installed version of an ehs_ppc package, for every command's ``--version``, and the
command-line convention every console script shares (docs/reliability.md, *Exit codes*).

Read from the package metadata (``version`` in each setup.py), so a command never disagrees
with what pip or colcon installed. The nodes answer ``--version`` in
:func:`ehs_runtime.lifecycle.run_nodes`; the console scripts of the tooling and bring-up
packages add it with :func:`add_version_argument` or :func:`command_parser`.
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
from collections.abc import Callable
from importlib.metadata import PackageNotFoundError, version
from typing import TypeVar

__all__ = [
    'EHS_PACKAGES',
    'EXIT_BROKEN_PIPE',
    'add_no_progress_argument',
    'add_version_argument',
    'command_parser',
    'package_version',
    'pipe_safe',
]

#: What a command returns when the reader of its output went away (``| head``): 128 + SIGPIPE,
#: as a shell reports a command the signal ended.
EXIT_BROKEN_PIPE = 141

_Main = TypeVar('_Main', bound=Callable[..., int])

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


def add_no_progress_argument(
    parser: argparse.ArgumentParser, what: str = 'progress lines'
) -> None:
    """``--no-progress`` (``args.no_progress``): the one flag that silences progress output;
    ``--quiet``, its old name in some commands, is still taken but not shown."""
    parser.add_argument('--no-progress', action='store_true', help=f'no {what}')
    parser.add_argument('--quiet', dest='no_progress', action='store_true', help=argparse.SUPPRESS)


def pipe_safe(main: _Main) -> _Main:
    """A console script's ``main`` that ends quietly with :data:`EXIT_BROKEN_PIPE` when the
    reader of its output closes the pipe (``ehs_offline --list | head -3``), as a command
    ended by SIGPIPE would, instead of a ``BrokenPipeError`` traceback."""

    @functools.wraps(main)
    def guarded(*args: object, **kwargs: object) -> int:
        try:
            return main(*args, **kwargs)
        except BrokenPipeError:
            # Python flushes stdout again at exit: point it at /dev/null so that is quiet too.
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            return EXIT_BROKEN_PIPE

    return guarded  # type: ignore[return-value]
