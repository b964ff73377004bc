# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Observer parameters (paper section 3.1, docs/spec.md §2), validated at construction.

Every field is an :func:`ehs_runtime.params.param` (description, unit, range), from which a ROS
node declares its parameters without restating anything; the paper's values live in
``ehs_observers/config/observers.yaml`` under ``observers:``.

Default sub-steps (``substeps = 5``, i.e. ``h = 200 µs`` inside a 1 ms period)
-----------------------------------------------------------------------------------
RK4 is stable for real eigenvalues with ``h·|λ| < 2.785``. The fastest error pole of the
linearised ESMO (eq 13 with ``sign`` → ``tanh(·/δ)``, effective injection gain
``L = ℓ1/δ = 1e4 1/s``) is a root of ``s³ + (L − a)·s² + L·(2ω1 − a)·s + ω1²·L`` with
``a = ∂f2/∂x2 ∈ [−5450, −450] 1/s``: ``λ ≈ −8970`` at speed (``a = −450``) and
``λ ≈ −7709 ± 1891j`` near zero speed (``a = −5450``). One RK4 step per 1 ms amplifies that
mode ~180-fold per step; 3 sub-steps still give ``|R(hλ)| = 1.36`` at speed; 4 are stable
but only up to ``ℓ1/δ ≈ 1.2e4``; 5 give ``|R(hλ)| ≤ 0.29`` (``h·|λ| ≤ 1.8``) and stay stable
up to ``ℓ1/δ ≈ 1.5e4``. Against 40 sub-steps the estimates
differ by < 1e-4 rad/s (x̂2), 0.02 rad/s² (d̂1) and 8 rad/s³ (d̂2), under 3 % of the
estimation errors themselves. The DESO (fastest pole ≈ −5300 1/s), the SESO (≈ −5000) and the LESO
(−450, double) need 2, 2 and 1 sub-steps, so 5 serves every estimator. Raise ``substeps``
with ``ℓ1/δ`` (about ``dt·(ℓ1/δ + 450)/1.8``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from ehs_runtime.config import config_path, load_yaml, section
from ehs_runtime.params import Params, param

__all__ = ['ObserverParams', 'load_observer_params']


def _bandwidth(description: str) -> Any:
    return param(450.0, description, unit='rad/s', ge=1.0, le=1.0e4)


@dataclass(frozen=True)
class ObserverParams(Params):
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

    None of them changes while an estimator runs: the gains and ``substeps`` together decide
    the observers' digital stability (module doc), and their states were built under them.
    """

    what: ClassVar[str] = 'observer'

    omega1: float = _bandwidth('ESMO bandwidth omega1 (paper eq 12)')
    ell1: float = param(
        10.0, 'ESMO sliding gain ell1 (paper eq 12)', unit='rad/s', ge=1.0e-3, le=1.0e3
    )
    delta: float = param(
        1.0e-3,
        'ESMO tanh boundary layer delta replacing sign (paper Remark 1)',
        unit='rad',
        ge=1.0e-7,
        le=1.0,
    )
    omega2: float = _bandwidth('LESO bandwidth omega2 (paper eq 24)')
    omega_deso: float = _bandwidth('DESO-BC mechanical linear ESO bandwidth (gains 3w, 3w^2, w^3)')
    omega_seso: float = _bandwidth(
        'SESO-BC fourth-order ESO bandwidth (gains 4w, 6w^2, 4w^3, w^4)'
    )
    substeps: int = param(
        5,
        'RK4 sub-steps of the observer ODEs per sample interval',
        ge=1,
        le=1000,
        constraints='RK4 stability needs about dt*(ell1/delta + 450)/1.8 sub-steps',
    )
    interpolate: bool = param(
        True, 'linearly interpolate x1 and x3 inside the interval (false: hold y_(k-1))'
    )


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
