# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""What ``ehs_identify`` writes: MODEL.yaml, REPORT.json and the table it prints.

MODEL.yaml has the schema of ``ehs_runtime/config/model.yaml`` (a ``model:`` mapping of every
field, so it loads wherever the nominal model does: a node's ``model_file``, a scenario's
``nominal_model:``, ``--model``) and a ``valve:`` section with the identified null offset: the
input [V] at which the spool is centred, to add to ``calibration.valve.null_offset`` of the
board.yaml the bags were recorded with (``board_yaml`` in the report). A parameter the data did
not determine keeps its nominal value and is named in a comment.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ehs_workbench.identify.run import DAMPING, Identification
from ehs_workbench.identify.simulate import bandwidth_of, public_name

__all__ = ['board_fragment', 'format_table', 'report_document', 'write_model', 'write_report']

#: How each parameter is printed: unit and the scale the table shows it in.
_UNITS = {
    'J': 'kg·m²',
    'B': 'N·m·s/rad',
    'Af': 'N·m',
    'beta_e': 'Pa',
    'kt': 'm³/(s·V·Pa^½)',
    'Ct': 'm³/(s·Pa)',
    'valve_null_offset': 'V',
    'Vt': 'm³',
    'valve_bandwidth': 'Hz',
    'valve_damping': '',
}


def _presented(ident: Identification, name: str) -> tuple[str, float, float, float, float]:
    """``(name, value, low, high, nominal)`` as reported: the spool's lag as its bandwidth."""
    iv = ident.intervals[name]
    if name == 'valve_lag':  # shown as its bandwidth: the interval's ends swap
        hz = bandwidth_of
        return public_name(name), hz(iv.value), hz(iv.high), hz(iv.low), math.inf
    if name in ('valve_null_offset', 'valve_damping'):
        return name, iv.value, iv.low, iv.high, 0.0 if name == 'valve_null_offset' else DAMPING
    return name, iv.value, iv.low, iv.high, float(getattr(ident.nominal, name))


def report_document(ident: Identification) -> dict[str, Any]:
    """The REPORT.json mapping (docs/identification.md §5)."""
    params = {}
    for name in ident.free:
        label, value, low, high, nominal = _presented(ident, name)
        ok = ident.intervals[name].identifiable
        params[label] = {
            'value': value if ok else None,
            'ci95': [low, high] if ok else None,
            'nominal': nominal,
            'identifiable': ok,
            'unit': _UNITS[label],
        }
    free = [public_name(n) for n in ident.free]
    doc: dict[str, Any] = {
        'parameters': params,
        'correlation': {'names': free, 'matrix': np.round(ident.correlation, 4).tolist()},
        'fixed': {
            n: float(getattr(ident.nominal, n))
            for n in ('Dm', 'Ps', 'Vt', 'friction_gain', 'sqrt_floor')
            if n not in ident.free
        },
        'fit': ident.fit,
        'validation': ident.validation,
        'bags': ident.bags,
        'wall_s': round(ident.wall_s, 3),
    }
    fragment = board_fragment(ident)
    if fragment is not None:
        doc['board_yaml'] = fragment
    return doc


def board_fragment(ident: Identification) -> dict[str, Any] | None:
    """The corrected ``calibration.valve.null_offset`` of the board.yaml the bags were
    recorded with: its value plus the identified residual (None: no null identified, or bags
    of the simulated plant, whose equivalent is the scenario's ``true_model.valve_null_offset``,
    or of drivers with different board.yaml files)."""
    null = ident.null_offset
    configs = set(ident.board_configs)
    if null is None or len(configs) != 1 or None in configs:
        return None
    (config,) = configs
    from ehs_hardware.board.calibration import load_calibration

    calibration = load_calibration(config or None)
    corrected = calibration.valve.null_offset + null
    return {
        'calibration': {'valve': {'null_offset': corrected}},
        'from': config or 'the installed ehs_hardware/config/board.yaml',
        'residual': null,
    }


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f'{type(value).__name__} is not JSON')


def _finite(value: Any) -> Any:
    """NaN and inf as null (JSON has neither)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value


def write_report(ident: Identification, path: str | Path) -> None:
    text = json.dumps(_finite(report_document(ident)), indent=2, default=_json_default)
    Path(path).write_text(text + '\n', encoding='utf-8')


def write_model(ident: Identification, path: str | Path) -> None:
    """Write MODEL.yaml (see the module docstring)."""
    model = ident.model().as_dict()
    lost = [n for n in ident.free if not ident.intervals[n].identifiable]
    head = [
        '# Identified by ehs_identify from ' + ', '.join(ident.bags),
        '# Schema of ehs_runtime/config/model.yaml (SI units); loads as a model_file, a',
        "# scenario's nominal_model: and --model.",
    ]
    if lost:
        head.append('# Not identifiable from these bags (nominal value kept): ' + ', '.join(lost))
    body: dict[str, Any] = {'model': {k: float(v) for k, v in model.items()}}
    valve = ident.valve()
    if valve:
        body['valve'] = valve
    text = '\n'.join(head) + '\n' + yaml.safe_dump(body, sort_keys=False)
    Path(path).write_text(text, encoding='utf-8')


def _fmt(value: float | None) -> str:
    return '-' if value is None else f'{value:.4g}'


def format_table(ident: Identification) -> str:
    """The parameters and the fit as the terminal shows them."""
    lines = [f'{"parameter":<18} {"identified":>12} {"95 % interval":>27} {"nominal":>12}']
    for name in ident.free:
        label, value, low, high, nominal = _presented(ident, name)
        unit = _UNITS[label]
        if ident.intervals[name].identifiable:
            ci = f'[{low:.4g}, {high:.4g}]'
            lines.append(f'{label:<18} {value:>12.4g} {ci:>27} {nominal:>12.4g}  {unit}')
        elif label == 'valve_bandwidth':
            what = 'not resolved (no lag fitted)'
            lines.append(f'{label:<18} {what:>40} {nominal:>12.4g}  {unit}')
        else:
            lines.append(f'{label:<18} {"not identifiable":>40} {nominal:>12.4g}  {unit}')
    lines.append('NRMSE            position  pressure_a  pressure_b  velocity(truth)')
    sets = [('fit', ident.fit), ('validation', ident.validation)]
    for what, doc in sets:
        for label in ('identified', 'nominal'):
            if label in doc:
                m = doc[label]
                row = f'{what + " " + label:<16} {_fmt(m["position"]):>8}'
                row += f' {_fmt(m["pressure_a"]):>11} {_fmt(m["pressure_b"]):>11}'
                lines.append(row + f' {_fmt(m["velocity"]):>16}')
    return '\n'.join(lines)
