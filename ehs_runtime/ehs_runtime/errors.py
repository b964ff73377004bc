# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Exception types shared by every ehs_ppc package."""

from __future__ import annotations

__all__ = ['ConfigError', 'EhsError', 'ParameterError']


class EhsError(Exception):
    """Base class of every ehs_ppc error."""


class ParameterError(EhsError, ValueError):
    """A parameter is missing, unknown, of the wrong type or out of range."""


class ConfigError(EhsError):
    """A configuration file cannot be found or read."""
