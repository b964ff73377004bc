# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The compiled estimators (ehs_workbench.batch.observers) against the scalar cores.

The expectation is the scalar estimator of ehs_observers.estimators itself: both are driven by
the same inputs (recorded from closed-loop runs of case 1 and case 2, and synthetic ones) and
every output and the clamp count must be equal (``==``) at every sample. The compiled side runs
in a compiled loop, as the batch engine calls it.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
import pytest

from ehs_observers.deso import Deso
from ehs_observers.estimators import (
    ESTIMATOR_KINDS,
    EsmoLeso,
    Estimator,
    make_estimator,
    pieces,
)
from ehs_observers.leso import Leso
from ehs_observers.params import ObserverParams
from ehs_runtime.config import load_model
from ehs_runtime.model import ModelParams
from ehs_workbench.batch import observers as bo
from ehs_workbench.offline import run_offline
from ehs_workbench.scenario import load_scenario
from ehs_workbench.setup_loop import estimator_params

KINDS = {'esmo_leso': 'proposed', 'deso': 'deso_bc', 'seso': 'seso_bc'}
T = 1.0e-3  # the period of case 1 and case 2 (checked in the fixture)
FIELDS = ('x2_hat', 'd1_hat', 'x3_hat', 'd2_hat', 'clamp_count')

Inputs = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


@numba.njit
def _batch_run(
    kind: int, p: np.ndarray, x1: np.ndarray, x3: np.ndarray, u_prev: np.ndarray, dt: np.ndarray
) -> np.ndarray:
    """The compiled estimator over a sequence: row k = (x̂2, d̂1, x̂3, d̂2, clamps) at k."""
    out = np.empty((x1.size, 5))
    s = np.zeros(bo.STATE_SIZE)
    for k in range(x1.size):
        if k == 0:
            r = bo.estimator_reset(kind, p, s, x1[0], x3[0])
        else:
            r = bo.estimator_step(kind, p, s, x1[k], x3[k], u_prev[k], dt[k])
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = r
        out[k, 4] = bo.estimator_clamps(kind, s)
    return out


def _scalar_run(est: Estimator, x1: Any, x3: Any, u_prev: Any, dt: Any) -> np.ndarray:
    """The scalar estimator over the same sequence, as ehs_workbench.offline calls it."""
    out = np.empty((len(x1), 5))
    for k in range(len(x1)):
        if k == 0:
            e = est.reset(x1[0], x3[0])
        else:
            e = est.step(x1[k], x3[k], u_prev[k], dt[k])
        out[k] = (e.x2_hat, e.d1_hat, e.x3_hat, e.d2_hat, est.clamp_count)
    return out


def _assert_same(scalar: np.ndarray, batch: np.ndarray) -> None:
    diff = scalar != batch
    if diff.any():
        k, j = np.argwhere(diff)[0]
        raise AssertionError(
            f'{int(diff.sum())} values differ; first at sample {k}, {FIELDS[j]}: '
            f'scalar {scalar[k, j]!r}, batch {batch[k, j]!r}'
        )


def _compare(make: Any, inputs: Inputs) -> np.ndarray:
    """Run a fresh estimator from ``make()`` scalar and compiled on ``inputs``, require equality
    and return the scalar rows."""
    est = make()
    kind, p = bo.pack_estimator(make())
    scalar = _scalar_run(est, *(a.tolist() for a in inputs))
    batch = _batch_run(kind, p, *inputs)
    assert np.isfinite(scalar).all()
    _assert_same(scalar, batch)
    return scalar


@pytest.fixture(scope='module')
def recorded() -> dict[tuple[str, str], Inputs]:
    """(x1, x3_meas, u_prev, dt) of the closed-loop runs, keyed by (case, estimator kind);
    ``u_prev[k]`` is the command applied over ``[t_(k−1), t_k]``."""
    runs = {}
    for case in ('case1', 'case2'):
        scenario = load_scenario(case)
        assert scenario.period == T
        for kind, controller in KINDS.items():
            sig = run_offline(scenario, controller).signals
            u_prev = np.concatenate(([0.0], sig['u_applied'][:-1]))
            dt = np.full(sig['x1'].size, scenario.period)
            runs[case, kind] = (sig['x1'].copy(), sig['x3_meas'].copy(), u_prev, dt)
    return runs


def _nominal() -> ModelParams:
    return load_model()


def _params(**values: Any) -> ObserverParams:
    return estimator_params({}).with_values(values)


