# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The simulated plant (docs/spec.md §1) against truths derived in this file.

Steady states are solved here by bisection on the flow balance, the energy invariant is derived
from eqs 1-2, and an independent RK4 of eqs 1-4 is written here from docs/spec.md §1; the simulator
is only the thing under test.
"""

from __future__ import annotations

import math
import statistics

import pytest

from ehs_plant.simulator import (
    Disturbance,
    PlantConfig,
    PlantSimulator,
    _integrate_held,
    derivative,
    rk4_step,
)
from ehs_runtime.errors import ParameterError
from ehs_runtime.model import ModelParams

# Table 1 (paper), typed in here.
J, B, DM, BETA_E, KT, CT, PS, AF, VT = 0.2, 90.0, 5.8e-5, 7e8, 1.1969e-8, 1e-12, 1e7, 10.0, 1.16e-4
TABLE1 = {
    'J': J,
    'B': B,
    'Dm': DM,
    'beta_e': BETA_E,
    'kt': KT,
    'Ct': CT,
    'Ps': PS,
    'Af': AF,
    'Vt': VT,
}
T = 1e-3  # control period [s]
EQ60 = {
    'enabled': True,
    'd1_amplitude': 500.0,
    'd1_frequency': math.pi / 2,
    'd2_amplitude': 5e5,
    'd2_frequency': math.pi / 2,
}


@pytest.fixture
def nominal() -> ModelParams:
    return ModelParams(**TABLE1)


def eq60() -> Disturbance:
    return Disturbance(**EQ60)


def run(sim: PlantSimulator, u: float, seconds: float, dt: float = T) -> None:
    for _ in range(round(seconds / dt)):
        sim.step(u, dt)


# --- independent references written from docs/spec.md §1 -------------------------------------


def steady_state(u: float, p: dict[str, float] = TABLE1) -> tuple[float, float]:
    """Speed ω and load pressure P_L where the held command u balances flow (docs/spec.md §1).

    Solves kt·u·sqrt(Ps − sgn(u)·P_L) = Dm·ω + Ct·P_L with P_L = (B·ω + Af·tanh(100·ω))/Dm
    by bisection between rest and the speed at which P_L reaches ±Ps.
    """
    sgn = 1.0 if u >= 0.0 else -1.0

    def load(w: float) -> float:
        return (p['B'] * w + p['Af'] * math.tanh(100.0 * w)) / p['Dm']

    def balance(w: float) -> float:
        return p['kt'] * u * math.sqrt(max(p['Ps'] - sgn * load(w), 0.0)) - (
            p['Dm'] * w + p['Ct'] * load(w)
        )

    w_max = (p['Dm'] * p['Ps'] - p['Af']) / p['B']  # P_L = Ps here (tanh ≈ 1 at this speed)
    lo, hi = (0.0, w_max) if u > 0 else (-w_max, 0.0)
    f_lo = balance(lo)
    assert f_lo * balance(hi) < 0.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        f_mid = balance(mid)
        if (f_mid > 0.0) == (f_lo > 0.0):
            lo, f_lo = mid, f_mid
        else:
            hi = mid
    w = 0.5 * (lo + hi)
    return w, load(w)


def eqs_1_to_4(t: float, x: tuple[float, float, float], u: float) -> tuple[float, float, float]:
    """docs/spec.md §1 right-hand side: Table 1, eq-60 disturbances, the 1e3 Pa root floor."""
    _, x2, x3 = x
    d1 = 500.0 * math.sin(math.pi * t / 2)
    d2 = 5e5 * math.sin(math.pi * t / 2)
    load = J * x3 / DM
    sgn = 1.0 if u >= 0.0 else -1.0
    root = math.sqrt(max(PS - sgn * load, 1e3))
    dx2 = x3 - (B / J) * x2 - (AF / J) * math.tanh(100.0 * x2) + d1
    dx3 = (
        -(4 * BETA_E * DM**2 / (J * VT)) * x2
        - (4 * BETA_E * CT / VT) * x3
        + (4 * BETA_E * DM * KT / (J * VT)) * root * u
        + d2
    )
    return x2, dx2, dx3


def independent_rk4(x, t0: float, dt: float, n: int, u: float):
    h = dt / n
    for i in range(n):
        t = t0 + i * h
        k1 = eqs_1_to_4(t, x, u)
        k2 = eqs_1_to_4(t + h / 2, tuple(a + h / 2 * b for a, b in zip(x, k1, strict=True)), u)
        k3 = eqs_1_to_4(t + h / 2, tuple(a + h / 2 * b for a, b in zip(x, k2, strict=True)), u)
        k4 = eqs_1_to_4(t + h, tuple(a + h * b for a, b in zip(x, k3, strict=True)), u)
        x = tuple(
            a + h / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
            for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4, strict=True)
        )
    return x


# --- steady state -----------------------------------------------------------------------------


def test_spec_steady_state_at_one_volt_is_0_60_rad_s_and_1_1_mpa():
    # the figures of docs/spec.md §1.9, against the flow balance solved by bisection above
    w, load = steady_state(1.0)
    assert w == pytest.approx(0.60, rel=1e-2)
    assert load == pytest.approx(1.1e6, rel=1e-2)


@pytest.mark.parametrize('u', [1.0, -2.5, 0.2, 50.0, 200.0, -200.0])
def test_constant_command_settles_at_flow_balance(nominal, u):
    # ±200 V: the raw-step baselines ask for hundreds of volts unsaturated (docs/spec.md §1); the
    # balance then sits 25 kPa below Ps, where sqrt(Ps − P_L) is stiff.
    w, load = steady_state(u)
    sim = PlantSimulator(nominal, None, PlantConfig())  # default 20 sub-steps (50 µs)
    run(sim, u, 0.3)
    truth = sim.truth()
    assert truth.x2 == pytest.approx(w, rel=1e-9)
    assert J * truth.x3 / DM == pytest.approx(load, rel=1e-9)
    p_a, p_b = sim.measure()[1:]
    assert p_a - p_b == pytest.approx(load, rel=1e-9)


def test_steady_state_is_independent_of_substeps(nominal):
    w, _ = steady_state(1.0)
    for n in (5, 40):
        sim = PlantSimulator(nominal, None, PlantConfig(substeps=n))
        run(sim, 1.0, 0.3)
        assert sim.truth().x2 == pytest.approx(w, rel=1e-9)


@pytest.mark.parametrize('u', [200.0, 500.0])
def test_steady_speed_and_load_stay_below_spec_physical_limits(nominal, u):
    top = (DM * PS - AF) / B  # eq C3 without disturbance (docs/spec.md §1.9)
    assert top == pytest.approx(6.3, rel=1e-2)
    sim = PlantSimulator(nominal, None, PlantConfig())  # default 20 sub-steps (50 µs)
    run(sim, u, 0.25)
    for _ in range(50):
        sim.step(u, T)
        assert 0.0 < sim.truth().x2 < top
        assert J * sim.truth().x3 / DM < PS


# --- integrator -------------------------------------------------------------------------------


def _end_state(nominal: ModelParams, n: int) -> tuple[float, float, float]:
    sim = PlantSimulator(nominal, eq60(), PlantConfig(substeps=n))
    sim.reset((0.0, 0.5, 300.0))  # close to the 1 V operating point: a smooth trajectory
    run(sim, 1.0, 0.02)
    return sim.x


def test_rk4_error_shrinks_sixteenfold_per_halved_substep(nominal):
    ref = _end_state(nominal, 1280)
    scale = (1e-2, 1.0, 300.0)

    def error(n: int) -> float:
        return max(
            abs(a - b) / s for a, b, s in zip(_end_state(nominal, n), ref, scale, strict=True)
        )

    errors = {n: error(n) for n in (5, 10, 20, 40)}
    for coarse, fine in ((5, 10), (10, 20), (20, 40)):
        order = math.log2(errors[coarse] / errors[fine])
        assert order == pytest.approx(4.0, abs=0.3), (coarse, fine, errors)


def test_simulator_matches_independent_rk4_of_eqs_1_to_4(nominal):
    sim = PlantSimulator(nominal, eq60(), PlantConfig(substeps=20))
    x = (0.0, 0.0, 0.0)
    for k in range(300):
        u = 3.0 * math.sin(2 * math.pi * 5 * k * T)  # both signs of the valve opening
        sim.step(u, T)
        x = independent_rk4(x, k * T, T, 20, u)
        for ours, theirs, scale in zip(sim.x, x, (1e-2, 1.0, 1e3), strict=True):
            assert ours == pytest.approx(theirs, abs=1e-10 * scale)
    assert abs(x[2]) > 10.0  # the check saw a moving plant


def test_inlined_integrator_agrees_with_rk4_step_of_derivative(nominal):
    dist = eq60()
    n = 20
    x = (0.01, -0.3, 250.0)
    t = 0.37
    for k, u in enumerate((2.0, -1.5, 0.0, 7.0, -7.0, 0.4)):
        x1, x2, x3, _ = _integrate_held(x, t + k * T, T, n, u, nominal, dist)
        y = x
        h = T / n
        for i in range(n):
            y = rk4_step(
                lambda tt, xx, u=u: derivative(tt, xx, u, nominal, dist)[0],
                t + k * T + i * h,
                y,
                h,
            )
        for a, b, s in zip((x1, x2, x3), y, (1e-2, 1.0, 1e3), strict=True):
            assert a == pytest.approx(b, abs=1e-10 * s, rel=1e-10)
        x = y


def test_inlined_integrator_counts_the_same_clamps_as_derivative(nominal):
    dist = eq60()
    n = 10
    x = (0.0, 0.0, nominal.x3_per_pa * 1.2 * PS)  # P_L above Ps: u > 0 clamps the root
    flags = []

    def fun(t, xx):
        dx, clamped = derivative(t, xx, 1.0, nominal, dist)
        flags.append(clamped)
        return dx

    y = x
    for i in range(n):
        y = rk4_step(fun, i * T / n, y, T / n)
    *_, clamps = _integrate_held(x, 0.0, T, n, 1.0, nominal, dist)
    assert clamps == sum(flags) > 0


def test_clamp_count_accumulates_when_load_exceeds_supply(nominal):
    sim = PlantSimulator(nominal, None, PlantConfig(substeps=20))
    sim.reset((0.0, 0.0, nominal.x3_per_pa * 1.2 * PS))
    sim.step(1.0, T)
    assert sim.clamp_count > 0
    assert all(math.isfinite(v) for v in sim.x)


def test_zero_command_without_disturbance_stays_exactly_at_rest(nominal):
    sim = PlantSimulator(nominal, Disturbance(), PlantConfig(substeps=20))
    for _ in range(2000):
        assert sim.step(0.0, T) == 0.0
    assert sim.x == (0.0, 0.0, 0.0)
    assert sim.measure() == (0.0, PS / 2, PS / 2)
    assert sim.clamp_count == 0


def test_lossless_plant_conserves_hydromechanical_energy():
    # With B = Af = Ct → 0 and u = 0, eqs 1-2 give
    #   J·x2' = Dm·P_L  and  (Vt/(4βe))·P_L' = −Dm·x2,
    # so d/dt [½·J·x2² + (Vt/(8βe))·P_L²] = Dm·x2·P_L − Dm·P_L·x2 = 0.
    lossless = ModelParams(**{**TABLE1, 'B': 1e-12, 'Af': 1e-12, 'Ct': 1e-25})
    sim = PlantSimulator(lossless, None, PlantConfig(substeps=20))
    sim.reset((0.0, 1.0, 0.0))

    def energy() -> float:
        _, x2, x3 = sim.x
        load = J * x3 / DM
        return 0.5 * J * x2**2 + VT / (8 * BETA_E) * load**2

    e0 = energy()
    peak_hydraulic = 0.0
    for _ in range(1000):
        sim.step(0.0, T)
        assert energy() == pytest.approx(e0, rel=1e-6)
        load = J * sim.x[2] / DM
        peak_hydraulic = max(peak_hydraulic, VT / (8 * BETA_E) * load**2)
    assert peak_hydraulic > 0.9 * e0  # energy really moved between inertia and oil


# --- valve --------------------------------------------------------------------------------------


def test_valve_saturates_at_limit_and_counts(nominal):
    sim = PlantSimulator(nominal, None, PlantConfig(valve_limit=10.0))
    ref = PlantSimulator(nominal, None, PlantConfig(valve_limit=10.0))
    assert sim.step(25.0, T) == 10.0
    ref.step(10.0, T)
    assert sim.step(-1e6, T) == -10.0
    ref.step(-10.0, T)
    assert sim.step(3.0, T) == 3.0
    ref.step(3.0, T)
    assert sim.saturation_count == 2
    assert ref.saturation_count == 0
    assert sim.x == ref.x


def test_default_valve_is_unsaturated_as_in_paper_lockstep(nominal):
    sim = PlantSimulator(nominal)
    assert sim.step(300.0, T) == 300.0
    assert sim.saturation_count == 0


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_command_applies_zero_and_is_counted(nominal, bad):
    sim = PlantSimulator(nominal, eq60(), PlantConfig(valve_limit=10.0))
    ref = PlantSimulator(nominal, eq60(), PlantConfig(valve_limit=10.0))
    run(sim, 1.0, 0.05)
    run(ref, 1.0, 0.05)
    for _ in range(3):
        assert sim.step(bad, T) == 0.0
        ref.step(0.0, T)
    assert sim.rejected_count == 3
    assert sim.saturation_count == 0
    assert sim.x == ref.x
    assert all(math.isfinite(v) for v in sim.x)


def test_non_finite_command_at_rest_keeps_plant_at_rest(nominal):
    sim = PlantSimulator(nominal)
    sim.step(math.nan, T)
    assert sim.x == (0.0, 0.0, 0.0)


@pytest.mark.parametrize('dt', [0.0, -1e-3, math.nan, math.inf])
def test_invalid_step_period_rejected(nominal, dt):
    with pytest.raises(ValueError, match='dt'):
        PlantSimulator(nominal).step(1.0, dt)


# --- sensors ------------------------------------------------------------------------------------


def test_encoder_reading_is_a_multiple_of_resolution_within_half_a_quantum(nominal):
    res = 2 * math.pi / 2**14
    sim = PlantSimulator(nominal, eq60(), PlantConfig(encoder_resolution=res))
    seen = set()
    for k in range(600):
        sim.step(1.0 if k < 300 else -3.0, T)
        theta = sim.measure().theta
        q = theta / res
        assert q == pytest.approx(round(q), abs=1e-9)
        assert abs(theta - sim.x[0]) <= res / 2 + 1e-15
        seen.add(round(q))
    assert len(seen) > 20  # the shaft crossed many quanta


def test_ideal_encoder_reports_true_angle(nominal):
    sim = PlantSimulator(nominal, eq60())
    run(sim, 1.0, 0.05)
    assert sim.measure().theta == sim.x[0]


def _noise(seed: int, std: float, count: int, nominal: ModelParams) -> list[tuple[float, float]]:
    sim = PlantSimulator(nominal, None, PlantConfig(pressure_noise_std=std, seed=seed))
    return [(m.p_a - PS / 2, m.p_b - PS / 2) for m in (sim.measure() for _ in range(count))]


def test_pressure_noise_is_reproducible_with_same_seed(nominal):
    assert _noise(7, 1e4, 500, nominal) == _noise(7, 1e4, 500, nominal)
    assert _noise(7, 1e4, 500, nominal) != _noise(8, 1e4, 500, nominal)


def test_reset_restarts_the_noise_sequence(nominal):
    sim = PlantSimulator(nominal, None, PlantConfig(pressure_noise_std=5e3, seed=3))
    first = [sim.measure() for _ in range(50)]
    sim.reset()
    assert [sim.measure() for _ in range(50)] == first


def test_pressure_noise_has_requested_std_zero_mean_and_independent_chambers(nominal):
    std, count = 2e4, 20000
    samples = _noise(11, std, count, nominal)
    a = [s[0] for s in samples]
    b = [s[1] for s in samples]
    # Sample std of N Gaussian draws has relative standard error 1/sqrt(2N) ≈ 0.5 %.
    for chamber in (a, b):
        assert statistics.pstdev(chamber) == pytest.approx(std, rel=0.03)
        assert abs(statistics.fmean(chamber)) < 5 * std / math.sqrt(count)
    assert abs(statistics.correlation(a, b)) < 5 / math.sqrt(count)


def test_noise_free_pressures_rebuild_true_load(nominal):
    sim = PlantSimulator(nominal, eq60())
    run(sim, 1.0, 0.1)
    m = sim.measure()
    assert m.p_a + m.p_b == pytest.approx(PS, rel=1e-15)
    assert DM * (m.p_a - m.p_b) / J == pytest.approx(sim.x[2], rel=1e-9)


# --- disturbance (eq 60) ------------------------------------------------------------------------


def test_disturbance_matches_eq60():
    dist = eq60()
    for k in range(0, 10001, 137):
        t = k * T
        d1, d2 = dist.at(t)
        assert d1 == pytest.approx(500.0 * math.sin(math.pi * t / 2), abs=1e-9)
        assert d2 == pytest.approx(5e5 * math.sin(math.pi * t / 2), abs=1e-6)
    assert dist.at(1.0) == pytest.approx((500.0, 5e5), rel=1e-15)  # peak at t = 1 s


def test_disturbance_from_mapping_matches_eq60():
    assert Disturbance.from_mapping(EQ60) == eq60()


def test_disabled_disturbance_is_zero_whatever_the_amplitudes():
    dist = Disturbance(**{**EQ60, 'enabled': False})
    assert all(dist.at(k * 0.1) == (0.0, 0.0) for k in range(100))
    assert Disturbance().at(1.0) == (0.0, 0.0)


def test_truth_reports_disturbance_at_current_sample_time(nominal):
    sim = PlantSimulator(nominal, eq60())
    for k in range(1, 2501):
        sim.step(0.5, T)
        if k % 250 == 0:
            truth = sim.truth()
            t = k * T
            assert truth.d1 == pytest.approx(500.0 * math.sin(math.pi * t / 2), abs=1e-9)
            assert truth.d2 == pytest.approx(5e5 * math.sin(math.pi * t / 2), abs=1e-6)


# --- configuration validation -------------------------------------------------------------------


@pytest.mark.parametrize(
    ('field', 'bad'),
    [
        ('enabled', 'yes'),
        ('enabled', 1),
        ('d1_amplitude', math.nan),
        ('d1_amplitude', math.inf),
        ('d1_amplitude', True),
        ('d1_amplitude', '500'),
        ('d1_frequency', -math.inf),
        ('d2_amplitude', None),
        ('d2_frequency', math.nan),
    ],
)
def test_bad_disturbance_rejected_naming_field(field, bad):
    name = 'enabled' if field == 'enabled' else field
    with pytest.raises(ParameterError, match=name):
        Disturbance(**{**EQ60, field: bad})


def test_unknown_disturbance_key_rejected():
    with pytest.raises(ParameterError, match='d3_amplitude'):
        Disturbance.from_mapping({**EQ60, 'd3_amplitude': 1.0})


@pytest.mark.parametrize(
    ('field', 'bad'),
    [
        ('substeps', 0),
        ('substeps', -5),
        ('substeps', 2.5),
        ('substeps', True),
        ('substeps', '20'),
        ('valve_limit', 0.0),
        ('valve_limit', -10.0),
        ('valve_limit', math.nan),
        ('valve_limit', -math.inf),
        ('valve_limit', True),
        ('valve_limit', '10'),
        ('valve_limit', 'ten'),
        ('valve_limit', None),
        ('encoder_resolution', -1e-4),
        ('encoder_resolution', math.nan),
        ('encoder_resolution', math.inf),
        ('encoder_resolution', True),
        ('pressure_noise_std', -1.0),
        ('pressure_noise_std', math.inf),
        ('seed', 1.5),
        ('seed', True),
        ('seed', '0'),
    ],
)
def test_bad_plant_config_rejected_naming_field(field, bad):
    with pytest.raises(ParameterError, match=field):
        PlantConfig(**{field: bad})


def test_unknown_plant_config_key_rejected():
    with pytest.raises(ParameterError, match='sub_steps'):
        PlantConfig.from_mapping({'sub_steps': 20})


def test_infinite_valve_limit_means_off():
    assert PlantConfig(valve_limit=math.inf).valve_limit == math.inf
    assert PlantConfig.from_mapping({'valve_limit': 10}).valve_limit == 10.0
