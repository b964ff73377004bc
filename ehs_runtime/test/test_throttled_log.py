# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""ThrottledLog: at most one message per period on the steady clock; the next one that goes
through counts the suppressed ones."""

from __future__ import annotations

import pytest

from ehs_runtime import throttled_log
from ehs_runtime.throttled_log import ThrottledLog


class RecordingLogger:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def info(self, message: str) -> None:
        self.lines.append(('info', message))

    def warning(self, message: str) -> None:
        self.lines.append(('warning', message))

    def error(self, message: str) -> None:
        self.lines.append(('error', message))


def test_one_message_per_period_and_the_count_of_the_rest(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    now = [100.0]
    monkeypatch.setattr(throttled_log.time, 'monotonic', lambda: now[0])
    logger = RecordingLogger()
    log = ThrottledLog(logger, period=1.0)
    for i in range(1000):  # 1000 samples of 1 ms: 0.999 s
        log.error(f'sample {i} incomplete')
        now[0] += 0.001
    assert logger.lines == [('error', 'sample 0 incomplete')]
    assert log.suppressed == 999
    now[0] = 101.0 + 1e-9  # the period has passed
    log.warning('sample 1000 incomplete')
    assert logger.lines[-1] == (
        'warning',
        'sample 1000 incomplete (999 more suppressed since the previous message)',
    )
    assert log.suppressed == 0
    log.info('at once again')
    assert len(logger.lines) == 2  # suppressed: within the period


def test_period_must_be_positive() -> None:
    with pytest.raises(ValueError, match='period must be > 0'):
        ThrottledLog(RecordingLogger(), period=0.0)
