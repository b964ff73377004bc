# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Does delay compensation extend the command latency the proposed controller tolerates?
(docs/notes/2026-realtime-notebook.md, *Delay compensation*.)

Offline, deterministic: the scenario's loop with a fixed command latency ``tau`` (DAC
written on arrival, :class:`ehs_workbench.latency.CommandPath`), once as it is and once with
the controller fed the state *predicted to the instant its command takes effect*: from the
measured x1, x3 and the estimated x2 at ``t_k``, the nominal model (eq 4) with the
estimated lumped disturbances d̂1, d̂2 held, integrated (RK4, ≤ 0.25 ms steps) over
``[t_k, t_k + tau]`` under the commands still in flight, and the tracked reference moved
ahead by ``tau`` along its velocity. Prints Me over the last 2 s [1e-4 rad] and
max |x1 − x1d|/ρ (ρ of the paper) per latency, or when it diverged::

    .venv/bin/python bench/study_delay_compensation.py case1 0.002,0.0025,0.003,0.004
"""

from __future__ import annotations

import itertools
import math
import sys
from dataclasses import replace

import numpy as np

from ehs_controller.variants import VARIANTS
from ehs_plant.simulator import Disturbance, State, derivative, rk4_step
from ehs_runtime.model import ModelParams, x3_from_pressures
from ehs_runtime.timebase import sample_time
from ehs_workbench.latency import CommandPath, LatencyParams
from ehs_workbench.scenario import load_scenario
from ehs_workbench.setup_loop import build_loop

_NO_DISTURBANCE = Disturbance()
_MAX_STEP = 2.5e-4  # [s] RK4 step of the prediction


def predict(
    x: State, d1: float, d2: float, pieces: list[tuple[float, float]], p: ModelParams
) -> State:
    """``x`` carried over ``pieces`` (duration [s], valve input [V]) with d̂1, d̂2 held."""
    for h, u in pieces:
        if h <= 0.0:
            continue

        def f(_t: float, s: State, u: float = u) -> State:
            dx, _clamped = derivative(0.0, s, u, p, _NO_DISTURBANCE)
            return (dx[0], dx[1] + d1, dx[2] + d2)

        n = max(1, math.ceil(h / _MAX_STEP))
        for _ in range(n):
            x = rk4_step(f, 0.0, x, h / n)
    return x


def in_flight(t: float, tau: float, sent: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The valve inputs over ``[t, t + tau]`` from the commands sent (effect time, volts)."""
    edges = sorted({t, t + tau, *[e for e, _u in sent if t < e < t + tau]})
    pieces = []
    for a, b in itertools.pairwise(edges):
        u_ab = 0.0
        for effect, u in sent:
            if effect <= a + 1e-12:
                u_ab = u
        pieces.append((b - a, u_ab))
    return pieces


def run(case: str, controller: str, tau: float, compensate: bool) -> str:
    scenario = load_scenario(case)
    if tau > 0.0:
        scenario = replace(scenario, latency=LatencyParams(fixed=tau))
    parts = build_loop(scenario, controller)
    plant, estimator, planner, ctrl = parts.plant, parts.estimator, parts.planner, parts.controller
    p, variant, dt = parts.nominal, VARIANTS[controller], scenario.period
    path = CommandPath(scenario.latency, dt) if scenario.latency is not None else None
    u_applied, sent, worst, errors = 0.0, [], 0.0, []
    for k in range(scenario.samples):
        t = sample_time(k, scenario.period_ns)
        y = plant.measure()
        x3m = x3_from_pressures(y.p_a, y.p_b, p)
        try:
            est = (
                estimator.reset(y.theta, x3m)
                if k == 0
                else estimator.step(y.theta, x3m, u_applied, dt)
            )
        except ValueError:
            return f'diverged at {t:.3f} s'
        ref = parts.reference.at(t)
        plan = planner.step(ref.position, ref.velocity, dt)
        xd, xd_dot, _xd_ddot = variant.tracked(ref, plan)
        rho = parts.paper_rho(t)
        worst = max(worst, abs(y.theta - xd) / rho)
        errors.append(abs(y.theta - ref.position))
        x: State = (y.theta, est.x2_hat, variant.x3(x3m, est.x3_hat))
        t_ctrl = t
        if compensate and k > 0:
            x = predict(x, est.d1_hat, est.d2_hat, in_flight(t, tau, sent), p)
            xd, t_ctrl = xd + xd_dot * tau, t + tau
        u = ctrl.step(t_ctrl, xd, xd_dot, x[0], x[1], x[2], est.d1_hat, est.d2_hat, dt)
        if not math.isfinite(u):
            return f'diverged at {t:.3f} s'
        sent = [*sent[-7:], (t + tau, u)]
        if path is None:
            u_applied = plant.step(u, dt)
        else:
            path.submit(k, u)
            u_applied = path.advance(plant, k)
    tail = np.array(errors[-round(2.0 / dt) :])
    return f'Me {tail.max() * 1e4:5.2f}  max|e|/rho {worst:.2f}'


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__)
        return 2
    case, taus = argv[0], [float(v) for v in argv[1].split(',')]
    controller = argv[2] if len(argv) > 2 else 'proposed'
    for tau in taus:
        for compensate in (False, True):
            label = 'predicted' if compensate else 'as is'
            print(
                f'{case} {controller} tau {tau * 1e3:.1f} ms {label:9}: '
                f'{run(case, controller, tau, compensate)}',
                flush=True,
            )
    return 0


if __name__ == '__main__':
    raise SystemExit(main(sys.argv[1:]))
