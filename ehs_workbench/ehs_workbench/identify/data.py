# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""An identification experiment read from a bag: the sensors and the applied valve input on
the sample grid (docs/identification.md §3).

What the fit needs of a run, and nothing else:

- the encoder angle θ and the chamber pressures P1, P2 at each sample instant ``t_k``
  (NaN where the bag lost a sample: the fit leaves it out);
- the valve input applied over each period ``[t_k, t_(k+1)]``: ``valve/applied`` (stamp
  ``t_k``) gives the value before and after a switch inside the period and the switch's offset
  (a real-time bag), or the period's mean (lockstep, where the valve switches on the grid). It
  is held on :data:`SUBSTEPS` sub-intervals of each period as their exact time average, so
  latency and a switch inside a period are the bag's, not a model's;
- the pressure noise variance the sensors state (``FluidPressure.variance``), and ``sim/truth``
  where the bag has it (the velocity it reports only as a check).

Bad input is refused with one line (:class:`ExperimentError`): a bag without pressures, a cut
bag (too few whole segments), a bag whose valve input never moves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ehs_runtime import contract, wire
from ehs_runtime.errors import EhsError
from ehs_runtime.timebase import NS_PER_S
from ehs_workbench.bag.errors import BagFormatError
from ehs_workbench.bag.format import node_parameters_in
from ehs_workbench.bag.reader import raw_messages, read_metadata

__all__ = ['Experiment', 'ExperimentError', 'read_experiment', 'substep_inputs']

_JOINT = contract.JOINT_NAME.encode()
_DETAIL = [name.encode() for name in contract.APPLIED_DETAIL_NAMES]
_X2 = contract.TRUTH_NAMES.index('x2')


class ExperimentError(EhsError):
    """A bag that cannot be identified from (one line: what is missing)."""


@dataclass
class Experiment:
    """One bag's sensors and applied input on its sample grid ``t_k = k·T`` (k = 0 … N−1).

    Attributes
    ----------
    path : the bag.
    scenario : the scenario name the bag names.
    period : T [s].
    theta, p_a, p_b : encoder [rad] and chamber pressures [Pa] at ``t_k`` (NaN: lost).
    u_before, u_after : the input over ``[t_k, t_(k+1)]`` [V] before and after a switch inside
        it (equal where it did not switch); NaN where the bag has no report of that period.
    switch : the switch's offset after ``t_k`` as a fraction of T (0: no switch inside).
    pressure_variance : the variance the pressure messages state [Pa²] (0: not stated).
    velocity : ``sim/truth`` velocity at ``t_k`` [rad/s] (NaN: not in the bag).
    board_config : the board.yaml of the valve driver that recorded it ('' = the installed
        one); None: not a board's bag (the simulated plant).
    """

    path: Path
    scenario: str
    period: float
    theta: np.ndarray
    p_a: np.ndarray
    p_b: np.ndarray
    u_before: np.ndarray
    u_after: np.ndarray
    switch: np.ndarray
    pressure_variance: float
    velocity: np.ndarray
    board_config: str | None = None

    @property
    def samples(self) -> int:
        return int(self.theta.size)

    @property
    def t(self) -> np.ndarray:
        """``t_k`` [s] from the first sample."""
        return np.arange(self.samples) * self.period


def _applied(buf: bytes) -> tuple[int, tuple[float, float, float]]:
    """``(stamp, (before, after, switch offset [s]))`` of a ``valve/applied`` message."""
    t_ns, names, _p, _v, effort = wire.read_joint_state(buf)
    if len(names) >= 4 and names[:4] == _DETAIL[:4]:
        offset = effort[3]
        if math.isfinite(offset):
            return t_ns, (effort[1], effort[2], offset)
        return t_ns, (effort[2], effort[2], 0.0)
    mean = wire.labelled(names, effort, _DETAIL[0])
    return t_ns, (mean, mean, 0.0)


