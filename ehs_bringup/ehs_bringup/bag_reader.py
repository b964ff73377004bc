# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Read ehs_ppc bags back (rosbags, Jazzy typestore) into per-sample arrays.

:func:`load_run` turns one bag into a :class:`BagRun`: the signals of
:data:`ehs_bringup.offline.RUN_FIELDS` (plus the planner output ``planned``), aligned by
header stamp on the samples that hold an encoder reading, both references and a valve
command, exactly as the launcher's monitor aligns them; the scenario (rebuilt from the YAML
text stored in the bag, so a user scenario needs no file); the controller; and the last
counters the nodes reported on ``/diagnostics``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ehs_bringup.bag_errors import BagFormatError
from ehs_bringup.bag_format import METADATA_FILE, NAMESPACE, plant_parameters, resolve, typestore
from ehs_bringup.scenario import Scenario, load_scenario
from ehs_bringup.setup_loop import paper_rho, variant
from ehs_controller.params import load_controller_params
from ehs_plant.errors import EhsError
from ehs_plant.timebase import NS_PER_S

__all__ = [
    'COUNTER_KEYS',
    'BagRun',
    'bag_mcap_file',
    'find_bags',
    'iter_messages',
    'load_run',
    'read_metadata',
]

#: Diagnostics keys the analysis reports, as ``{diagnostics key: result key}``.
COUNTER_KEYS = {
    'funnel_violations': 'funnel_violations',
    'sqrt_clamps': 'plant_sqrt_clamps',
    'valve_saturations': 'valve_saturations',
}


def bag_mcap_file(path: str | Path) -> Path:
    """The MCAP file of a bag folder (or the file itself)."""
    path = Path(path)
    if path.is_file():
        return path
    files = sorted(path.glob('*.mcap'))
    if not files:
        raise BagFormatError(f'{path}: no .mcap file (not a rosbag2 MCAP bag)')
    return files[0]


def find_bags(paths: Iterable[str | Path]) -> list[Path]:
    """Bag folders named by ``paths``: bags themselves, or folders holding bags.

    A bag is a folder with an ``.mcap`` file; a folder without one is searched one level
    down (``ehs_analyze bags/`` reads every bag in ``bags/``).
    """
    out: list[Path] = []
    for raw in paths:
        path = Path(raw)
        if not path.exists():
            raise BagFormatError(f'{path}: no such bag or folder')
        if path.is_file() or any(path.glob('*.mcap')):
            found = [path]
        else:
            found = sorted(p for p in path.iterdir() if p.is_dir() and any(p.glob('*.mcap')))
            if not found:
                raise BagFormatError(f'{path}: no bag here (no .mcap file in it or below it)')
        for bag in found:
            if bag not in out:
                out.append(bag)
    return out


