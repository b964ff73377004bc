# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Planner parameters from YAML (``config/planner.yaml``, top-level key ``planner:``).

The ``planner`` section holds the fields of :class:`~ehs_planner.planner.PlannerParams` plus
two keys that choose where the velocity and acceleration bounds come from:

- ``bounds: explicit`` (default): ``v_max``, ``v_min``, ``a_max``, ``a_min`` as written
  (the paper's ±30 rad/s, ±40 rad/s² when omitted);
- ``bounds: capability``: :func:`~ehs_planner.capability.capability_bounds` of the nominal
  model (``ehs_runtime/config/model.yaml`` unless a model is passed), with the options of the
  ``capability`` sub-mapping (``margin``, ``d1_peak``, ``u_max``, ``a_limit``). Explicit
  bounds in the same section are then an error, not silently overridden.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ehs_planner.capability import capability_bounds
from ehs_planner.planner import PlannerParams
from ehs_runtime.config import config_path, load_model, load_yaml, section
from ehs_runtime.errors import ParameterError
from ehs_runtime.model import ModelParams

__all__ = ['BOUNDS_SOURCES', 'load_planner_params', 'planner_params_from_mapping']

#: Values of the ``bounds`` key.
BOUNDS_SOURCES: tuple[str, ...] = ('capability', 'explicit')

_BOUND_KEYS = ('v_max', 'v_min', 'a_max', 'a_min')
_CAPABILITY_KEYS = ('a_limit', 'd1_peak', 'margin', 'u_max')


def planner_params_from_mapping(
    values: Mapping[str, Any], model: ModelParams | None = None
) -> PlannerParams:
    """Build ``PlannerParams`` from a ``planner:`` section (see the module docstring).

    Parameters
    ----------
    values : mapping
        PlannerParams fields, optionally ``bounds`` and ``capability``.
    model : ModelParams or None
        Nominal model for ``bounds: capability`` (default: :func:`ehs_runtime.config.load_model`).

    Raises
    ------
    ParameterError
        On an unknown key, a bad value or conflicting bounds.
    """
    if not isinstance(values, Mapping):
        raise ParameterError(f'the planner section must be a mapping, got {values!r}')
    fields = dict(values)
    source = fields.pop('bounds', 'explicit')
    options = fields.pop('capability', None)
    if source not in BOUNDS_SOURCES:
        raise ParameterError(f'bounds must be one of {", ".join(BOUNDS_SOURCES)}, got {source!r}')
    if options is None:
        options = {}
    if not isinstance(options, Mapping):
        raise ParameterError(f'capability must be a mapping, got {options!r}')
    unknown = set(options) - set(_CAPABILITY_KEYS)
    if unknown:
        raise ParameterError(
            f'unknown capability option(s): {", ".join(sorted(map(str, unknown)))} '
            f'(known: {", ".join(_CAPABILITY_KEYS)})'
        )
    if source == 'capability':
        explicit = [key for key in _BOUND_KEYS if key in fields]
        if explicit:
            raise ParameterError(
                f'bounds: capability derives {", ".join(_BOUND_KEYS)}; remove the explicit '
                f'{", ".join(explicit)} or set bounds: explicit'
            )
        fields.update(capability_bounds(load_model() if model is None else model, **options))
    return PlannerParams.from_mapping(fields)


def load_planner_params(
    path: str | Path | None = None, model: ModelParams | None = None
) -> PlannerParams:
    """Planner parameters from ``ehs_planner/config/planner.yaml`` or ``path``.

    Parameters
    ----------
    path : path-like or None
        A YAML file with a ``planner:`` section (default: the installed ``planner.yaml``).
    model : ModelParams or None
        Nominal model for ``bounds: capability``.

    Raises
    ------
    ConfigError
        If the file cannot be found or read.
    ParameterError
        On bad planner parameters.
    """
    path = config_path('ehs_planner', 'planner.yaml') if path is None else Path(path)
    return planner_params_from_mapping(section(load_yaml(path), 'planner', path), model)
