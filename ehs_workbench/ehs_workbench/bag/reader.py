# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Read ehs_ppc bags back into per-sample arrays (no ROS needed).

:func:`load_run` turns one bag into a :class:`BagRun`: the signals of
:data:`ehs_workbench.offline.RUN_FIELDS` (plus the planner output ``planned``) on the samples
that hold an encoder reading, both references and a valve command, aligned by header stamp
as the launcher's monitor aligns them (:func:`ehs_runtime.timebase.aligned_stamps`); the
scenario (rebuilt from the YAML text stored in the bag, so a user scenario needs no file);
the controller; and the last counters the nodes reported on ``/diagnostics``.

rosbags reads the MCAP file; the loop topics are decoded with the nodes' own CDR readers
(:mod:`ehs_runtime.wire`, ~3x faster than deserializing them with rosbags), and
``/diagnostics`` with the rosbags Jazzy typestore.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ehs_controller.params import load_controller_params
from ehs_runtime import contract, wire
from ehs_runtime.errors import EhsError
from ehs_runtime.timebase import aligned_stamps, stamp_time
from ehs_workbench.bag.errors import BagFormatError
from ehs_workbench.bag.format import METADATA_FILE, plant_parameters, typestore
from ehs_workbench.scenario import Scenario, load_scenario
from ehs_workbench.setup_loop import paper_rho, variant

