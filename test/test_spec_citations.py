# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Every specification citation resolves inside the repository (docs/spec.md).

- No file cites a document outside the repository (the project's former external spec, a
  shared folder, the style notes): a reader must find every reference here.
- Every ``docs/<name>.md §N`` cited anywhere is a numbered heading of that document.
- Every entry of the equation table (docs/spec.md §8) names an importable object and an
  existing test function, and the table covers every equation the package code cites.
"""

from __future__ import annotations

import importlib
import re
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SPEC_MD = REPO / 'docs' / 'spec.md'
TEXT_SUFFIXES = {'.py', '.md', '.yaml', '.yml', '.xml', '.cfg', '.toml', '.txt', '.sh', '.rst'}

# Built from pieces so that this file does not match its own patterns.
_OUTSIDE = (
    re.compile(r'\b' + 'SP' + r'EC\b'),  # the former external spec, in any form
    re.compile(re.escape('../' + 'shared')),
    re.compile(re.escape('/work/' + 'shared')),
    re.compile(re.escape('ST' + 'YLE.md')),
    re.compile(re.escape('ppc_ehs_' + 'paper')),
)
_SECTION = re.compile(r'§(\d+(?:\.\d+)*)')
_HEADING = re.compile(r'^#{2,4} (\d+(?:\.\d+)*)\.? ', re.MULTILINE)
_OBJECT = re.compile(r'^([a-z_][\w.]*):([A-Za-z_][\w.]*)$')
_TEST = re.compile(r'^([\w/.-]+\.py)::(test_\w+)$')
_EQ_CITATION = re.compile(r'\beqs? (\d+(?:\s*[-–]\s*\d+)?(?:,\s*\d+(?:\s*[-–]\s*\d+)?)*)')


def _repo_files() -> list[Path]:
    out = subprocess.run(
        ['git', 'ls-files', '--cached', '--others', '--exclude-standard', '-z'],
        cwd=REPO,
        check=True,
        capture_output=True,
    ).stdout.decode()
    paths = (REPO / name for name in out.split('\0') if name)
    return sorted(p for p in paths if p.suffix in TEXT_SUFFIXES and p.is_file())


def _read(path: Path) -> str:
    return path.read_text(encoding='utf-8', errors='replace')


def _spec_sections() -> set[str]:
    return set(_HEADING.findall(_read(SPEC_MD)))


def _section(number: str) -> str:
    """The text of docs/spec.md from heading ``number`` to the next heading of its level."""
    text = _read(SPEC_MD)
    start = re.search(rf'^## {re.escape(number)}\. .*$', text, re.MULTILINE)
    assert start, f'docs/spec.md has no section {number}'
    end = re.search(r'^## \d+\. ', text[start.end() :], re.MULTILINE)
    return text[start.end() : start.end() + end.start()] if end else text[start.end() :]


def _table_rows() -> list[list[str]]:
    rows = []
    for line in _section('8').splitlines():
        cells = [c.strip() for c in line.strip().strip('|').split('|')]
        if not line.startswith('|') or set(cells[0]) <= {'-', ' '} or cells[0] == 'equation':
            continue
        rows.append(cells)
    return rows


def _numbers(citation: str) -> set[int]:
    """Equation numbers of ``'43, 47'`` or ``'37-38'``; a range gives its end points."""
    out: set[int] = set()
    for part in citation.split(','):
        ends = [int(n) for n in re.findall(r'\d+', part)]
        out.update(ends)
    return out


def _table_equations() -> set[int]:
    covered: set[int] = set()
    for cells in _table_rows():
        for match in _EQ_CITATION.finditer(cells[0]):
            for part in match.group(1).split(','):
                ends = [int(n) for n in re.findall(r'\d+', part)]
                covered.update(range(ends[0], ends[-1] + 1))
    return covered


def test_spec_exists_with_numbered_sections():
    sections = _spec_sections()
    assert {'1', '2', '3', '4', '5', '6', '7', '8'} <= sections


def test_no_citation_points_outside_the_repository():
    bad = []
    for path in _repo_files():
        for lineno, line in enumerate(_read(path).splitlines(), 1):
            if any(p.search(line) for p in _OUTSIDE):
                bad.append(f'{path.relative_to(REPO)}:{lineno}: {line.strip()}')
    assert not bad, 'citations of files outside the repository:\n' + '\n'.join(bad)


_CITED_DOC = re.compile(r'docs/(\w+)\.md\W{0,3}$')
_LIST_SEPARATOR = re.compile(r'[\s,;–-]*(?:and|or|to)?[\s,;–-]*')


def _doc_sections(name: str) -> set[str] | None:
    path = REPO / 'docs' / f'{name}.md'
    return set(_HEADING.findall(_read(path))) if path.is_file() else None


def _citations(path: Path) -> list[tuple[int, str, str | None]]:
    """``(line, section, cited doc)`` of every ``§N`` of ``path``; the doc is the
    ``docs/<name>.md`` written just before the ``§`` (on the same or the previous line)."""
    out: list[tuple[int, str, str | None]] = []
    previous = ''
    for lineno, line in enumerate(_read(path).splitlines(), 1):
        end, last = 0, None
        for match in _SECTION.finditer(line):
            between = line[end : match.start()]
            before = line[: match.start()]
            if not before.strip():
                before = previous
            found = _CITED_DOC.search(before.rstrip()[-40:] + ' ')
            doc = found.group(1) if found else None
            if doc is None and last is not None and _LIST_SEPARATOR.fullmatch(between):
                doc = last  # a list after one file name cites that file throughout
            out.append((lineno, match.group(1), doc))
            end, last = match.end(), doc
        previous = line
    return out


def test_every_cited_section_is_a_heading_of_the_cited_document():
    """``docs/<name>.md §N`` cites a numbered heading of that document (docs/spec.md most)."""
    bad = []
    for path in _repo_files():
        own = path.stem if path.parent == REPO / 'docs' else None
        for lineno, number, doc in _citations(path):
            sections = _doc_sections(doc or own or 'spec')
            if sections is None or number not in sections:
                bad.append(f'{path.relative_to(REPO)}:{lineno}: docs/{doc or own}.md §{number}')
    assert not bad, 'sections cited but not in the cited document:\n' + '\n'.join(bad)


def test_section_citations_name_the_document():
    """Outside a document's own text, a citation names its file: ``docs/spec.md §N``."""
    bad = []
    for path in _repo_files():
        if path.parent == REPO / 'docs':
            continue
        for lineno, number, doc in _citations(path):
            if doc is None:
                bad.append(f'{path.relative_to(REPO)}:{lineno}: §{number}')
    assert not bad, '§ without the document it cites:\n' + '\n'.join(bad)


