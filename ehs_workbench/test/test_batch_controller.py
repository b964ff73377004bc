# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The compiled controller of the batch engine gives the scalar core's floats bit for bit.

The independent expectation is :class:`ehs_controller.controller.BacksteppingController`
itself: both are driven with the same inputs and every output, ``u``, every counter, the filter
and compensator state and the last values must have identical bits at every sample. Inputs:
those of real closed-loop runs (``run_offline`` on case 1 and case 2 for the three controllers,
case 2 with funnel policy 'restart'), the same perturbed so that the funnel is left (saturation,
violations, restarts), the output clips, ``g3`` clamps, NaN/inf inputs and ``dt ≤ 0``, results
that overflow, resets and restart requests in the middle, and seeded random sequences; a
deviated nominal model and asymmetric funnels as well.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ehs_controller.controller import BacksteppingController
from ehs_controller.variants import VARIANTS
from ehs_runtime.config import config_dir, load_model
from ehs_runtime.errors import ParameterError
from ehs_runtime.model import ModelParams
from ehs_workbench.batch import controller as bc
from ehs_workbench.offline import run_offline
from ehs_workbench.scenario import load_scenario
from ehs_workbench.setup_loop import controller_params

RESTART_CASE = str(config_dir('ehs_workbench') / 'campaigns' / 'case2_funnel_restart.yaml')
PERIOD = 1.0e-3

#: Compared per sample: the scalar controller's attribute and the kernel's state entry.
COLUMNS = (
    ('steps', bc.S_STEPS),
    ('funnel_violations', bc.S_FUNNEL_VIOLATIONS),
    ('funnel_restarts', bc.S_FUNNEL_RESTARTS),
    ('invalid_inputs', bc.S_INVALID_INPUTS),
    ('nonfinite_outputs', bc.S_NONFINITE_OUTPUTS),
    ('g3_clamps', bc.S_G3_CLAMPS),
    ('output_clamps', bc.S_OUTPUT_CLAMPS),
    ('max_funnel_ratio', bc.S_MAX_FUNNEL_RATIO),
    ('epsilon1', bc.S_EPSILON1),
    ('rho', bc.S_RHO),
    ('rho_dot', bc.S_RHO_DOT),
    ('lambda_', bc.S_LAMBDA),
    ('z1', bc.S_Z1),
    ('zeta', bc.S_ZETA),
    ('u', bc.S_U),
)
STATE_COLUMNS = ('x2c', 'x3c', 'xi1', 'xi2')
NAMES = ('returned u', *(name for name, _ in COLUMNS), *STATE_COLUMNS)
KERNEL_INDEX = np.array(
    [index for _, index in COLUMNS] + [bc.S_X2C, bc.S_X3C, bc.S_XI1, bc.S_XI2], dtype=np.intp
)

# Input columns: t, x1d, x1d_dot, x1, x2_hat, x3, d1_hat, d2_hat, dt.
T, X1D, X1D_DOT, X1, X2_HAT, X3, D1_HAT, D2_HAT, DT = range(9)


def _controller(
    name: str, overrides: Mapping[str, Any], model: ModelParams | None = None
) -> BacksteppingController:
    """Built as ehs_workbench.setup_loop.build_loop builds it."""
    nominal = load_model() if model is None else model
    return BacksteppingController(nominal, controller_params(name, overrides))


@functools.cache
def _recorded(scenario_name: str, name: str) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """The controller inputs of one offline run (n x 9), its u and its controller overrides."""
    scenario = load_scenario(scenario_name)
    assert scenario.period == PERIOD
    sig = run_offline(scenario, name).signals
    x3 = VARIANTS[name].x3(sig['x3_meas'], sig['x3_hat'])
    cols = (sig['t'], sig['x1d'], sig['x1d_dot'], sig['x1'], sig['x2_hat'], x3)
    rest = (sig['d1_hat'], sig['d2_hat'], np.full(len(x3), scenario.period))
    return np.column_stack((*cols, *rest)), sig['u'].copy(), dict(scenario.controller)


