# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The recorder's bag: its folder, its ``custom_data`` and the run's sample grid.

:func:`new_bag` makes the (not yet opened) :class:`~ehs_workbench.bag.writer.BagWriter` of a
recording: folder ``<bag_dir>/<scenario>_<controller>_<YYYYmmdd-HHMMSS>`` (``-2``, ``-3`` …
if taken), ``custom_data`` with the scenario (name, file and text), controller, the nodes'
parameters and the command that repeats the run; and the period and length of the run from
the plant's parameters in the params file, against which missing samples are counted.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

from ehs_bringup.recorder_settings import RecorderSettings
from ehs_runtime.errors import ConfigError, ParameterError
from ehs_runtime.timebase import NS_PER_S
from ehs_workbench.bag.format import bag_name, plant_parameters, run_custom_data
from ehs_workbench.bag.writer import BagWriter

__all__ = ['new_bag']


def _read_text(path: str) -> str:
    if not path:
        return ''
    try:
        return Path(path).read_text(encoding='utf-8')
    except OSError as exc:
        raise ParameterError(f'cannot read {path}: {exc}') from None


def _free_path(folder: Path, name: str) -> Path:
    path = folder / name
    n = 1
    while path.exists():
        n += 1
        path = folder / f'{name}-{n}'
    return path


def _timing(plant: dict[str, Any]) -> tuple[int, int]:
    """``(period [ns], samples)`` of the run from the plant's parameters (0 if unknown)."""
    try:
        period = float(plant.get('period', 0.0))
        duration = float(plant.get('duration', 0.0))
    except (TypeError, ValueError):
        return 0, 0
    if not (period > 0.0 and math.isfinite(period)):
        return 0, 0
    period_ns = round(period * NS_PER_S)
    samples = round(duration / period) if duration > 0.0 and math.isfinite(duration) else 0
    return period_ns, samples


def _scenario_file(s: RecorderSettings) -> str:
    """The scenario file: ``scenario_file``, else the shipped one of ``scenario`` ('' if none)."""
    if s.scenario_file or not s.scenario:
        return s.scenario_file
    try:
        from ehs_workbench.scenario import scenario_path

        return str(scenario_path(s.scenario))
    except ConfigError:
        return ''


def _run_entries(s: RecorderSettings) -> dict[str, str]:
    """``duration`` of custom_data and the ``command`` of its ``repeat``, when the launcher
    gave them."""
    entries = {'duration': repr(s.duration)} if s.duration > 0.0 else {}
    if s.repeat:
        entries['command'] = s.repeat
    return entries


def new_bag(s: RecorderSettings) -> tuple[BagWriter, int, int]:
    """The bag of a recording with settings ``s`` (not opened yet), the run's period [ns]
    and its number of samples (each 0 when the params file does not give it).

    Raises :class:`ParameterError` for a scenario or params file that cannot be read.
    """
    scenario_file = _scenario_file(s)
    params_yaml = _read_text(s.params_file)
    period_ns, samples = _timing(plant_parameters(params_yaml))
    custom = run_custom_data(
        scenario=s.scenario,
        controller=s.controller,
        source='node_graph',
        scenario_file=scenario_file,
        scenario_yaml=_read_text(scenario_file),
        params_file=s.params_file,
        params_yaml=params_yaml,
        log_time=s.log_time,
        created=time.strftime('%Y-%m-%dT%H:%M:%S%z'),
        **_run_entries(s),
    )
    name = s.bag_name or bag_name(s.scenario or 'run', s.controller or 'graph')
    bag = BagWriter(
        _free_path(Path(s.bag_dir).expanduser().resolve(), name),
        compression=s.compression,
        chunk_size=s.chunk_size,
        custom_data=custom,
    )
    return bag, period_ns, samples