def read_metadata(path: str | Path) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` of a bag folder's ``metadata.yaml``."""
    meta = Path(path) / METADATA_FILE
    if not meta.is_file():
        raise BagFormatError(
            f'{path}: no {METADATA_FILE} (the recording did not finish; '
            f'run `ehs_bag_recover {path}` to salvage it)'
        )
    try:
        data = yaml.safe_load(meta.read_text(encoding='utf-8'))
        return dict(data['rosbag2_bagfile_information'])
    except (yaml.YAMLError, KeyError, TypeError) as exc:
        raise BagFormatError(f'{meta}: not a rosbag2 metadata file ({exc})') from None


def iter_messages(
    path: str | Path, topics: Sequence[str] | None = None
) -> Iterator[tuple[str, str, int, Any]]:
    """``(topic, type, log time [ns], message)`` of a bag in log-time order (rosbags).

    ``topics`` restricts the topics read (absolute names); messages are deserialized with
    the rosbags Jazzy typestore.
    """
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError

    store = typestore()
    try:
        with Reader(Path(path)) as reader:
            conns = [c for c in reader.connections if topics is None or c.topic in topics]
            for conn, t_ns, raw in reader.messages(connections=conns):
                yield conn.topic, conn.msgtype, t_ns, store.deserialize_cdr(raw, conn.msgtype)
    except (ReaderError, FileNotFoundError) as exc:
        raise BagFormatError(f'{path}: {exc}') from None


@dataclass
class BagRun:
    """One recorded run, ready for metrics and figures.

    Attributes
    ----------
    path : the bag folder.
    scenario : the scenario that was run (from the bag's ``custom_data``).
    controller : 'proposed', 'deso_bc' or 'seso_bc'.
    signals : per-sample arrays on the aligned stamps (``t`` [s] first; see the module
        docstring); a signal whose topic was not recorded is NaN.
    counters : last values reported on ``/diagnostics`` (see :data:`COUNTER_KEYS`).
    custom_data : the bag's ``custom_data``.
    topic_counts : messages per topic in the bag.
    samples_missing : scenario samples with no aligned record.
    """

    path: Path
    scenario: Scenario
    controller: str
    signals: dict[str, np.ndarray]
    counters: dict[str, int] = field(default_factory=dict)
    custom_data: dict[str, str] = field(default_factory=dict)
    topic_counts: dict[str, int] = field(default_factory=dict)
    samples_missing: int = 0


def _scenario_of(custom: dict[str, str], path: Path) -> Scenario:
    """The scenario of a bag: its stored YAML text (else the built-in of that name), with
    the run length the plant really ran (``ehs_launch --duration`` overrides the file's)."""
    text = custom.get('scenario_yaml', '')
    source = custom.get('scenario_file', '') or f'{path}:custom_data'
    if text:
        try:
            data = yaml.safe_load(text)
            scenario = Scenario.from_mapping(data['scenario'], source=source)
        except (yaml.YAMLError, KeyError, TypeError) as exc:
            raise BagFormatError(f'{path}: custom_data scenario_yaml is invalid ({exc})') from None
        except EhsError as exc:
            raise BagFormatError(f'{path}: custom_data scenario_yaml: {exc}') from None
    else:
        name = custom.get('scenario', '')
        if not name:
            raise BagFormatError(f'{path}: custom_data names no scenario')
        try:
            scenario = load_scenario(name)
        except EhsError as exc:
            raise BagFormatError(f'{path}: scenario {name!r} of the bag: {exc}') from None
    duration = _plant_duration(custom.get('params', ''))
    if duration and duration != scenario.duration:
        scenario = replace(scenario, duration=duration)
    return scenario


def _plant_duration(params_yaml: str) -> float | None:
    """``duration`` of the plant node in a ``--params-file`` text (None if absent)."""
    value = plant_parameters(params_yaml).get('duration')
    return float(value) if isinstance(value, (int, float)) and value > 0 else None


def _stamp_ns(msg: Any) -> int:
    stamp = msg.header.stamp
    return stamp.sec * NS_PER_S + stamp.nanosec


def _named(msg: Any, names: Sequence[str], attr: str = 'position') -> tuple[float, ...]:
    values = list(getattr(msg, attr))
    index = {n: i for i, n in enumerate(msg.name)}
    return tuple(
        float(values[index[n]]) if n in index and index[n] < len(values) else math.nan
        for n in names
    )


def _effort(msg: Any) -> float:
    effort = list(msg.effort)
    if msg.name:
        names = list(msg.name)
        if 'servo_valve' in names and names.index('servo_valve') < len(effort):
            return float(effort[names.index('servo_valve')])
        return math.nan
    return float(effort[0]) if effort else math.nan


def _point(msg: Any) -> tuple[float, float, float]:
    if not msg.points:
        return math.nan, math.nan, math.nan
    p = msg.points[0]

    def first(values: Any) -> float:
        return float(values[0]) if len(values) else math.nan

    return first(p.positions), first(p.velocities), first(p.accelerations)


def load_run(path: str | Path, namespace: str = NAMESPACE) -> BagRun:
    """Read one bag into a :class:`BagRun` (raises :class:`BagFormatError`)."""
    path = Path(path)
    meta = read_metadata(path)
    custom = dict(meta.get('custom_data') or {})
    scenario = _scenario_of(custom, path)
    controller = custom.get('controller', '')
    try:
        tracks_planned = variant(controller).tracks == 'planned'
    except EhsError as exc:
        raise BagFormatError(f'{path}: custom_data controller: {exc}') from None

    names = {
        key: resolve(key, namespace)
        for key in (
            'encoder',
            'reference/raw',
            'reference/planned',
            'valve/command',
            'valve/applied',
            'estimate',
            'sim/truth',
        )
    }
    by_topic = {v: k for k, v in names.items()}
    series: dict[str, dict[int, Any]] = {key: {} for key in names}
    counters: dict[str, int] = {}
    diag = resolve('/diagnostics', namespace)
    wanted = [*names.values(), diag]
    for topic, _msgtype, _t, msg in iter_messages(path, wanted):
        if topic == diag:
            for status in msg.status:
                for kv in status.values:
                    if kv.key in COUNTER_KEYS:
                        try:
                            counters[COUNTER_KEYS[kv.key]] = int(float(kv.value))
                        except ValueError:
                            continue
            continue
        key = by_topic[topic]
        if key == 'encoder':
            value: Any = float(msg.position[0]) if len(msg.position) else math.nan
        elif key in ('reference/raw', 'reference/planned'):
            value = _point(msg)
        elif key in ('valve/command', 'valve/applied'):
            value = _effort(msg)
        elif key == 'estimate':
            value = _named(msg, ('x1', 'x3', 'x2_hat', 'd1_hat', 'x3_hat', 'd2_hat'))
        else:
            value = _named(msg, ('x1', 'x2', 'x3', 'd1', 'd2'))
        series[key][_stamp_ns(msg)] = value

    tracked = series['reference/planned'] if tracks_planned else series['reference/raw']
    stamps = sorted(
        set(series['encoder'])
        & set(series['reference/raw'])
        & set(tracked)
        & set(series['valve/command'])
    )
    if not stamps:
        raise BagFormatError(
            f'{path}: no sample holds encoder, references and valve/command together'
        )
    signals = _signals(stamps, series, tracked)
    counts = {
        t['topic_metadata']['name']: int(t['message_count'])
        for t in meta.get('topics_with_message_count', [])
    }
    return BagRun(
        path=path,
        scenario=scenario,
        controller=controller,
        signals=signals,
        counters=counters,
        custom_data=custom,
        topic_counts=counts,
        samples_missing=scenario.samples - len(stamps),
    )


def _signals(
    stamps: list[int], series: dict[str, dict[int, Any]], tracked: dict[int, Any]
) -> dict[str, np.ndarray]:
    nan3 = (math.nan, math.nan, math.nan)
    nan5 = (math.nan,) * 5
    nan6 = (math.nan,) * 6
    raw = [series['reference/raw'][s] for s in stamps]
    trk = [tracked[s] for s in stamps]
    planned = [series['reference/planned'].get(s, nan3) for s in stamps]
    truth = [series['sim/truth'].get(s, nan5) for s in stamps]
    est = [series['estimate'].get(s, nan6) for s in stamps]
    applied = series['valve/applied']

    def col(rows: list[tuple[float, ...]], i: int) -> np.ndarray:
        return np.array([row[i] for row in rows], dtype=float)

    # t exactly as ehs_plant.timebase.sample_time computes it: (k·T) / 1e9.
    t = np.array([s / NS_PER_S for s in stamps], dtype=float)
    rho_of_t = paper_rho(load_controller_params('proposed'))
    return {
        't': t,
        'x1': np.array([series['encoder'][s] for s in stamps], dtype=float),
        'x2': col(truth, 1),
        'x3': col(truth, 2),
        'd1': col(truth, 3),
        'd2': col(truth, 4),
        'r': col(raw, 0),
        'r_dot': col(raw, 1),
        'x1d': col(trk, 0),
        'x1d_dot': col(trk, 1),
        'x1d_ddot': col(trk, 2),
        'x3_meas': col(est, 1),
        'x2_hat': col(est, 2),
        'd1_hat': col(est, 3),
        'x3_hat': col(est, 4),
        'd2_hat': col(est, 5),
        'u': np.array([series['valve/command'][s] for s in stamps], dtype=float),
        'u_applied': np.array([applied.get(s, math.nan) for s in stamps], dtype=float),
        'rho_paper': np.array([rho_of_t(ti) for ti in t], dtype=float),
        'planned': col(planned, 0),
    }