def _replay(
    ctrl: BacksteppingController,
    inputs: np.ndarray,
    resets: Iterable[int] = (),
    requests: Iterable[int] = (),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Step the scalar controller and the kernel side by side: (scalar rows, kernel rows,
    final kernel state); ``resets``/``requests``: samples before which both are reset / asked
    for a funnel restart."""
    p = bc.pack_controller(ctrl, PERIOD)
    s = np.empty(bc.STATE_SIZE)
    bc.controller_reset(p, s)
    ctrl.reset()
    resets, requests = set(resets), set(requests)
    scalar = np.empty((len(inputs), len(NAMES)))
    kernel = np.empty_like(scalar)
    for k, row in enumerate(inputs.tolist()):
        if k in resets:
            ctrl.reset()
            bc.controller_reset(p, s)
        if k in requests:
            assert bc.controller_request_restart(p, s) == ctrl.request_funnel_restart()
        u = ctrl.step(*row)
        scalar[k, 0] = u
        scalar[k, 1 : 1 + len(COLUMNS)] = [getattr(ctrl, name) for name, _ in COLUMNS]
        scalar[k, 1 + len(COLUMNS) :] = ctrl.state
        kernel[k, 0] = bc.controller_step(p, s, *row)
        kernel[k, 1:] = s[KERNEL_INDEX]
    return scalar, kernel, s


def _assert_bit_identical(scalar: np.ndarray, kernel: np.ndarray) -> None:
    differ = scalar.view(np.int64) != kernel.view(np.int64)
    if differ.any():
        k, j = (int(i) for i in np.argwhere(differ)[0])
        raise AssertionError(
            f'{int(differ.sum())} values differ; first at sample {k}, {NAMES[j]}: '
            f'scalar {scalar[k, j]!r}, kernel {kernel[k, j]!r}'
        )


def _check(
    ctrl: BacksteppingController, inputs: np.ndarray, **events: Iterable[int]
) -> np.ndarray:
    """Replay and require identical bits; the kernel's rows (columns: :data:`NAMES`)."""
    scalar, kernel, _ = _replay(ctrl, inputs, **events)
    _assert_bit_identical(scalar, kernel)
    assert all(math.isfinite(u) for u in kernel[:, 0])
    return kernel


def _counted(rows: np.ndarray, counter: str) -> list[int]:
    """The samples at which ``counter`` went up (a reset sets it back to 0)."""
    values = rows[:, NAMES.index(counter)]
    return np.flatnonzero(np.diff(values, prepend=0.0) > 0.0).tolist()


RUNS = [
    (case, name) for case in ('case1', 'case2') for name in ('proposed', 'deso_bc', 'seso_bc')
] + [(RESTART_CASE, 'proposed')]


@pytest.mark.parametrize(
    ('scenario_name', 'name'), RUNS, ids=[f'{Path(c).stem}-{n}' for c, n in RUNS]
)
def test_recorded_closed_loop_runs(scenario_name: str, name: str) -> None:
    inputs, u_recorded, overrides = _recorded(scenario_name, name)
    ctrl = _controller(name, overrides)
    scalar, kernel, s = _replay(ctrl, inputs)
    # The replay is the run: the scalar core gives the recorded commands again.
    assert scalar[:, 0].tolist() == u_recorded.tolist()
    _assert_bit_identical(scalar, kernel)
    assert s[bc.S_STEPS] == len(inputs)


def _edge_inputs(base: np.ndarray, overflow_e1: bool) -> np.ndarray:
    """``base`` perturbed: invalid and overflowing samples, funnel exits, g3 clamps, time
    running backwards (see the comments for the samples)."""
    x = base.copy()
    x[0, X2_HAT] = math.nan  # sample 0 invalid
    x[1, D1_HAT], x[1, D2_HAT] = 1.0e308, -1.0e308  # then non-finite: still no start
    x[1500:1520, X1] += 0.05  # out of the (shrunk) funnel for a while
    x[2500, X1] += 0.3  # a single large exit
    x[3000:3300, X1] -= np.linspace(0.0, 0.5, 300)  # a slow exit below
    x[3500, DT] = 0.0
    x[3501, DT] = -1.0e-3
    x[3502, T] = math.inf
    x[3503, X3] = -math.inf
    x[3504, X1], x[3504, X1D] = 1.0e308, 1.0e308  # the input sum overflows: invalid
    x[3505, D1_HAT] = math.nan
    side = np.where(np.arange(100) // 10 % 2 == 0, 1.0, -1.0)
    x[3600:3700, X3] = side * 1.5 * 2900.0  # |P_L| = 1.5·Ps (Ps·Dm/J = 2900 rad/s²), and
    x[3600:3700, D2_HAT] = -side * 1.0e8  # d̂2 pushes sgn u to its side: the root of g3 clamps
    x[4000:4006, T] = x[0, T] - 1.0  # before the origin: τ clamped at 0
    if overflow_e1:  # finite inputs, ε1 = inf (the scalar core raises under 'restart')
        x[6000, X1], x[6000, X1D] = 1.0e308, -1.0e308
    x[7000, X1D_DOT], x[7000, D1_HAT] = -1.7e308, 1.7e308  # x2c' and α2 overflow
    x[9000:9010, X1] += 2.0
    x[9500, X1] += 1.0e6  # a restart to a huge ρ
    return x


#: Resets after the events that leave the (open-loop replayed) controller far off, and
#: restart requests (no effect under policy 'fixed').
RESETS = (1600, 2600, 3400, 3550, 3800, 4100, 6001, 7001, 8000, 9100)
REQUESTS = (5000, 5001, 8500)

EDGE_CONFIGS = [
    ('proposed', {}, True),
    ('proposed', {'funnel_policy': 'restart'}, False),
    (
        'proposed',
        {
            'funnel_policy': 'restart',
            'v_lower': 0.5,
            'v_upper': 2.0,
            'lambda_margin': 0.01,
            'restart_fill': 0.3,
            'restart_threshold': 0.7,
        },
        False,
    ),
    ('proposed', {'v_lower': 2.0, 'v_upper': 0.25, 'u_limit': 5.0}, True),
    ('deso_bc', {}, True),
    ('seso_bc', {'funnel_policy': 'restart', 'u_limit': 20.0}, True),
]


@pytest.mark.parametrize(('name', 'overrides', 'overflow_e1'), EDGE_CONFIGS)
def test_edge_cases(name: str, overrides: dict[str, Any], overflow_e1: bool) -> None:
    base, _, _ = _recorded('case2', 'proposed')
    ctrl = _controller(name, overrides)
    rows = _check(ctrl, _edge_inputs(base, overflow_e1), resets=RESETS, requests=REQUESTS)
    invalid = [0, 3500, 3501, 3502, 3503, 3504, 3505]
    assert _counted(rows, 'invalid_inputs') == invalid
    assert rows[invalid, 0].tolist() == [0.0] * len(invalid)
    assert {1, 7000} <= set(_counted(rows, 'nonfinite_outputs'))
    assert any(3600 <= k < 3700 for k in _counted(rows, 'g3_clamps'))
    exits = _counted(rows, 'funnel_restarts' if ctrl._restart else 'funnel_violations')
    for start, stop in ((1500, 1520), (2500, 2501), (3000, 3300), (9000, 9010), (9500, 9501)):
        assert any(start <= k < stop for k in exits), (start, stop)
    if ctrl._restart:
        assert {5000, 8500} <= set(exits)
    if 'u_limit' in overrides:
        assert _counted(rows, 'output_clamps')


def test_other_settings_on_recorded_inputs() -> None:
    # Case 1's raw step (the baselines track it) under PPC: the funnel is left at 5 s.
    inputs, _, _ = _recorded('case1', 'deso_bc')
    assert _counted(_check(_controller('proposed', {}), inputs), 'funnel_violations')
    rows = _check(_controller('proposed', {'funnel_policy': 'restart'}), inputs)
    assert _counted(rows, 'funnel_restarts')
    assert _counted(rows, 'g3_clamps')
    inputs, _, _ = _recorded('case2', 'proposed')
    rows = _check(_controller('proposed', {'u_limit': 1.0}), inputs)
    assert _counted(rows, 'output_clamps')
    deviated = load_model().with_overrides(
        {'J': 0.25, 'B': 100.0, 'Af': 12.0, 'beta_e': 4.2e8, 'kt': 1.3e-8, 'Ct': 2.0e-12}
    )
    _check(_controller('proposed', {}, deviated), inputs)
    inputs, _, _ = _recorded('case1', 'deso_bc')
    floor = load_model().with_overrides({'sqrt_floor': 9.0e6, 'friction_gain': 30.0})
    rows = _check(_controller('deso_bc', {'funnel_policy': 'restart'}, floor), inputs)
    assert _counted(rows, 'g3_clamps')


def test_wall_clock_time_origin() -> None:
    inputs, _, _ = _recorded('case1', 'proposed')
    shifted = inputs.copy()
    shifted[:, T] += 1.7e9  # stamps since the epoch: ρ runs from the first sample
    _check(_controller('proposed', {'funnel_policy': 'restart'}), shifted, resets=(5000,))


@pytest.mark.parametrize(
    ('name', 'overrides'),
    [
        ('proposed', {}),
        ('proposed', {'funnel_policy': 'restart', 'k1': 1000.0, 'Tf': 1.0e-3}),  # k1 = 1/Tf
        ('deso_bc', {'u_limit': 50.0, 'k2': 350.0, 'k1': 350.0}),
    ],
)
def test_random_sequences(name: str, overrides: dict[str, Any]) -> None:
    rng = np.random.default_rng(2026)
    n = 4000
    scale = 10.0 ** rng.uniform(-4.0, 0.5, n)  # errors from tiny to far outside the funnel
    x1d = np.cumsum(rng.normal(0.0, 1.0e-3, n))
    inputs = np.column_stack(
        (
            np.arange(n) * PERIOD,
            x1d,
            rng.normal(0.0, 1.0, n),
            x1d + scale * rng.normal(0.0, 1.0, n),
            rng.normal(0.0, 5.0, n),
            rng.normal(0.0, 2.0e3, n),
            rng.normal(0.0, 500.0, n),
            rng.normal(0.0, 5.0e5, n),
            np.full(n, PERIOD),
        )
    )
    rows = _check(_controller(name, overrides), inputs, resets=(2000,))
    assert _counted(rows, 'funnel_violations') or _counted(rows, 'funnel_restarts')


def test_where_the_scalar_core_raises() -> None:
    """Not reproduced (module docstring): a restart from ε1 near the largest double makes ζ
    underflow to 0 and the scalar core divide by it; the kernel returns 0.0 and counts it."""
    ctrl = _controller('proposed', {'funnel_policy': 'restart'})
    p = bc.pack_controller(ctrl, PERIOD)
    s = np.empty(bc.STATE_SIZE)
    bc.controller_reset(p, s)
    first = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, PERIOD)
    assert bc.controller_step(p, s, *first) == ctrl.step(*first)
    huge = (PERIOD, -8.0e307, 0.0, 8.0e307, 0.0, 0.0, 0.0, 0.0, PERIOD)
    with pytest.raises(ZeroDivisionError):
        ctrl.step(*huge)
    assert bc.controller_step(p, s, *huge) == 0.0
    assert s[bc.S_NONFINITE_OUTPUTS] == 1.0
    assert s[bc.S_FUNNEL_RESTARTS] == ctrl.funnel_restarts == 1


def test_one_ulp_in_a_gain_is_seen() -> None:
    """The comparison can fail: k3 one ulp off in the kernel changes the commands."""
    inputs, _, _ = _recorded('case2', 'proposed')
    ctrl = _controller('proposed', {})
    p = bc.pack_controller(ctrl, PERIOD)
    p[bc.P_K3] = np.nextafter(p[bc.P_K3], math.inf)
    s = np.empty(bc.STATE_SIZE)
    bc.controller_reset(p, s)
    rows = inputs[:2000].tolist()
    kernel = [bc.controller_step(p, s, *row) for row in rows]
    assert kernel != [ctrl.step(*row) for row in rows]


def test_pack_and_reset() -> None:
    ctrl = _controller('proposed', {'funnel_policy': 'restart'})
    p = bc.pack_controller(ctrl, PERIOD)
    assert p.shape == (bc.PARAM_SIZE,)
    assert p[bc.P_RESTART] == 1.0
    assert p[bc.P_DT] == PERIOD
    assert p[bc.P_XI1_FROM_W2] == ctrl.coefficients(PERIOD).xi1_from_w2
    s = np.full(bc.STATE_SIZE, 7.0)
    bc.controller_reset(p, s)
    assert s[bc.S_RHO] == ctrl.rho == ctrl.params.rho0
    assert s[bc.S_ZETA] == 1.0
    assert s[bc.S_STEPS] == s[bc.S_FUNNEL_VIOLATIONS] == s[bc.S_MAX_FUNNEL_RATIO] == 0.0
    with pytest.raises(ParameterError):
        bc.pack_controller(ctrl, 0.0)
    assert not bc.controller_request_restart(
        bc.pack_controller(_controller('deso_bc', {}), PERIOD), s
    )
