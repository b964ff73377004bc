# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The examples in the module docstrings run, so the documentation cannot drift."""

from __future__ import annotations

import doctest
import importlib

import pytest


@pytest.mark.parametrize(
    'name',
    ['ehs_planner.capability', 'ehs_planner.planner', 'ehs_planner.references'],
)
def test_docstring_examples_run(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.failed == 0
