# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Every Python example of the package README runs as written."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parent.parent / 'README.md'


def test_readme_examples_run():
    blocks = re.findall(r'```python\n(.*?)```', README.read_text(encoding='utf-8'), re.S)
    assert blocks
    for block in blocks:
        exec(compile(block, str(README), 'exec'), {})