def test_kinds_are_numbered_as_estimator_kinds() -> None:
    assert ESTIMATOR_KINDS.index('esmo_leso') == bo.KIND_ESMO_LESO
    assert ESTIMATOR_KINDS.index('deso') == bo.KIND_DESO
    assert ESTIMATOR_KINDS.index('seso') == bo.KIND_SESO
    for name in ESTIMATOR_KINDS:
        kind, p = bo.pack_estimator(make_estimator(name, _nominal(), _params()))
        assert kind == ESTIMATOR_KINDS.index(name)
        assert p.shape == (bo.PARAM_SIZE,)
        assert p.dtype == np.float64


def test_python_level_calls() -> None:
    """The njit functions called from Python return floats equal to the scalar estimates."""
    for name in ESTIMATOR_KINDS:
        est = make_estimator(name, _nominal(), _params())
        kind, p = bo.pack_estimator(est)
        s = np.zeros(bo.STATE_SIZE)
        e = est.reset(0.1, 30.0)
        want = (e.x2_hat, e.d1_hat, e.x3_hat, e.d2_hat)
        assert bo.estimator_reset(kind, p, s, 0.1, 30.0) == want
        for k in range(1, 50):
            e = est.step(0.1 + 1e-4 * k, 30.0 - k, 0.5 - 0.02 * k, T)
            got = bo.estimator_step(kind, p, s, 0.1 + 1e-4 * k, 30.0 - k, 0.5 - 0.02 * k, T)
            assert got == (e.x2_hat, e.d1_hat, e.x3_hat, e.d2_hat)
            assert all(isinstance(v, float) for v in got)
            assert bo.estimator_clamps(kind, s) == est.clamp_count


@pytest.mark.parametrize('case', ['case1', 'case2'])
@pytest.mark.parametrize('kind', ESTIMATOR_KINDS)
def test_recorded_closed_loop(
    recorded: dict[tuple[str, str], Inputs], case: str, kind: str
) -> None:
    """Each kind on the inputs of its own controller's closed-loop run (10 000 samples), with
    the scenario's observer parameters."""
    scenario = load_scenario(case)
    params = estimator_params(scenario.observers)
    _compare(lambda: make_estimator(kind, _nominal(), params), recorded[case, kind])


@pytest.mark.parametrize('kind', ESTIMATOR_KINDS)
def test_deviated_model(recorded: dict[tuple[str, str], Inputs], kind: str) -> None:
    model = load_model().with_overrides(
        {
            'J': 0.26,
            'B': 70.0,
            'Af': 14.0,
            'beta_e': 5.5e8,
            'kt': 1.3e-8,
            'Ps': 9.0e6,
            'friction_gain': 60.0,
            'sqrt_floor': 5.0e3,
        }
    )
    _compare(lambda: make_estimator(kind, model, _params()), recorded['case2', kind])


PARAMS = {
    'held, 7 sub-steps': dict(
        omega1=300.0,
        ell1=20.0,
        delta=2.0e-3,
        omega2=600.0,
        omega_deso=700.0,
        omega_seso=350.0,
        substeps=7,
        interpolate=False,
    ),
    'interpolated, 3 sub-steps': dict(
        omega1=520.0, ell1=5.0, delta=1.0e-3, omega2=250.0, omega_deso=300.0, substeps=3
    ),
    'held, defaults': dict(interpolate=False),
}


@pytest.mark.parametrize('values', PARAMS.values(), ids=PARAMS.keys())
@pytest.mark.parametrize('kind', ESTIMATOR_KINDS)
def test_observer_params(
    recorded: dict[tuple[str, str], Inputs], kind: str, values: dict[str, Any]
) -> None:
    params = _params(**values)
    x1, x3, u_prev, dt = (a[:4000] for a in recorded['case1', kind])
    _compare(lambda: make_estimator(kind, _nominal(), params), (x1, x3, u_prev, dt))


#: Intervals [s] around and above the period: 1, 2, 3 and 4 parts, the ceil's edges.
INTERVALS = T * np.array([1.0, 2.5, 0.4, 2.0, 3.7, 1.0 + 1e-10, 1.0000001, 1.0, 0.999999, 2.5])


@pytest.mark.parametrize('interpolate', [True, False])
@pytest.mark.parametrize('kind', ESTIMATOR_KINDS)
def test_long_intervals(
    recorded: dict[tuple[str, str], Inputs], kind: str, interpolate: bool
) -> None:
    """Intervals of 2.5·T and others are integrated in ``pieces(dt)`` parts."""
    assert [pieces(d) for d in INTERVALS] == [1, 3, 1, 2, 4, 1, 2, 1, 1, 3]
    x1, x3, u_prev, _ = (a[:3000] for a in recorded['case2', kind])
    dt = np.resize(INTERVALS, x1.size)
    params = _params(interpolate=interpolate)
    _compare(lambda: make_estimator(kind, _nominal(), params), (x1, x3, u_prev, dt))


