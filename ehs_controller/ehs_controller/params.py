# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Controller parameters (section 3.3, docs/spec.md §4) and their YAML loader.

Every field is an :func:`ehs_runtime.params.param`; every number is strictly positive, so the
ranges are open at the low end (``k1 = 0`` is refused), closed at the high end.

``config/controller.yaml`` holds the paper's values under ``controller:``: a ``common:``
section and one section per variant (``proposed``, ``deso_bc``, ``seso_bc``) that overrides
it; :func:`load_controller_params` merges them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from ehs_runtime.config import config_path, load_yaml, section
from ehs_runtime.errors import ConfigError
from ehs_runtime.params import FieldError, Params, param

__all__ = ['FUNNEL_POLICIES', 'ControllerParams', 'load_controller_params']

FUNNEL_POLICIES = ('fixed', 'restart')


def _positive(
    default: float, description: str, unit: str, high: float, runtime: bool = False
) -> Any:
    """A number in ``(0, high]``."""
    return param(default, description, unit=unit, gt=0.0, le=high, runtime=runtime)


@dataclass(frozen=True)
class ControllerParams(Params):
    """Gains and funnel of the command-filtered backstepping controller (eqs 34-58).

    Attributes
    ----------
    k1, k2, k3 : float
        Backstepping gains of eqs 45, 51, 58 [1/s] (paper: 350, 250, 150).
    Tf : float
        Time constant of both command filters ``Tf·x_c' + x_c = α`` [s] (paper: 1e-3).
    ppc : bool
        True: prescribed performance, ``s1 = z1`` (eqs 39-45). False: the baselines,
        ``s1 = ε1``, ``ζ = 1``, ``α1 = ẋ1d − k1·ε1`` (the funnel is then only monitored).
    rho0, rho_inf, phi : float
        Performance function of eq 34, ``ρ = (ρ0 − ρ∞)·e^(−φt) + ρ∞`` [rad, rad, 1/s]
        (paper: π/4, 0.002, 10); ``rho0 > rho_inf`` (eq 35).
    v_lower, v_upper : float
        Funnel ``−v̲·ρ < ε1 < v̄·ρ`` (eq 36) (paper: 1, 1).
    lambda_margin : float
        λ is saturated this fraction of the funnel width ``v̲ + v̄`` inside its bounds, so
        that ``z1`` and ``ζ`` stay finite (docs/spec.md §4); each saturation counts as a violation.
    u_limit : float
        Symmetric clip of the controller's output [V]; ``inf`` (the paper) = no clip.
    funnel_policy : str
        What the PPC does when the error would leave the funnel:

        - ``'fixed'`` (the paper): ``ρ(t)`` runs from the first sample and never changes;
          λ is saturated just inside the funnel and the violation counted.
        - ``'restart'``: for large new setpoints (a raw step after ρ has shrunk to ρ∞).
          When the error would leave the funnel, or when the caller announces a new setpoint
          (:meth:`BacksteppingController.request_funnel_restart`), ρ restarts at that time ``t_r``:
          ``ρ(t) = (ρs − ρ∞)·e^(−φ(t − t_r)) + ρ∞`` with
          ``ρs = max(ρ0, |ε1|/(restart_fill·v))``, ``v = v̄`` for ``ε1 > 0`` else ``v̲``,
          so the error sits at ``restart_fill`` of the funnel and the prescribed convergence
          starts again. Restarts are counted, not violations.
    restart_fill : float
        Fraction of the funnel the error occupies right after a restart (``'restart'`` only).
    restart_threshold : float
        ``'restart'`` only: ρ restarts as soon as ``λ > restart_threshold·v̄`` or
        ``λ < −restart_threshold·v̲``, before the error reaches the funnel edge. Near the
        edge ``ζ ∝ 1/(v̄ − λ)`` and the command explode (a 3 rad step under the paper's
        ±30 rad/s planner bounds reached 1.2e5 V restarting at the saturation edge, 1.6e3 V
        with 0.9); must exceed ``restart_fill``.

    The gains, ``Tf``, ``u_limit`` and the restart fractions may change while a controller
    runs (:meth:`BacksteppingController.set_params`); the funnel ``ρ(t)`` and the policy are a
    promise made at the start and do not.
    """

    what: ClassVar[str] = 'controller'

    k1: float = _positive(350.0, 'Backstepping gain of eq 45 (first step)', '1/s', 1.0e6, True)
    k2: float = _positive(250.0, 'Backstepping gain of eq 51 (second step)', '1/s', 1.0e6, True)
    k3: float = _positive(150.0, 'Backstepping gain of eq 58 (third step)', '1/s', 1.0e6, True)
    Tf: float = _positive(1.0e-3, 'Command filter time constant Tf', 's', 1.0, True)
    ppc: bool = param(True, 'Prescribed performance (s1 = z1) instead of s1 = e1')
    rho0: float = _positive(
        math.pi / 4.0, 'Initial funnel half-width rho(0) of eq 34', 'rad', 100.0
    )
    rho_inf: float = _positive(0.002, 'Final funnel half-width rho(inf) of eq 34', 'rad', 100.0)
    phi: float = _positive(10.0, 'Funnel convergence rate phi of eq 34', '1/s', 1.0e4)
    v_lower: float = _positive(1.0, 'Lower funnel factor: -v_lower*rho < e1 (eq 36)', '', 100.0)
    v_upper: float = _positive(1.0, 'Upper funnel factor: e1 < v_upper*rho (eq 36)', '', 100.0)
    lambda_margin: float = _positive(
        1.0e-3, 'Saturation inset of lambda, fraction of the funnel width', '', 0.25
    )
    u_limit: float = _positive(
        math.inf, 'Clip of the output |u| (inf = none)', 'V', math.inf, runtime=True
    )
    funnel_policy: str = param(
        'fixed', 'Funnel on a large error: fixed (paper) or restart', choices=FUNNEL_POLICIES
    )
    restart_fill: float = _positive(
        0.5, 'Funnel fraction the error fills after a restart', '', 0.99, runtime=True
    )
    restart_threshold: float = _positive(
        0.9,
        'Funnel fraction |lambda| at which the restart policy restarts rho',
        '',
        1.0,
        runtime=True,
    )

    def validate(self) -> None:
        if not self.restart_threshold > self.restart_fill:
            raise FieldError(
                'restart_threshold',
                f'must be greater than restart_fill ({self.restart_fill})',
                self.restart_threshold,
            )
        if not self.rho0 > self.rho_inf:
            raise FieldError('rho_inf', f'must be below rho0 ({self.rho0}) (eq 35)', self.rho_inf)


def load_controller_params(variant: str, path: str | Path | None = None) -> ControllerParams:
    """Parameters of one controller variant from ``config/controller.yaml`` (or ``path``).

    Parameters
    ----------
    variant : str
        A section under ``controller:`` (``'proposed'``, ``'deso_bc'``, ``'seso_bc'``); its
        keys override those of ``controller.common``.
    path : str or Path, optional
        Another YAML file of the same layout.

    Returns
    -------
    ControllerParams

    Raises
    ------
    ConfigError
        File missing or malformed, or no section for ``variant``.
    ParameterError
        Unknown or invalid parameter.
    """
    path = config_path('ehs_controller', 'controller.yaml') if path is None else Path(path)
    root = section(load_yaml(path), 'controller', path)
    if variant == 'common' or variant not in root:
        known = sorted(k for k in root if k != 'common')
        raise ConfigError(f'{path}: no controller variant {variant!r} (known: {", ".join(known)})')
    merged = section(root, 'common', path)
    merged.update(section(root, variant, path))
    return ControllerParams.from_mapping(merged)
