# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""What every run of a batch shares, computed once by the scalar cores.

The reference and the planner (eqs 31-33) see no feedback: their outputs depend only on the
scenario's reference, the planner's parameters, the nominal model and the period, so one
scalar pass gives the tracked trajectory of every run that shares them, bit for bit what
each run's own planner would give. The same pass gives the sample times, the raw reference,
the paper's ρ(t) for ``funnel_max_ratio``, the steady-state window mask and where the
overshoot of the last setpoint change is measured (:func:`ehs_workbench.metrics.overshoot`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ehs_controller.variants import VARIANTS
from ehs_runtime.timebase import sample_time
from ehs_workbench.metrics import DIVERGENCE_MARGIN, last_jump, window_mask
from ehs_workbench.scenario import Scenario
from ehs_workbench.setup_loop import LoopParts

__all__ = ['SharedInputs', 'shared_inputs', 'shared_key']


@dataclass(frozen=True)
class SharedInputs:
    """Per-sample arrays of a batch (length ``samples``) and its overshoot rule.

    ``overshoot_from`` is the first sample after the raw reference's last jump (-1: no jump,
    overshoot 0); the overshoot is ``max(0, max over k ≥ overshoot_from of
    overshoot_sign·(x1_k − overshoot_final))``.
    """

    t: np.ndarray
    x1d: np.ndarray
    x1d_dot: np.ndarray
    r: np.ndarray
    rho: np.ndarray
    in_window: np.ndarray
    overshoot_from: int
    overshoot_sign: float
    overshoot_final: float
    #: ``ehs_workbench.metrics.divergence_bound`` of a run that starts at rest at 0 [rad].
    default_bound: float


def shared_key(scenario: Scenario, controller: str) -> tuple[Any, ...]:
    """Runs with equal keys share their :class:`SharedInputs`."""
    return (
        repr(sorted(scenario.reference.items())),
        repr(sorted(scenario.planner.items())),
        scenario.nominal(),
        scenario.period_ns,
        scenario.samples,
        scenario.windows,
        VARIANTS[controller].tracks,
    )


def shared_inputs(scenario: Scenario, controller: str, parts: LoopParts) -> SharedInputs:
    """The shared arrays of ``scenario`` / ``controller``, from ``parts`` (freshly built by
    :func:`~ehs_workbench.setup_loop.build_loop`: its planner is stepped here)."""
    variant = VARIANTS[controller]
    n, dt, period = scenario.samples, scenario.period, scenario.period_ns
    t, x1d, x1d_dot, r = (np.empty(n) for _ in range(4))
    reference, planner, rho_of_t = parts.reference, parts.planner, parts.paper_rho
    rho = np.empty(n)
    for k in range(n):
        tk = sample_time(k, period)
        ref = reference.at(tk)
        plan = planner.step(ref.position, ref.velocity, dt)
        xd, xd_dot, _ = variant.tracked(ref, plan)
        t[k], x1d[k], x1d_dot[k], r[k], rho[k] = tk, xd, xd_dot, ref.position, rho_of_t(tk)
    k_os = last_jump(t, r)
    sign = float(np.sign(r[k_os] - r[k_os - 1])) if k_os >= 0 else 0.0
    final = float(r[-1]) if n else 0.0
    finite = r[np.isfinite(r)]
    travel = float(np.ptp(finite)) if finite.size else 0.0
    theta0 = parts.plant.measure().theta  # the plant starts at rest
    eps0 = abs(theta0 - float(x1d[0])) if n else 0.0
    bound = DIVERGENCE_MARGIN + travel + (eps0 if math.isfinite(eps0) else 0.0)
    mask = window_mask(t, scenario.windows).astype(np.uint8)
    return SharedInputs(t, x1d, x1d_dot, r, rho, mask, k_os, sign, final, bound)
