# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Checks of user-supplied numbers shared by the planner modules (not public API)."""

from __future__ import annotations

import math
from typing import Any

from ehs_plant.errors import ParameterError

__all__ = ['as_finite']


def as_finite(name: str, value: Any) -> float:
    """``value`` as a finite float, or a ParameterError naming ``name``.

    ``bool`` is rejected (it is an ``int`` in Python but never a meant number), and a string
    gets a hint: PyYAML reads ``1e5`` (no dot, no exponent sign) as a string.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        hint = ''
        if isinstance(value, str):
            hint = ' (in YAML write floats with a dot and a signed exponent, e.g. 1.0e+5)'
        raise ParameterError(f'{name} must be a number, got {value!r}{hint}')
    out = float(value)
    if not math.isfinite(out):
        raise ParameterError(f'{name} must be finite, got {value!r}')
    return out