def test_equation_table_is_not_empty():
    rows = _table_rows()
    assert len(rows) >= 30
    assert all(len(cells) == 4 for cells in rows), rows


@pytest.mark.parametrize('row', _table_rows(), ids=lambda cells: cells[0])
def test_equation_table_entry_names_real_code_and_a_real_test(row):
    equation, _what, code, tests = row
    objects = re.findall(r'`([^`]+)`', code)
    test_ids = re.findall(r'`([^`]+)`', tests)
    assert objects, f'{equation}: no code named'
    assert test_ids, f'{equation}: no test named'
    for name in objects:
        match = _OBJECT.match(name)
        assert match, f'{equation}: {name!r} is not module:object'
        target = importlib.import_module(match.group(1))
        for attr in match.group(2).split('.'):
            target = getattr(target, attr)
    for name in test_ids:
        match = _TEST.match(name)
        assert match, f'{equation}: {name!r} is not path::test_function'
        path = REPO / match.group(1)
        assert path.is_file(), f'{equation}: no test file {match.group(1)}'
        assert re.search(rf'^def {match.group(2)}\(', _read(path), re.MULTILINE), (
            f'{equation}: no {match.group(2)} in {match.group(1)}'
        )


def test_equation_table_covers_every_equation_the_package_code_cites():
    covered = _table_equations()
    cited: dict[int, str] = {}
    for path in _repo_files():
        rel = path.relative_to(REPO)
        if not rel.parts[0].startswith('ehs_') or 'test' in rel.parts:
            continue
        for match in _EQ_CITATION.finditer(_read(path)):
            for number in _numbers(match.group(1)):
                cited.setdefault(number, str(rel))
    missing = {n: where for n, where in cited.items() if n not in covered}
    assert not missing, f'equations cited in code but not in docs/spec.md §8: {missing}'
