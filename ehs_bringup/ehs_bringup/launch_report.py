# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The metrics of one ``ehs_launch`` run, beside the paper's, and its ``--json`` file.

From the run's recorded bag when there is one (:func:`ehs_workbench.analyze.run_result`),
else from what the launcher's monitor collected; the document is the offline study's schema
(:func:`ehs_workbench.report.study_meta`) with ``source: node_graph``. The result carries the
run's ``outcome`` (:func:`ehs_workbench.metrics.run_outcome`): a diverged run's table says
``diverged at t = … s`` and the launcher exits ``EXIT_DIVERGED``.
"""

from __future__ import annotations

from typing import Any

from ehs_bringup.launch_plan import LaunchPlan
from ehs_bringup.launch_run import log
from ehs_runtime.errors import EhsError
from ehs_workbench.report import format_study, study_meta

__all__ = ['report_run']


def report_run(
    monitor: Any,
    plan: LaunchPlan,
    bag_since: float | None,
    cpu: dict[str, float | None] | None = None,
) -> dict[str, Any] | None:
    """Print (and write) the run's metrics: from the recorded bag (``bag_since`` not None:
    a bag is expected), or the monitor's data. Returns the run's result (None: no bag)."""
    from ehs_workbench.offline import write_json

    recorded = bag_since is not None
    if recorded:
        if not plan.bag_path.is_dir():
            log(f'the bag of this run, {plan.bag_path}, was not written')
            return None
        result = _bag_result(plan)
        result['wall_s'] = monitor.wall_s
    else:
        result = monitor.metrics()
    extra: dict[str, Any] = {}
    if plan.realtime:
        extra = _realtime_meta(monitor, plan, recorded, cpu)
    doc = {
        plan.scenario.name: {plan.controller: result},
        'meta': study_meta(
            [plan.scenario],
            source='node_graph',
            compose=bool(plan.compose),
            wall_s=monitor.wall_s,
            steps_per_s=monitor.steps_per_s(),
            **extra,
        ),
    }
    print(format_study(doc))
    if plan.json_path:
        write_json(doc, plan.json_path)
        log(f'wrote {plan.json_path}')
    return result


def _bag_result(plan: LaunchPlan) -> dict[str, Any]:
    """The run's metrics from its bag (``error``: why there are none)."""
    from ehs_workbench.analyze import run_result
    from ehs_workbench.bag.run import load_run

    log(f'metrics from the recorded bag {plan.bag_path}')
    try:
        return run_result(load_run(plan.bag_path))
    except EhsError as exc:  # e.g. a real-time run that never answered a sample
        log(f'no metrics: {exc}')
        return {'error': str(exc)}


def _realtime_meta(
    monitor: Any, plan: LaunchPlan, recorded: bool, cpu: dict[str, float | None] | None
) -> dict[str, Any]:
    """A real-time run's ``meta``: command timing at the actuator, the plant's jitter and
    overruns, the CPU time per process (logged too)."""
    extra: dict[str, Any] = {'realtime': True}
    if recorded:
        from ehs_workbench.timing import bag_timing

        extra.update(bag_timing(plan.bag_path, plan.scenario.period_ns, plan.namespace))
    else:
        extra.update(monitor.timing())
    plant = monitor.last_diagnostics.get('plant', {})
    for key in ('jitter_mean_s', 'jitter_max_s', 'overruns'):
        if key in plant:
            extra[f'plant_{key}'] = float(plant[key])
    extra['cpu_s'] = cpu or {}
    log(
        'command timing at the actuator: late {late_fraction}, latency p50 '
        '{latency_p50_s} s, p99 {latency_p99_s} s, max {latency_max_s} s, '
        '{overruns} overruns'.format(**extra)
    )
    return extra
