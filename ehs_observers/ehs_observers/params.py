# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Observer parameters (paper section 3.1, docs/spec.md §2), validated at construction.

Every field carries ``metadata = {'description', 'unit', 'range'}`` so that a ROS node can
declare it as a parameter with a descriptor and a range without restating anything; the
paper's values live in ``ehs_observers/config/observers.yaml`` under ``observers:``.

Default sub-steps (``substeps = 5``, i.e. ``h = 200 µs`` inside a 1 ms period)
-----------------------------------------------------------------------------------
RK4 is stable for real eigenvalues with ``h·|λ| < 2.785``. The fastest error pole of the
linearised ESMO (eq 13 with ``sign`` → ``tanh(·/δ)``, effective injection gain
``L = ℓ1/δ = 1e4 1/s``) is a root of ``s³ + (L − a)·s² + L·(2ω1 − a)·s + ω1²·L`` with
``a = ∂f2/∂x2 ∈ [−5450, −450] 1/s``: ``λ ≈ −8970`` at speed (``a = −450``) and
``λ ≈ −7709 ± 1891j`` near zero speed (``a = −5450``). One RK4 step per 1 ms amplifies that
mode ~180-fold per step; 3 sub-steps still give ``|R(hλ)| = 1.36`` at speed; 4 are stable
but only up to ``ℓ1/δ ≈ 1.2e4``; 5 give ``|R(hλ)| ≤ 0.29`` (``h·|λ| ≤ 1.8``) and stay stable
up to ``ℓ1/δ ≈ 1.5e4``, for ~10 µs per EsmoLeso step. Against 40 sub-steps the estimates
differ by < 1e-4 rad/s (x̂2), 0.02 rad/s² (d̂1) and 8 rad/s³ (d̂2), under 3 % of the
estimation errors themselves. The DESO (fastest pole ≈ −5300 1/s), the SESO (≈ −5000) and the LESO
(−450, double) need 2, 2 and 1 sub-steps, so 5 serves every estimator. Raise ``substeps``
with ``ℓ1/δ`` (about ``dt·(ℓ1/δ + 450)/1.8``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from ehs_plant.config import config_path, load_yaml, section
from ehs_plant.errors import ParameterError

__all__ = ['ObserverParams', 'load_observer_params']

_POSITIVE = '> 0 and finite'


def _meta(
    description: str,
    unit: str,
    value_range: tuple[float, float] | None,
    constraints: str = '',
) -> dict[str, Any]:
    """Field metadata read by ``ehs_plant.runtime.ros_params``: descriptor text, unit, range."""
    return {
        'description': description,
        'unit': unit,
        'range': value_range,
        'constraints': constraints,
    }


@dataclass(frozen=True)
class ObserverParams:
    """Gains and discretisation of the ESMO, LESO, DESO-BC and SESO-BC observers.

    Parameters
    ----------
    omega1 : ESMO bandwidth ω1 (eq 12) [rad/s]; paper: 450.
    ell1 : ESMO sliding gain ℓ1 (eq 12) [rad/s]; not in the paper, 10 (docs/spec.md §2).
    delta : boundary layer δ of ``tanh((x1 − x̂1)/δ)`` replacing ``sign`` (Remark 1) [rad];
        not in the paper, 1e-3 (docs/spec.md §2).
    omega2 : LESO bandwidth ω2 (eq 24) [rad/s]; paper: 450.
    omega_deso : bandwidth of DESO-BC's third-order mechanical ESO [rad/s]; paper: 450.
    omega_seso : bandwidth of SESO-BC's fourth-order ESO [rad/s]; paper: 450.
    substeps : RK4 sub-steps of the observer ODEs per sample interval (5, see module doc).
    interpolate : integrate with ``x1``, ``x3`` linearly interpolated between ``y_(k−1)`` and
        ``y_k`` (True) or with ``y_(k−1)`` held over the interval (False).
    """

    omega1: float = field(
        default=450.0,
        metadata=_meta('ESMO bandwidth omega1 (paper eq 12)', 'rad/s', (1.0, 1.0e4), _POSITIVE),
    )
    ell1: float = field(
        default=10.0,
        metadata=_meta(
            'ESMO sliding gain ell1 (paper eq 12)', 'rad/s', (1.0e-3, 1.0e3), _POSITIVE
        ),
    )
    delta: float = field(
        default=1.0e-3,
        metadata=_meta(
            'ESMO tanh boundary layer delta replacing sign (paper Remark 1)',
            'rad',
            (1.0e-7, 1.0),
            _POSITIVE,
        ),
    )
    omega2: float = field(
        default=450.0,
        metadata=_meta('LESO bandwidth omega2 (paper eq 24)', 'rad/s', (1.0, 1.0e4), _POSITIVE),
    )
    omega_deso: float = field(
        default=450.0,
        metadata=_meta(
            'DESO-BC mechanical linear ESO bandwidth (gains 3w, 3w^2, w^3)',
            'rad/s',
            (1.0, 1.0e4),
            _POSITIVE,
        ),
    )
    omega_seso: float = field(
        default=450.0,
        metadata=_meta(
            'SESO-BC fourth-order ESO bandwidth (gains 4w, 6w^2, 4w^3, w^4)',
            'rad/s',
            (1.0, 1.0e4),
            _POSITIVE,
        ),
    )
    substeps: int = field(
        default=5,
        metadata=_meta(
            'RK4 sub-steps of the observer ODEs per sample interval',
            '',
            (1, 1000),
            'RK4 stability needs about dt*(ell1/delta + 450)/1.8 sub-steps',
        ),
    )
    interpolate: bool = field(
        default=True,
        metadata=_meta(
            'linearly interpolate x1 and x3 inside the interval (false: hold y_(k-1))', '', None
        ),
    )

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == 'interpolate':
                if not isinstance(value, bool):
                    raise ParameterError(f'interpolate must be true or false, got {value!r}')
                continue
            lo, hi = f.metadata['range']
            if f.name == 'substeps':
                if isinstance(value, bool) or not isinstance(value, int):
                    raise ParameterError(f'substeps must be an integer, got {value!r}')
                if not lo <= value <= hi:
                    raise ParameterError(f'substeps must be in [{lo}, {hi}], got {value}')
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f'{f.name} must be a number, got {value!r}')
            if not math.isfinite(value):
                raise ParameterError(f'{f.name} must be finite, got {value!r}')
            if value <= 0.0:
                raise ParameterError(f'{f.name} must be > 0, got {value!r}')
            if not lo <= value <= hi:
                raise ParameterError(
                    f'{f.name} must be in [{lo:g}, {hi:g}] {f.metadata["unit"]}, got {value!r}'
                )
            object.__setattr__(self, f.name, float(value))

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Names of the parameters, in declaration order."""
        return tuple(f.name for f in fields(cls))

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> ObserverParams:
        """Build from a mapping (a YAML section); unknown keys are an error, absent ones default.

        Raises
        ------
        ParameterError
            On an unknown key or an invalid value.
        """
        unknown = set(values) - set(cls.field_names())
        if unknown:
            raise ParameterError(f'unknown observer parameter(s): {", ".join(sorted(unknown))}')
        return cls(**dict(values))

    def as_dict(self) -> dict[str, Any]:
        """The parameters as a plain dict (for metadata, YAML and ROS parameters)."""
        return asdict(self)


def load_observer_params(path: str | Path | None = None) -> ObserverParams:
    """The observer parameters from ``ehs_observers/config/observers.yaml`` or ``path``.

    Parameters
    ----------
    path : a YAML file with an ``observers:`` mapping; ``None`` = the installed default.

    Returns
    -------
    ObserverParams
        Validated parameters (absent keys take the paper's defaults).
    """
    path = config_path('ehs_observers', 'observers.yaml') if path is None else Path(path)
    return ObserverParams.from_mapping(section(load_yaml(path), 'observers', path))