def _clamping_inputs(model: ModelParams, samples: int) -> Inputs:
    """Inputs that take ``Ps − sgn(u)·P_L`` below the floor now and then: ``x3`` and the
    acceleration of ``x1`` swing to 1.6 times the limit, ``u`` changes sign (and is 0 at
    times), some intervals are 2.5·T."""
    x3_limit = (model.Ps - model.sqrt_floor) * model.x3_per_pa
    t = np.arange(samples) * T
    w = 2.0 * math.pi * 4.0
    x1 = 1.6 * x3_limit / (w * w) * np.sin(w * t)
    x3 = 1.6 * x3_limit * np.sin(2.0 * math.pi * 3.0 * t + 0.3)
    u_prev = np.round(8.0 * np.sin(2.0 * math.pi * 7.0 * t), 1)
    dt = np.where(np.arange(samples) % 7 == 3, 2.5 * T, T)
    return x1, x3, u_prev, dt


@pytest.mark.parametrize('kind', ESTIMATOR_KINDS)
def test_g3_clamps(kind: str) -> None:
    model = _nominal()
    x1, x3, u_prev, dt = _clamping_inputs(model, 2000)
    assert (u_prev == 0.0).any()
    assert (u_prev < 0.0).any()
    x3_0 = 1.2 * (model.Ps - model.sqrt_floor) * model.x3_per_pa  # SESO: clamps from x̂3 = x3_0
    x3[0] = x3_0
    scalar = _compare(lambda: make_estimator(kind, model, _params()), (x1, x3, u_prev, dt))
    clamps = scalar[:, 4]
    assert clamps[1] >= 1.0
    assert 100 < clamps[-1] < x1.size  # clamped often, not always
    assert (np.diff(clamps) == 3.0).any()  # a 2.5·T interval clamped in each of its 3 parts


@pytest.mark.parametrize('kind', ESTIMATOR_KINDS)
def test_zero_command_takes_the_positive_root(kind: str) -> None:
    """``u = 0`` (and −0.0) selects ``Ps − P_L`` as ``u ≥ 0`` does: with ``x3`` (or the
    acceleration of ``x1``) held above the limit, it clamps."""
    model = _nominal()
    a = 1.3 * (model.Ps - model.sqrt_floor) * model.x3_per_pa
    t = np.arange(300) * T
    x1 = 0.05 + 0.5 * a * t * t
    x3 = np.full(t.size, a)
    u_prev = np.where(np.arange(t.size) % 2 == 0, 0.0, -0.0)
    dt = np.full(t.size, T)
    scalar = _compare(lambda: make_estimator(kind, model, _params()), (x1, x3, u_prev, dt))
    assert scalar[-1, 4] > 0.0


def test_a_one_ulp_change_is_detected(recorded: dict[tuple[str, str], Inputs]) -> None:
    """The comparison can fail: a gain one ulp off changes some output somewhere."""
    inputs = tuple(a[:2000] for a in recorded['case2', 'esmo_leso'])
    est = make_estimator('esmo_leso', _nominal(), _params())
    kind, p = bo.pack_estimator(make_estimator('esmo_leso', _nominal(), _params()))
    p[bo.P_L1] = np.nextafter(p[bo.P_L1], np.inf)
    scalar = _scalar_run(est, *(a.tolist() for a in inputs))
    with pytest.raises(AssertionError, match='values differ'):
        _assert_same(scalar, _batch_run(kind, p, *inputs))


class _Subclassed(EsmoLeso):
    __slots__ = ()


class _Wrapper:
    def __init__(self, inner: Estimator) -> None:
        self.inner = inner


def _replaced_mechanical() -> EsmoLeso:
    est = EsmoLeso(_nominal(), _params())
    est._mech = Deso(_nominal(), _params())
    return est


def _other_substeps() -> EsmoLeso:
    est = EsmoLeso(_nominal(), _params())
    est._leso = est._clamping = Leso(_nominal(), _params(substeps=4))
    return est


