# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Speed of the offline closed loop (``ehs_offline``) and its cost split per core.

For every scenario × controller (default: case1, case2 × proposed, deso_bc, seso_bc) at the
installed defaults (plant RK4 ``substeps`` of the scenario, observer sub-steps of
``ehs_observers/config/observers.yaml``), prints

- the wall time of one run of :func:`ehs_workbench.offline.run_offline` (best of ``--repeat``),
  simulated seconds per wall second and whether it meets the issue's budget (one 10 s case
  for one controller in ≤ 2 s);
- the cost split: the same run with each core wrapped in a timing proxy (best of
  ``--repeat``), each core's calls timed by ``perf_counter``: plant
  (``PlantSimulator.step``), estimator (``reset``/``step``), planner (``step``), controller
  (``step``) and the rest (reference, measurement, x3 from the pressures, truth, recording,
  the proxies' overhead), in µs per sample;
- the plant's RK4 steps per sample and the share of them added by the stiffness guard of
  ``ehs_plant.simulator._integrate_held`` (a sub-step with ``h·λ > 0.5`` is split, into at
  most ``_MAX_SPLIT`` steps), counted by wrapping ``math.ceil`` of that module (only called
  when a sub-step is split), and the plant time that the split steps account for (plant time
  × added / total RK4 steps).

Usage::

    PYTHONPATH=ehs_plant:ehs_observers:ehs_planner:ehs_controller:ehs_bringup \\
        .venv/bin/python bench/bench_offline.py [--scenario case1 --controller proposed]
"""

from __future__ import annotations

import argparse
import math
import platform
import time
from typing import Any

import ehs_plant.simulator as plant_simulator
from ehs_controller.variants import VARIANTS
from ehs_workbench.offline import run_offline
from ehs_workbench.scenario import BUILTIN_SCENARIOS, Scenario, load_scenario
from ehs_workbench.setup_loop import build_loop, estimator_params

#: The issue's budget for one case and one controller [s].
BUDGET_S = 2.0
CORES = ('plant', 'estimator', 'planner', 'controller', 'rest')


class _CountingMath:
    """Stand-in for the ``math`` module inside ``ehs_plant.simulator``: counts ``ceil``.

    ``_integrate_held`` calls ``math.ceil`` only for a sub-step the stiffness guard splits,
    into ``ceil(...)`` RK4 steps instead of one.
    """

    def __init__(self) -> None:
        self.splits = 0
        self.added_steps = 0

    def __getattr__(self, name: str) -> Any:
        return getattr(math, name)

    def ceil(self, x: float) -> int:
        m = math.ceil(x)
        cap = getattr(plant_simulator, '_MAX_SPLIT', m)  # the simulator clips m to this
        self.splits += 1
        self.added_steps += min(m, cap) - 1
        return m


class _Timed:
    """Proxy of one core that adds the time of its ``reset``/``step`` calls to ``spent``."""

    def __init__(self, core: Any, name: str, spent: dict[str, float]) -> None:
        self._core = core
        self._name = name
        self._spent = spent

    def __getattr__(self, attr: str) -> Any:
        return getattr(self._core, attr)

    def _timed(self, method: str, *args: Any) -> Any:
        c0 = time.perf_counter()
        out = getattr(self._core, method)(*args)
        self._spent[self._name] += time.perf_counter() - c0
        return out

    def reset(self, *args: Any) -> Any:
        return self._timed('reset', *args)

    def step(self, *args: Any) -> Any:
        return self._timed('step', *args)


def timed_loop(scenario: Scenario, controller: str) -> dict[str, float]:
    """One run of :func:`run_offline` with every core's calls timed; seconds per core.

    The cores are wrapped in :class:`_Timed` proxies, so this is the real loop, not a copy;
    the proxies' own overhead (delegated attribute look-ups such as ``plant.measure``) lands
    in 'rest'.
    """
    spent = dict.fromkeys(CORES, 0.0)
    parts = build_loop(scenario, controller)
    parts.plant = _Timed(parts.plant, 'plant', spent)  # type: ignore[assignment]
    parts.estimator = _Timed(parts.estimator, 'estimator', spent)  # type: ignore[assignment]
    parts.planner = _Timed(parts.planner, 'planner', spent)  # type: ignore[assignment]
    parts.controller = _Timed(parts.controller, 'controller', spent)  # type: ignore[assignment]
    start = time.perf_counter()
    run_offline(scenario, controller, parts)
    total = time.perf_counter() - start
    spent['rest'] = total - sum(spent[c] for c in CORES[:-1])
    spent['total'] = total
    return spent


def count_rk4_steps(scenario: Scenario, controller: str) -> tuple[int, int, int]:
    """(nominal RK4 steps, steps added by the stiffness guard, split sub-steps) of one run."""
    counter = _CountingMath()
    saved = plant_simulator.math
    plant_simulator.math = counter  # type: ignore[assignment]
    try:
        run_offline(scenario, controller)
    finally:
        plant_simulator.math = saved
    nominal = scenario.samples * scenario.plant.substeps
    return nominal, counter.added_steps, counter.splits


def best_wall(scenario: Scenario, controller: str, repeat: int) -> float:
    """Best wall time [s] of ``repeat`` runs of :func:`run_offline`."""
    best = math.inf
    for _ in range(max(1, repeat)):
        start = time.perf_counter()
        run_offline(scenario, controller)
        best = min(best, time.perf_counter() - start)
    return best


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument(
        '--scenario', action='append', help='case1, case2 or a YAML path (repeatable)'
    )
    parser.add_argument('--controller', action='append', help=', '.join(VARIANTS))
    parser.add_argument('--repeat', type=int, default=3, help='timing runs (best is kept)')
    args = parser.parse_args(argv)
    scenarios = [load_scenario(s) for s in (args.scenario or BUILTIN_SCENARIOS)]
    controllers = args.controller or list(VARIANTS)
    obs = estimator_params({})
    print(
        f'offline closed loop (ehs_offline), Python {platform.python_version()} on '
        f'{platform.machine()}; observer RK4 sub-steps {obs.substeps}; best of {args.repeat}; '
        f'budget {BUDGET_S:g} s per case and controller'
    )
    w = max(10, *(len(s.name) for s in scenarios))
    header = (
        f'{"scenario":<{w}} {"controller":<10} {"sim [s]":>7} {"wall [s]":>8} '
        f'{"sim s/wall s":>12} {"<=2 s":>5} | {"plant":>6} {"estim":>6} {"planner":>7} '
        f'{"ctrl":>6} {"rest":>6} [µs/sample] | {"RK4/sample":>10} {"guard +%":>8} {"guard s":>7}'
    )
    print(header)
    print('-' * len(header))
    for scenario in scenarios:
        for controller in controllers:
            wall = best_wall(scenario, controller, args.repeat)
            split = min(
                (timed_loop(scenario, controller) for _ in range(max(1, args.repeat))),
                key=lambda spent: spent['total'],
            )
            nominal, added, _splits = count_rk4_steps(scenario, controller)
            n = scenario.samples
            per = {c: 1e6 * split[c] / n for c in CORES}
            guard_share = added / (nominal + added)
            guard_s = split['plant'] * guard_share
            print(
                f'{scenario.name:<{w}} {controller:<10} {scenario.duration:7.1f} {wall:8.3f} '
                f'{scenario.duration / wall:12.1f} {"yes" if wall <= BUDGET_S else "NO":>5} | '
                f'{per["plant"]:6.1f} {per["estimator"]:6.1f} {per["planner"]:7.1f} '
                f'{per["controller"]:6.1f} {per["rest"]:6.1f}             | '
                f'{(nominal + added) / n:10.1f} {100.0 * added / nominal:8.1f} {guard_s:7.3f}'
            )
    print(
        'plant/estim/planner/ctrl/rest: µs per sample in the instrumented run (perf_counter '
        'around each call; rest = reference, sensors, truth, recording).\n'
        'RK4/sample: plant RK4 steps per 1 ms period (scenario substeps + those the stiffness '
        'guard adds); guard +%: added steps in % of the nominal ones; guard s: plant time of '
        'the added steps (plant time × added/total).'
    )


if __name__ == '__main__':
    main()
