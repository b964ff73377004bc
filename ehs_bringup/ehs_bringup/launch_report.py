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
from ehs_bringup.launch_run import log, loop_cpu_fraction
from ehs_runtime.errors import EhsError
from ehs_workbench.report import format_study, study_meta

__all__ = ['kept_time', 'report_run', 'verdict_line']


def report_run(
    monitor: Any,
    plan: LaunchPlan,
    bag_since: float | None,
    cpu: dict[str, float | None] | None = None,
) -> tuple[dict[str, Any], dict[str, Any]] | None:
    """Print (and write) the run's metrics: from the recorded bag (``bag_since`` not None:
    a bag is expected), or the monitor's data; in real time the verdict too. Returns the
    run's result and the ``meta`` (None: no bag)."""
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
        extra['max_late'] = plan.max_late
        extra['kept_time'] = kept_time(extra, plan.max_late)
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
    if plan.realtime:
        log(verdict_line(result, doc['meta'], plan.max_late))
    if plan.json_path:
        write_json(doc, plan.json_path)
        log(f'wrote {plan.json_path}')
    return result, doc['meta']


def kept_time(meta: dict[str, Any], max_late: float) -> bool:
    """Whether a real-time run kept time: at most ``max_late`` of its samples late."""
    late = meta.get('late_fraction')
    return late is not None and late <= max_late


def verdict_line(result: dict[str, Any], meta: dict[str, Any], max_late: float) -> str:
    """One line: whether the run kept time, and its outcome (docs/realtime.md)."""
    late = meta.get('late_fraction')
    said = 'unknown' if late is None else f'{100.0 * late:.2f} %'
    timing = (
        f'kept time (late {said} <= --max-late {100.0 * max_late:g} %'
        if kept_time(meta, max_late)
        else f'did NOT keep time (late {said} > --max-late {100.0 * max_late:g} %'
    )
    timing += f', {meta.get("overruns", 0)} overruns)'
    outcome = result.get('outcome', 'unknown')
    what = {'ok': 'the funnel held', 'left_funnel': 'LEFT ITS FUNNEL'}.get(outcome, outcome)
    return f'verdict: {timing}; {what}'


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
    fractions = monitor.engaged_cpu
    extra['cpu_fraction'] = {k: round(v, 4) for k, v in fractions.items()}
    extra['loop_cpu_fraction'] = loop_cpu_fraction(fractions)
    actuator = monitor.last_diagnostics.get(plan.actuator, {})
    extra.update({k: _number(v) for k, v in actuator.items() if k.startswith('loop')})
    log(
        'command timing at the actuator: late {late_fraction}, latency p50 '
        '{latency_p50_s} s, p99 {latency_p99_s} s, max {latency_max_s} s, '
        '{overruns} overruns'.format(**extra)
    )
    if 'loop_path_p50_us' in extra:
        log(
            'the loop (frame in -> command out): p50 {loop_path_p50_us} us, p99 '
            '{loop_path_p99_us} us; busy per sample p50 {loop_busy_p50_us} us, p99 '
            '{loop_busy_p99_us} us'.format(**extra)
        )
    log(f'loop CPU over the engaged run: {extra["loop_cpu_fraction"]} of a core')
    return extra


def _number(value: str) -> Any:
    """A /diagnostics value (a string) as the number it is, else as it is."""
    for kind in (int, float):
        try:
            return kind(value)
        except ValueError:
            pass
    return None if value == 'None' else value
