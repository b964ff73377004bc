# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""A recorded run rebuilt from its bag: scenario, controller and aligned per-sample signals.

:func:`load_run` turns one bag into a :class:`BagRun`: the signals of
:data:`ehs_workbench.offline.RUN_FIELDS` (plus the planner output ``planned``) on the samples
that hold an encoder reading, both references and a valve command, aligned by header stamp
as the launcher's monitor aligns them (:func:`ehs_runtime.timebase.aligned_stamps`); the
scenario (rebuilt from the YAML text stored in the bag, so a user scenario needs no file);
the controller; and the last counters the nodes reported on ``/diagnostics``.

The bag itself is read by :mod:`ehs_workbench.bag.reader` (per-topic series); this module
adds what needs the scenario and the controller variants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ehs_controller.params import load_controller_params
from ehs_runtime import contract
from ehs_runtime.errors import EhsError
from ehs_runtime.timebase import aligned_stamps, stamp_time
from ehs_workbench.bag.errors import BagFormatError
from ehs_workbench.bag.format import plant_parameters
from ehs_workbench.bag.reader import read_metadata, read_topics, topic_counts
from ehs_workbench.scenario import Scenario, load_scenario
from ehs_workbench.setup_loop import paper_rho, variant

__all__ = ['BagRun', 'load_run']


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
    counters : last values reported on ``/diagnostics``
        (see :data:`~ehs_workbench.bag.reader.COUNTER_KEYS`).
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
    the run's real length (``ehs_launch --duration`` overrides the file's): the recorder's
    ``duration`` entry, else the simulated plant's (a real-time run on a board has no plant
    node, and a real-time plant runs until it is stopped)."""
    text = custom.get('scenario_yaml', '')
    source = custom.get('scenario_file', '') or f'{path}:custom_data'
    if text:
        try:
            data = yaml.safe_load(text)
            scenario = Scenario.from_mapping(data['scenario'], source=source)
        except (yaml.YAMLError, KeyError, TypeError, RecursionError) as exc:
            why = ' '.join(str(exc).split()) or type(exc).__name__
            raise BagFormatError(
                f'{path}: custom_data scenario_yaml is invalid ({why:.200})'
            ) from None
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
    duration = _run_duration(custom.get('duration', '')) or _plant_duration(
        custom.get('params', '')
    )
    if duration and duration != scenario.duration:
        try:
            scenario = replace(scenario, duration=duration)
        except EhsError as exc:
            raise BagFormatError(f'{path}: custom_data: run duration: {exc}') from None
    return scenario


def _run_duration(text: object) -> float | None:
    """The recorder's ``duration`` entry [s] (None: absent, 0, or not a finite number)."""
    if not isinstance(text, str):
        return None
    try:
        return _positive_seconds(float(text))
    except ValueError:
        return None


def _plant_duration(params_yaml: str) -> float | None:
    """``duration`` of the plant node in a ``--params-file`` text (None if absent)."""
    value = plant_parameters(params_yaml).get('duration')
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        return _positive_seconds(float(value))
    except OverflowError:
        return None


def _positive_seconds(duration: float) -> float | None:
    return duration if math.isfinite(duration) and duration > 0 else None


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

    topics = read_topics(path, namespace)
    listed = topic_counts(meta)
    _check_counts(path, listed, topics.counts)
    series = topics.series
    raw_ref = series[contract.TOPIC_REFERENCE_RAW]
    tracked = controller_variant.tracked(raw_ref, series[contract.TOPIC_REFERENCE_PLANNED])
    encoder, command = series[contract.TOPIC_ENCODER], series[contract.TOPIC_VALVE_COMMAND]
    stamps = aligned_stamps(encoder, raw_ref, tracked, command)
    if not stamps:
        raise BagFormatError(
            f'{path}: no sample holds encoder, references and valve/command together'
        )
    return BagRun(
        path=path,
        scenario=scenario,
        controller=controller,
        signals=_signals(stamps, series, tracked),
        counters=topics.counters,
        custom_data=custom,
        topic_counts=listed,
        samples_missing=scenario.samples - len(stamps),
    )


def _check_counts(path: Path, listed: dict[str, int], read: dict[str, int]) -> None:
    """Refuse a bag whose MCAP file holds another number of messages on a topic read than
    its metadata.yaml lists (a file or a metadata.yaml damaged or from another bag)."""
    for topic, count in read.items():
        if topic in listed and listed[topic] != count:
            raise BagFormatError(
                f'{path}: metadata.yaml lists {listed[topic]} messages on {topic}, the MCAP '
                f'file holds {count} that can be read'
            )


def _signals(
    stamps: list[int], series: dict[str, dict[int, Any]], tracked: dict[int, Any]
) -> dict[str, np.ndarray]:
    nan3 = (np.nan,) * 3
    nan5 = (np.nan,) * 5
    nan6 = (np.nan,) * 6
    raw = [series[contract.TOPIC_REFERENCE_RAW][s] for s in stamps]
    trk = [tracked[s] for s in stamps]
    planned = [series[contract.TOPIC_REFERENCE_PLANNED].get(s, nan3) for s in stamps]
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
