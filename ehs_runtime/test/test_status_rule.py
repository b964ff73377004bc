# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The one status rule of every node (:class:`ehs_runtime.diagnostics.StatusRule`):
anomalies declared by reported key, errors counted since the previous report."""

from __future__ import annotations

import pytest

pytest.importorskip('rclpy')

from ehs_runtime.diagnostics import ERROR, OK, WARN, StatusRule


def test_declared_anomalies_come_from_the_reported_values_in_their_declared_order():
    rule = StatusRule(
        '{new} samples lost', anomalies={'stale_inputs': 'stale inputs', 'gaps': 'sample gaps'}
    )
    quiet = rule.report({'stale_inputs': 0}, 'running')  # 'gaps' absent: counts 0
    assert (quiet.level, quiet.message) == (OK, 'running')
    warn = rule.report({'gaps': 1, 'stale_inputs': 2}, 'running', anomalies=((3, 'overruns'),))
    assert warn.level == WARN
    assert warn.message == 'running; 2 stale inputs, 1 sample gaps, 3 overruns'


def test_errors_are_the_ones_new_since_the_previous_report_with_the_rules_message():
    rule = StatusRule('{new} samples lost', anomalies={'gaps': 'sample gaps'})
    first = rule.report({'gaps': 1}, 'running', errors=4)
    assert (first.level, first.message) == (ERROR, '4 samples lost; 1 sample gaps')
    second = rule.report({'gaps': 1}, 'running', errors=4)  # none new
    assert (second.level, second.message) == (WARN, 'running; 1 sample gaps')
    third = rule.report({}, 'running', errors=6, error_message='{new} late')  # per report
    assert (third.level, third.message) == (ERROR, '2 late')
    fault = rule.report({}, 'running', fault='encoder lost')
    assert (fault.level, fault.message) == (ERROR, 'encoder lost')