def _read_series(path: Path) -> tuple[dict[str, dict[int, Any]], float]:
    keys = {
        contract.TOPIC_ENCODER: 'theta',
        contract.TOPIC_PRESSURE_A: 'p_a',
        contract.TOPIC_PRESSURE_B: 'p_b',
        contract.TOPIC_VALVE_APPLIED: 'applied',
        contract.TOPIC_SIM_TRUTH: 'truth',
    }
    topics = {contract.resolve(key, contract.NAMESPACE): name for key, name in keys.items()}
    series: dict[str, dict[int, Any]] = {name: {} for name in keys.values()}
    variance = 0.0
    value: Any
    for topic, _type, raw in raw_messages(path, list(topics)):
        name = topics[topic]
        try:
            if name in ('p_a', 'p_b'):
                t_ns, value, var = wire.read_fluid_pressure(raw)
                variance = max(variance, var) if math.isfinite(var) else variance
            elif name == 'applied':
                t_ns, value = _applied(raw)
            else:
                t_ns, names, position, _v, _e = wire.read_joint_state(raw)
                value = (
                    wire.labelled(names, position, _JOINT)
                    if name == 'theta'
                    else (position[_X2] if len(position) > _X2 else math.nan)
                )
        except wire.MalformedMessageError as exc:
            raise BagFormatError(f'{path}: a {topic} message is malformed: {exc}') from None
        series[name][t_ns] = value
    return series, variance


def _period(path: Path, stamps: list[int]) -> int:
    steps = np.diff(np.asarray(stamps, dtype=np.int64))
    if steps.size == 0:
        raise ExperimentError(f'{path}: one encoder sample: not an experiment')
    period = int(np.min(steps[steps > 0])) if np.any(steps > 0) else 0
    if period <= 0:
        raise ExperimentError(f'{path}: the encoder stamps do not advance')
    return period


def read_experiment(path: str | Path) -> Experiment:
    """Read one bag (raises :class:`ExperimentError` or :class:`BagFormatError`)."""
    path = Path(path)
    meta = read_metadata(path)
    custom = dict(meta.get('custom_data') or {})
    series, variance = _read_series(path)
    for name, topic in (
        ('theta', contract.TOPIC_ENCODER),
        ('p_a', contract.TOPIC_PRESSURE_A),
        ('p_b', contract.TOPIC_PRESSURE_B),
        ('applied', contract.TOPIC_VALVE_APPLIED),
    ):
        if not series[name]:
            raise ExperimentError(
                f'{path}: no {contract.resolve(topic, contract.NAMESPACE)} messages: the '
                'identification needs the encoder, both chamber pressures and the applied '
                'valve input'
            )
    stamps = sorted(series['theta'])
    period_ns = _period(path, stamps)
    origin = stamps[0]
    n = (stamps[-1] - origin) // period_ns + 1

    def grid(values: dict[int, Any], shift: int = 0, width: int = 0) -> np.ndarray:
        out = np.full((n, width) if width else n, np.nan)
        for stamp, value in values.items():
            k, rest = divmod(stamp - origin, period_ns)
            if rest == 0 and 0 <= k < n:
                out[k] = value
        return out

    applied = grid(series['applied'], width=3)
    return Experiment(
        path=path,
        scenario=str(custom.get('scenario', '')),
        period=period_ns / NS_PER_S,
        theta=grid(series['theta']),
        p_a=grid(series['p_a']),
        p_b=grid(series['p_b']),
        u_before=applied[:, 0],
        u_after=applied[:, 1],
        switch=np.clip(np.nan_to_num(applied[:, 2] / (period_ns / NS_PER_S)), 0.0, 1.0),
        pressure_variance=variance,
        velocity=grid(series['truth']),
        board_config=_board_config(custom),
    )


def _board_config(custom: dict[str, Any]) -> str | None:
    """The valve driver's ``board_config`` in the bag's parameters (None: no driver)."""
    driver = node_parameters_in(str(custom.get('params', '')), 'valve_driver')
    return None if driver is None else str(driver.get('board_config', '') or '')


def substep_inputs(exp: Experiment, substeps: int) -> np.ndarray:
    """The applied input on ``substeps`` equal sub-intervals of each period, shape
    ``(N, substeps)`` [V]: each sub-interval's exact time average of the held input (the
    switch falls inside at most one of them)."""
    edges = np.linspace(0.0, 1.0, substeps + 1)
    lo, hi = edges[:-1][None, :], edges[1:][None, :]
    s = exp.switch[:, None]
    before_share = np.clip((s - lo) / (hi - lo), 0.0, 1.0)
    return before_share * exp.u_before[:, None] + (1.0 - before_share) * exp.u_after[:, None]
