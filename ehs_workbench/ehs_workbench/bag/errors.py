# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Exception types of the bag modules (writer, reader, recovery, analysis)."""

from __future__ import annotations

from ehs_runtime.errors import EhsError

__all__ = ['BagError', 'BagExistsError', 'BagFormatError', 'BagStateError']


class BagError(EhsError):
    """Base class of every bag error."""


class BagExistsError(BagError, FileExistsError):
    """The bag folder to create exists already (bags are never overwritten)."""


class BagFormatError(BagError):
    """A file or folder is not a readable rosbag2 MCAP bag, or lacks what is needed."""


class BagStateError(BagError):
    """A writer call out of order: not open, already closed, or an unknown topic."""