__all__ = [
    'COUNTER_KEYS',
    'BagRun',
    'bag_mcap_file',
    'find_bags',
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
        if path.is_file() and path.suffix != '.mcap':
            raise BagFormatError(f'{path}: a file, not a bag (a bag is a folder with .mcap)')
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


def _raw_messages(path: Path, topics: Sequence[str]) -> Iterator[tuple[str, str, bytes]]:
    """``(topic, type, CDR bytes)`` of ``topics`` (absolute names) in log-time order."""
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError

    try:
        with Reader(path) as reader:
            conns = [c for c in reader.connections if c.topic in topics]
            for conn, _t, raw in reader.messages(connections=conns):
                yield conn.topic, conn.msgtype, raw
    except FileNotFoundError as exc:
        raise BagFormatError(f'{path}: {exc}') from None
    except (ReaderError, OSError, EOFError, ValueError) as exc:  # a file cut short, or not MCAP
        raise BagFormatError(
            f'{path}: cannot be read ({" ".join(str(exc).split())}); if the recording was cut '
            f'short, `ehs_bag_recover {path}` salvages what it holds'
        ) from None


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
            raise BagFormatError(
                f'{path}: not a bag of an ehs_ppc run (its custom_data names no scenario)'
            )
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


_NAN3 = (np.nan,) * 3
_JOINT = contract.JOINT_NAME.encode()
_VALVE = contract.VALVE_NAME.encode()
_ESTIMATE = [name.encode() for name in contract.ESTIMATE_NAMES]
_TRUTH = [name.encode() for name in contract.TRUTH_NAMES]


def _by_name(names: list[bytes], values: tuple[float, ...], labels: list[bytes]) -> tuple:
    """``values`` in the order of ``labels`` (NaN for a label the message lacks)."""
    if names == labels and len(values) == len(labels):
        return values
    lookup = dict(zip(names, values, strict=False))
    return tuple(lookup.get(label, np.nan) for label in labels)


def _first(values: tuple[float, ...]) -> float:
    return values[0] if values else np.nan


def _encoder(buf: bytes) -> tuple[int, Any]:
    t_ns, names, position, _v, _e = wire.read_joint_state(buf)
    return t_ns, wire.labelled(names, position, _JOINT)


def _valve(buf: bytes) -> tuple[int, Any]:
    t_ns, names, _p, _v, effort = wire.read_joint_state(buf)
    return t_ns, wire.labelled(names, effort, _VALVE)


def _reference(buf: bytes) -> tuple[int, Any]:
    t_ns, _names, p, v, a = wire.read_trajectory_point(buf)
    return t_ns, (_first(p), _first(v), _first(a))


def _estimate(buf: bytes) -> tuple[int, Any]:
    t_ns, names, position, _v, _e = wire.read_joint_state(buf)
    return t_ns, _by_name(names, position, _ESTIMATE)


def _truth(buf: bytes) -> tuple[int, Any]:
    t_ns, names, position, _v, _e = wire.read_joint_state(buf)
    return t_ns, _by_name(names, position, _TRUTH)


#: How each loop topic the analysis reads is decoded: ``buf -> (stamp [ns], value)``.
_DECODERS: dict[str, Callable[[bytes], tuple[int, Any]]] = {
    contract.TOPIC_ENCODER: _encoder,
    contract.TOPIC_REFERENCE_RAW: _reference,
    contract.TOPIC_REFERENCE_PLANNED: _reference,
    contract.TOPIC_VALVE_COMMAND: _valve,
    contract.TOPIC_VALVE_APPLIED: _valve,
    contract.TOPIC_ESTIMATE: _estimate,
    contract.TOPIC_SIM_TRUTH: _truth,
}


def load_run(path: str | Path, namespace: str = contract.NAMESPACE) -> BagRun:
    """Read one bag into a :class:`BagRun` (raises :class:`BagFormatError`)."""
    path = Path(path)
    meta = read_metadata(path)
    custom = dict(meta.get('custom_data') or {})
    scenario = _scenario_of(custom, path)
    controller = custom.get('controller', '')
    try:
        controller_variant = variant(controller)
    except EhsError as exc:
        raise BagFormatError(f'{path}: custom_data controller: {exc}') from None

    by_topic = {contract.resolve(key, namespace): key for key in _DECODERS}
    series: dict[str, dict[int, Any]] = {key: {} for key in _DECODERS}
    counters: dict[str, int] = {}
    diag = contract.resolve(contract.TOPIC_DIAGNOSTICS, namespace)
    store = typestore()
    for topic, msgtype, raw in _raw_messages(path, [*by_topic, diag]):
        if topic == diag:
            _count(store.deserialize_cdr(raw, msgtype), counters)
            continue
        key = by_topic[topic]
        if not wire.is_plain_cdr(raw):  # big-endian or XCDR2: re-encode for the reader
            raw = bytes(store.serialize_cdr(store.deserialize_cdr(raw, msgtype), msgtype))
        try:
            t_ns, value = _DECODERS[key](raw)
        except wire.MalformedMessageError as exc:
            raise BagFormatError(f'{path}: a {topic} message is malformed: {exc}') from None
        series[key][t_ns] = value

    raw_ref = series[contract.TOPIC_REFERENCE_RAW]
    tracked = controller_variant.tracked(raw_ref, series[contract.TOPIC_REFERENCE_PLANNED])
    encoder, command = series[contract.TOPIC_ENCODER], series[contract.TOPIC_VALVE_COMMAND]
    stamps = aligned_stamps(encoder, raw_ref, tracked, command)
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


def _count(array: Any, counters: dict[str, int]) -> None:
    """Update ``counters`` with the :data:`COUNTER_KEYS` of a DiagnosticArray."""
    for status in array.status:
        for kv in status.values:
            if kv.key in COUNTER_KEYS:
                try:
                    counters[COUNTER_KEYS[kv.key]] = int(float(kv.value))
                except ValueError:
                    continue


def _signals(
    stamps: list[int], series: dict[str, dict[int, Any]], tracked: dict[int, Any]
) -> dict[str, np.ndarray]:
    nan5 = (np.nan,) * 5
    nan6 = (np.nan,) * 6
    raw = [series[contract.TOPIC_REFERENCE_RAW][s] for s in stamps]
    trk = [tracked[s] for s in stamps]
    planned = [series[contract.TOPIC_REFERENCE_PLANNED].get(s, _NAN3) for s in stamps]
    truth = [series[contract.TOPIC_SIM_TRUTH].get(s, nan5) for s in stamps]
    est = [series[contract.TOPIC_ESTIMATE].get(s, nan6) for s in stamps]
    encoder = series[contract.TOPIC_ENCODER]
    command = series[contract.TOPIC_VALVE_COMMAND]
    applied = series[contract.TOPIC_VALVE_APPLIED]

    def col(rows: list[tuple[float, ...]], i: int) -> np.ndarray:
        return np.array([row[i] for row in rows], dtype=float)

    # Run time from the first reference: 0 in lockstep, the engagement in real time, where
    # the stamps are the actuator's since its own start (docs/realtime.md).
    origin = min(series[contract.TOPIC_REFERENCE_RAW])
    t = np.array([stamp_time(s - origin) for s in stamps], dtype=float)
    rho_of_t = paper_rho(load_controller_params('proposed'))
    return {
        't': t,
        'x1': np.array([encoder[s] for s in stamps], dtype=float),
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
        'u': np.array([command[s] for s in stamps], dtype=float),
        'u_applied': np.array([applied.get(s, np.nan) for s in stamps], dtype=float),
        'rho_paper': np.array([rho_of_t(ti) for ti in t], dtype=float),
        'planned': col(planned, 0),
    }
