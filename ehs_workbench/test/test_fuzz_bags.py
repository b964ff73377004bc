# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Fuzzed bag readers: :func:`load_run`, :func:`read_metadata`, :func:`salvage`/:func:`recover`.

A short offline bag (case 1, 0.2 s, zstd-compressed chunks and uncompressed ones) damaged:
its ``.mcap`` truncated, bit-flipped, with bytes inserted or overwritten, or replaced by
random bytes; its ``metadata.yaml`` as damaged bytes and as a mutated document (NaN, inf,
wrong types, missing and unknown keys, deep nesting; ``custom_data`` entries of the wrong
type, a scenario text or params text of garbage). Only a bag error may come out, in one line,
and nothing is made up:

- ``load_run`` raises :class:`BagFormatError`, or every sample of the run it returns is a
  sample of the undamaged run (same time, same values);
- ``salvage`` keeps only messages of the undamaged file, ``recover`` writes them into a bag
  that reads back (or raises a :class:`BagError`).

``EHS_FUZZ=thorough`` runs many more examples.
"""

from __future__ import annotations

import itertools
import math
import shutil
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from fuzz_strategies import attempt, fuzz, mutated, mutated_bytes
from hypothesis import given
from hypothesis import strategies as st

from ehs_workbench.bag.errors import BagError, BagFormatError
from ehs_workbench.bag.offline import write_offline_bag
from ehs_workbench.bag.reader import read_metadata, read_topics
from ehs_workbench.bag.recover import recover, salvage
from ehs_workbench.bag.run import BagRun, load_run
from ehs_workbench.offline import run_offline
from ehs_workbench.scenario import load_scenario

COMPRESSIONS = ('zstd', 'none')


@pytest.fixture(scope='module')
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    scenario = replace(load_scenario('case1'), duration=0.2)
    record = run_offline(scenario, 'proposed')
    folder = tmp_path_factory.mktemp('fuzz_bags')
    out = {}
    for compression in COMPRESSIONS:
        out[compression] = folder / f'case1_proposed_{compression}'
        write_offline_bag(record, scenario, out[compression], compression=compression)
    return out


@pytest.fixture(scope='module')
def originals(bags: dict[str, Path]) -> dict[str, BagRun]:
    return {c: load_run(path) for c, path in bags.items()}


@pytest.fixture(scope='module')
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp('fuzz_work')


_COUNTER = itertools.count()


def _copy(bag: Path, work: Path) -> Path:
    target = work / f'bag{next(_COUNTER)}'
    shutil.copytree(bag, target)
    return target


#: What the controller named in custom_data decides (the reference it tracks): compared
#: only through the topics it is made of.
_BY_CONTROLLER = {'x1d', 'x1d_dot', 'x1d_ddot'}


def _rows(run: BagRun) -> dict[float, tuple[Any, ...]]:
    names = sorted(set(run.signals) - _BY_CONTROLLER)
    columns = [run.signals[n] for n in names]
    return {
        float(t): tuple('nan' if math.isnan(c[i]) else float(c[i]) for c in columns)
        for i, t in enumerate(run.signals['t'])
    }


def _load_run_made_nothing_up(path: Path, original: BagRun) -> None:
    run, error = attempt(load_run, path, errors=(BagFormatError,))
    if run is None:
        assert '\n' not in str(error), error
        return
    good = _rows(original)
    names = sorted(set(run.signals) - _BY_CONTROLLER)
    for t, row in _rows(run).items():
        expected = good.get(t)
        differ = [n for n, a, b in zip(names, row, expected or row, strict=True) if a != b]
        assert expected is not None, f'a sample at t = {t} s the undamaged bag does not hold'
        assert not differ, f'at t = {t} s {", ".join(differ)} differ from the undamaged bag'
    assert math.isfinite(run.scenario.duration)
    assert run.scenario.duration > 0.0
    assert isinstance(run.custom_data, dict)
    assert all(isinstance(k, str) and isinstance(v, str) for k, v in run.custom_data.items())


def _mcap(bag: Path) -> Path:
    return next(bag.glob('*.mcap'))


@fuzz(25)
@given(st.sampled_from(COMPRESSIONS), st.data())
def test_a_damaged_mcap_file_is_refused_or_read_without_invention(
    bags: dict[str, Path], originals: dict[str, BagRun], work: Path, compression: str, data
):
    bag = _copy(bags[compression], work)
    mcap = _mcap(bag)
    mcap.write_bytes(data.draw(mutated_bytes(mcap.read_bytes())))
    _load_run_made_nothing_up(bag, originals[compression])
    shutil.rmtree(bag)


@fuzz(60)
@given(st.sampled_from(COMPRESSIONS), st.data())
def test_damaged_metadata_bytes_are_refused_or_read_without_invention(
    bags: dict[str, Path], originals: dict[str, BagRun], work: Path, compression: str, data
):
    bag = _copy(bags[compression], work)
    meta = bag / 'metadata.yaml'
    meta.write_bytes(data.draw(mutated_bytes(meta.read_bytes())))
    try:
        assert isinstance(read_metadata(bag), dict)
    except BagFormatError:
        pass
    _load_run_made_nothing_up(bag, originals[compression])
    shutil.rmtree(bag)


def _metadata_doc(bag: Path) -> dict[str, Any]:
    doc = yaml.safe_load((bag / 'metadata.yaml').read_text(encoding='utf-8'))
    info = doc['rosbag2_bagfile_information']
    custom = info['custom_data']
    # The texts stored in custom_data as documents, so that their values get mutated too.
    custom['scenario_yaml'] = yaml.safe_load(custom['scenario_yaml'])
    custom['params'] = yaml.safe_load(custom['params'])
    return doc


def _as_text(doc: dict[str, Any]) -> dict[str, Any]:
    """The mutated documents inside custom_data back to YAML text (when still mappings)."""
    info = doc.get('rosbag2_bagfile_information')
    custom = info.get('custom_data') if isinstance(info, dict) else None
    if isinstance(custom, dict):
        for key in ('scenario_yaml', 'params'):
            if isinstance(custom.get(key), dict):
                custom[key] = yaml.safe_dump(custom[key], sort_keys=False)
    return doc


@fuzz(25)
@given(st.sampled_from(COMPRESSIONS), st.data())
def test_a_mutated_metadata_document_is_refused_or_read_without_invention(
    bags: dict[str, Path], originals: dict[str, BagRun], work: Path, compression: str, data
):
    bag = _copy(bags[compression], work)
    doc = _as_text(data.draw(mutated(_metadata_doc(bag), max_mutations=4)))
    (bag / 'metadata.yaml').write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')
    _load_run_made_nothing_up(bag, originals[compression])
    shutil.rmtree(bag)


@pytest.fixture(scope='module')
def original_messages(bags: dict[str, Path]) -> dict[str, set[tuple[str, int, bytes]]]:
    out = {}
    for compression, bag in bags.items():
        found = salvage(bag)
        assert found.complete
        out[compression] = {
            (found.channels[c].topic, t, bytes(d)) for c, t, _p, d in found.messages
        }
    return out


@fuzz(40)
@given(st.sampled_from(COMPRESSIONS), st.data())
def test_salvage_and_recover_of_a_damaged_mcap_keep_only_real_messages(
    bags: dict[str, Path],
    original_messages: dict[str, set[tuple[str, int, bytes]]],
    work: Path,
    compression: str,
    data,
):
    bag = _copy(bags[compression], work)
    (bag / 'metadata.yaml').unlink()
    mcap = _mcap(bag)
    mcap.write_bytes(data.draw(mutated_bytes(mcap.read_bytes())))
    target = work / f'{bag.name}_recovered'
    result, error = attempt(recover, bag, target, errors=(BagError,))
    if result is None:
        assert '\n' not in str(error), error
        shutil.rmtree(bag)
        shutil.rmtree(target, ignore_errors=True)
        return
    found, info = result
    real = original_messages[compression]
    for channel_id, log_time, _pub, payload in found.messages:
        channel = found.channels.get(channel_id)
        if channel is not None and channel.schema_id in found.schemas:
            assert (channel.topic, log_time, bytes(payload)) in real
    assert info['message_count'] <= len(real)
    try:
        read_topics(target)
    except BagFormatError:
        pass
    shutil.rmtree(bag)
    shutil.rmtree(target)


@fuzz(60)
@given(st.binary(max_size=2048))
def test_random_bytes_as_a_bag_are_refused(work: Path, data: bytes):
    bag = work / f'random{next(_COUNTER)}'
    bag.mkdir()
    (bag / 'random_0.mcap').write_bytes(data)
    with pytest.raises(BagFormatError):
        load_run(bag)
    (bag / 'metadata.yaml').write_bytes(data)
    with pytest.raises(BagFormatError):
        load_run(bag)
    try:
        found = salvage(bag)
    except BagFormatError:
        pass
    else:
        assert not found.messages
    shutil.rmtree(bag)


def test_the_undamaged_bags_load(originals: dict[str, BagRun]):
    for run in originals.values():
        assert len(run.signals['t']) == 200
        assert run.samples_missing == 0
        assert np.all(np.isfinite(run.signals['u']))
