# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The simulated plant's defaults: ``ehs_plant/config/plant.yaml``, by mode."""

from __future__ import annotations

from typing import Any

from ehs_runtime.config import config_path, default_period, load_yaml, section

__all__ = ['load_plant_defaults']


def load_plant_defaults(mode: str | None = None) -> dict[str, dict[str, Any]]:
    """The sections of ``config/plant.yaml`` with the realtime defaults applied for ``mode``.

    ``node.period`` is the shared loop period (:func:`ehs_runtime.config.default_period`)
    unless plant.yaml sets its own.
    """
    path = config_path('ehs_plant', 'plant.yaml')
    data = load_yaml(path)
    out = {key: section(data, key, path) for key in ('node', 'plant', 'disturbance')}
    out['node'].setdefault('period', default_period())
    if mode == 'realtime':
        out['plant'].update(section(data, 'realtime', path))
    return out
