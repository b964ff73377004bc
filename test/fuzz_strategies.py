# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Hypothesis settings and strategies shared by the fuzz tests (``test_fuzz_*.py``).

Settings: :func:`fuzz` gives a test ``max_examples`` examples, no deadline, no example
database and derandomized draws, so a CI run is fast and draws the same inputs every time.
``EHS_FUZZ=thorough`` (bench runs) multiplies the examples by :data:`THOROUGH_FACTOR` and
draws fresh random inputs on every run (a failure prints the ``@reproduce_failure`` blob).

Strategies for the documents the decoders read:

- :data:`GARBAGE`: values a YAML file can hold that no field should take (NaN, ±inf,
  negative, zero, huge, an int beyond the float range, wrong types, huge strings, deep
  nesting);
- :func:`mutated`: a valid document with 1-3 mutations (a value replaced by garbage, a key
  deleted, an unknown key added, a value wrapped in a list);
- :func:`mutated_bytes`: bytes of a valid file truncated, bit-flipped, with random bytes
  inserted (non-UTF-8 included), or replaced by random bytes.

:func:`attempt` calls a decoder and returns its value or the typed error it raised.
"""

from __future__ import annotations

import copy
import math
import os
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

__all__ = [
    'GARBAGE',
    'THOROUGH',
    'THOROUGH_FACTOR',
    'attempt',
    'fuzz',
    'mutated',
    'mutated_bytes',
    'nested',
]

T = TypeVar('T')

#: ``EHS_FUZZ=thorough``: many more examples, fresh random draws each run.
THOROUGH = os.environ.get('EHS_FUZZ', '') == 'thorough'
THOROUGH_FACTOR = 50


def fuzz(max_examples: int) -> settings:
    """The settings of one fuzz test (see the module docstring)."""
    return settings(
        max_examples=max_examples * (THOROUGH_FACTOR if THOROUGH else 1),
        deadline=None,
        derandomize=not THOROUGH,
        database=None,
        print_blob=THOROUGH,
        suppress_health_check=[
            HealthCheck.too_slow,
            HealthCheck.data_too_large,
            HealthCheck.function_scoped_fixture,
        ],
    )


def nested(depth: int) -> Any:
    """A list nested ``depth`` deep (``[[[...]]]``)."""
    value: Any = []
    for _ in range(depth):
        value = [value]
    return value


#: Values no field should take, or only some: every kind of wrong a YAML file can hold.
GARBAGE = st.one_of(
    st.sampled_from(
        [
            math.nan,
            math.inf,
            -math.inf,
            -1,
            -1.0,
            0,
            0.0,
            1e308,
            -1e308,
            5e-324,
            10**400,
            -(10**400),
            2**31,
            2**63,
            True,
            False,
            None,
            '',
            '1.0e5',
            'nan',
            '.inf',
            'x' * 20_000,
            '\x00\x07\u2603',
            [],
            {},
            [1.0, 2.0],
            {'a': 1},
            nested(40),
        ]
    ),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.text(max_size=12),
    st.lists(st.floats(allow_nan=False, width=32), max_size=3),
)

_KEYS = st.one_of(st.text(max_size=8), st.integers(-3, 3), st.none(), st.booleans())


#: Mutations reach this deep into a document (the documents are shallower).
_DEPTH = 8


def _slots(doc: Any, depth: int = 0) -> Iterator[tuple[Any, Any]]:
    """Every ``(container, key)`` of a document of dicts and lists, depth first."""
    if depth > _DEPTH:
        return
    if isinstance(doc, dict):
        for key, value in doc.items():
            yield doc, key
            yield from _slots(value, depth + 1)
    elif isinstance(doc, list):
        for index, value in enumerate(doc):
            yield doc, index
            yield from _slots(value, depth + 1)


def _containers(doc: Any, depth: int = 0) -> Iterator[dict[Any, Any]]:
    """Every mapping of a document, depth first."""
    if depth > _DEPTH:
        return
    if isinstance(doc, dict):
        yield doc
        for value in doc.values():
            yield from _containers(value, depth + 1)
    elif isinstance(doc, list):
        for value in doc:
            yield from _containers(value, depth + 1)


@st.composite
def mutated(draw: st.DrawFn, doc: Any, max_mutations: int = 3) -> Any:
    """``doc`` (deep-copied) with 1 to ``max_mutations`` mutations (see the module docstring)."""
    out = copy.deepcopy(doc)
    for _ in range(draw(st.integers(1, max_mutations))):
        slots = list(_slots(out))
        action = draw(st.sampled_from(['replace', 'replace', 'delete', 'extra', 'wrap']))
        if action == 'extra' or not slots:
            target = draw(st.sampled_from(list(_containers(out)) or [out]))
            if isinstance(target, dict):
                target[draw(_KEYS)] = copy.deepcopy(draw(GARBAGE))
            continue
        container, key = draw(st.sampled_from(slots))
        if action == 'delete':
            if isinstance(container, dict):
                del container[key]
            else:
                container.pop(key)
        elif action == 'wrap':
            container[key] = [container[key]]
        else:
            container[key] = copy.deepcopy(draw(GARBAGE))
    return out


@st.composite
def mutated_bytes(draw: st.DrawFn, data: bytes) -> bytes:
    """``data`` truncated, bit-flipped, with bytes inserted or overwritten, or replaced."""
    action = draw(st.sampled_from(['truncate', 'flip', 'insert', 'overwrite', 'random']))
    if action == 'random' or not data:
        return draw(st.binary(max_size=max(64, min(len(data), 4096))))
    if action == 'truncate':
        return data[: draw(st.integers(0, len(data) - 1))]
    out = bytearray(data)
    if action == 'flip':
        for _ in range(draw(st.integers(1, 4))):
            at = draw(st.integers(0, len(out) - 1))
            out[at] ^= 1 << draw(st.integers(0, 7))
        return bytes(out)
    at = draw(st.integers(0, len(out)))
    chunk = draw(st.binary(min_size=1, max_size=16))
    if action == 'insert':
        out[at:at] = chunk
    else:
        out[at : at + len(chunk)] = chunk
    return bytes(out)


def attempt(
    call: Callable[..., T], *args: Any, errors: tuple[type[BaseException], ...]
) -> tuple[T | None, BaseException | None]:
    """``(call(*args), None)``, or ``(None, error)`` for one of ``errors`` (the typed errors
    a decoder may raise); any other exception propagates (the test fails)."""
    try:
        return call(*args), None
    except errors as exc:
        return None, exc