@pytest.mark.parametrize(
    ('make', 'what'),
    [
        (lambda: _Subclassed(_nominal(), _params()), 'class'),
        (lambda: _Wrapper(make_estimator('seso', _nominal(), _params())), 'class'),
        (_replaced_mechanical, 'Deso observer'),
        (_other_substeps, 'different substeps'),
    ],
)
def test_unsupported_estimators_raise(make: Any, what: str) -> None:
    with pytest.raises(NotImplementedError, match=what):
        bo.pack_estimator(make())


@numba.njit
def _lanes_run(
    kind: int, p: np.ndarray, x1: np.ndarray, x3: np.ndarray, u_prev: np.ndarray, dt: float,
    stop: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """estimator_step_lanes over sequences, lane j (column j of p; row j of x1, x3, u_prev)
    active until sample stop[j]: out[k, :, j] = the lane's (x̂2, d̂1, x̂3, d̂2, clamps)."""
    lanes, n = x1.shape
    s = np.zeros((bo.STATE_SIZE, lanes))
    w = np.zeros(bo.WORK_SIZE * bo.LANE_STRIDE)
    active = np.ones(lanes, dtype=np.bool_)
    out = np.empty((n, 5, lanes))
    for k in range(n):
        for j in range(lanes):
            active[j] = k < stop[j]
            if k == 0:
                bo.estimator_reset(kind, p[:, j], s[:, j], x1[j, 0], x3[j, 0])
        if k > 0:
            bo.estimator_step_lanes(kind, p, s, x1[:, k], x3[:, k], u_prev[:, k], dt, active, w)
        for j in range(lanes):
            out[k, 0, j], out[k, 1, j] = s[bo.S_X2_HAT, j], s[bo.S_D1_HAT, j]
            out[k, 2, j], out[k, 3, j] = s[bo.S_X3_HAT, j], s[bo.S_D2_HAT, j]
            out[k, 4, j] = bo.estimator_clamps(kind, s[:, j])
    return out


#: How far estimator_step_lanes (vmath.tanh) may part from the scalar estimator (libm's tanh)
#: on the recorded runs, relative to each output's largest magnitude over the run (measured:
#: 1.7e-13 for the ESMO, whose injection tanh(e/δ) has a gain of 1/δ; 2e-15 for the DESO).
LANES_TOLERANCE = 1e-9


@pytest.mark.parametrize('kind', ESTIMATOR_KINDS)
def test_lanes_are_each_estimator_alone(
    recorded: dict[tuple[str, str], Inputs], kind: str
) -> None:
    """Four lanes: case 1's and case 2's inputs with the scenarios' parameters, case 2's with
    other sub-steps, and a lane that stops halfway. Each is the scalar estimator's run within
    LANES_TOLERANCE (clamp counts equal; the SESO, stepped lane by lane with libm, to the bit),
    is the same to the bit when run alone (a lane's bits do not depend on its neighbours), and
    a stopped lane keeps its state."""
    n = 4000
    cases = ('case1', 'case2', 'case2', 'case1')
    substeps = (None, None, 3, None)
    makers = []
    for case, sub in zip(cases, substeps, strict=True):
        params = estimator_params(load_scenario(case).observers)
        if sub is not None:
            params = params.with_values({'substeps': sub})
        makers.append(lambda params=params: make_estimator(kind, _nominal(), params))
    inputs = [tuple(a[:n] for a in recorded[case, kind]) for case in cases]
    x1, x3, u_prev = (np.stack([i[f] for i in inputs]) for f in range(3))
    p = np.ascontiguousarray(np.stack([bo.pack_estimator(m())[1] for m in makers]).T)
    code = bo.pack_estimator(makers[0]())[0]
    stop = np.array([n, n, n, n // 2])
    together = _lanes_run(code, p, x1, x3, u_prev, T, stop)
    for j, make in enumerate(makers):
        alone = _lanes_run(code, p[:, j : j + 1].copy(), x1[j : j + 1], x3[j : j + 1],
                           u_prev[j : j + 1], T, stop[j : j + 1])  # fmt: skip
        assert np.array_equal(together[:, :, j], alone[:, :, 0]), j
        scalar = _scalar_run(make(), *(a.tolist() for a in inputs[j]))
        m = stop[j]
        got = together[:m, :, j]
        assert np.array_equal(got[:, 4], scalar[:m, 4]), j  # clamp counts
        if kind == 'seso':
            _assert_same(scalar[:m], got)
        scale = np.max(np.abs(scalar[:m, :4]), axis=0) + 1e-300
        assert np.max(np.abs(got[:, :4] - scalar[:m, :4]) / scale) <= LANES_TOLERANCE, j
        assert np.array_equal(together[m:, :, j], np.repeat(got[-1:], n - m, axis=0)), j
