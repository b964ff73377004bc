# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The batched closed-loop engine: many runs stepped by compiled kernels in one process.

The kernels are compiled by numba with ``cache=True``. numba's cache does not notice a change
in a function that a cached one calls from another file (numba issue #1833: the caller's
cache keeps the old callee), and the kernels of this package call each other across its
files. So on import this package compares a digest of its own sources with the one its cache
was made from and, when they differ, drops the cached machine code (it is compiled again on
first use, a few seconds).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

_STAMP = 'ehs_batch_sources.sha256'


def drop_stale_cache(folder: Path) -> bool:
    """Drop numba's cached code in ``folder/__pycache__`` unless it was made from the
    ``folder/*.py`` there now; returns whether it dropped (or found nothing to keep)."""
    digest = hashlib.sha256()
    for path in sorted(folder.glob('*.py')):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    cache = folder / '__pycache__'
    stamp = cache / _STAMP
    try:
        if stamp.is_file() and stamp.read_text(encoding='ascii') == digest.hexdigest():
            return False
        for stale in [*cache.glob('*.nbi'), *cache.glob('*.nbc')]:
            stale.unlink(missing_ok=True)
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest.hexdigest(), encoding='ascii')
    except OSError:  # a read-only install: numba caches elsewhere, or not at all
        return False
    return True


drop_stale_cache(Path(__file__).resolve().parent)
