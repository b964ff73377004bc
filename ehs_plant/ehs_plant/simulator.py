# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Simulated actuator: eqs 1-4 integrated with fixed-step RK4 under a zero-order-held command.

The plant is ``derivative(t, x, u, params, disturbance)`` plus a separate integrator
(:func:`rk4_step`); :class:`PlantSimulator` owns the state, the sub-stepping, the valve
saturation and the sensor models (encoder quantisation, seeded pressure noise). It knows
nothing of ROS: the plant node only converts messages and owns the clock.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

from ehs_runtime.model import ModelParams, chamber_pressures
from ehs_runtime.params import Params, param

__all__ = [
    'MAX_SPOOL_BANDWIDTH',
    'VALVE_PREFIX',
    'Disturbance',
    'Measurement',
    'PlantConfig',
    'PlantSimulator',
    'State',
    'Truth',
    'ValveTruth',
    'derivative',
    'rk4_step',
    'split_true_model',
]

State = tuple[float, float, float]

#: Largest ``h·λ`` of one RK4 sub-step in the stiff flow term before it is split.
_STIFF_LIMIT = 0.5
#: Most RK4 steps one sub-step is split into (bounds the cost of a runaway command).
_MAX_SPLIT = 256


class Measurement(NamedTuple):
    """What the sensors report: encoder angle [rad] and chamber pressures [Pa]."""

    theta: float
    p_a: float
    p_b: float


class Truth(NamedTuple):
    """Ground truth for evaluation only (``sim/truth``)."""

    x1: float
    x2: float
    x3: float
    d1: float
    d2: float


@dataclass(frozen=True)
class Disturbance(Params):
    """Lumped disturbances of eq 60: ``d1 = a1·sin(w1·t)``, ``d2 = a2·sin(w2·t)``.

    Parameters
    ----------
    enabled : switch both off without losing the amplitudes.
    d1_amplitude : mismatched disturbance amplitude [rad/s²] (paper: 500).
    d1_frequency : its angular frequency [rad/s] (paper: π/2).
    d2_amplitude : matched disturbance amplitude [rad/s³] (paper: 5e5).
    d2_frequency : its angular frequency [rad/s] (paper: π/2).

    All of them may change while a plant runs (a disturbance is an experiment's input).
    """

    what: ClassVar[str] = 'disturbance'

    enabled: bool = param(False, 'inject the disturbances d1, d2 (eq 60)', runtime=True)
    d1_amplitude: float = param(
        0.0, 'mismatched disturbance amplitude (paper: 500)', unit='rad/s²', runtime=True
    )
    d1_frequency: float = param(
        0.0, 'angular frequency of d1 (paper: π/2)', unit='rad/s', runtime=True
    )
    d2_amplitude: float = param(
        0.0, 'matched disturbance amplitude (paper: 5e5)', unit='rad/s³', runtime=True
    )
    d2_frequency: float = param(
        0.0, 'angular frequency of d2 (paper: π/2)', unit='rad/s', runtime=True
    )

    def at(self, t: float) -> tuple[float, float]:
        """``(d1(t), d2(t))``."""
        if not self.enabled:
            return 0.0, 0.0
        return (
            self.d1_amplitude * math.sin(self.d1_frequency * t),
            self.d2_amplitude * math.sin(self.d2_frequency * t),
        )


@dataclass(frozen=True)
class PlantConfig(Params):
    """Simulation settings beyond the physical model (paper values by default).

    Parameters
    ----------
    substeps : RK4 steps per control period (20 → 50 µs inside 1 ms).
    valve_limit : symmetric valve saturation [V]; ``inf`` = off (the paper's lockstep runs).
    encoder_resolution : encoder quantum [rad]; 0 = ideal encoder.
    pressure_noise_std : standard deviation of the Gaussian noise on each chamber [Pa].
    seed : seed of the pressure noise.
    """

    what: ClassVar[str] = 'plant'

    substeps: int = param(
        20, 'RK4 steps per control period (20: 50 µs inside 1 ms)', ge=1, le=100_000
    )
    valve_limit: float = param(
        math.inf, 'symmetric valve saturation; inf = off', unit='V', gt=0.0, le=math.inf
    )
    encoder_resolution: float = param(
        0.0, 'encoder quantum; 0 = ideal encoder', unit='rad', ge=0.0
    )
    pressure_noise_std: float = param(
        0.0, 'standard deviation of the Gaussian noise on each chamber', unit='Pa', ge=0.0
    )
    seed: int = param(0, 'seed of the pressure noise')


#: The fastest spool the plant simulates [Hz]: its RK4 steps grow with the bandwidth (252
#: per 1 ms period here), so an absurd value is refused rather than stalling the plant.
MAX_SPOOL_BANDWIDTH = 1.0e4


@dataclass(frozen=True)
class ValveTruth(Params):
    """What the true plant's valve does beyond eq 4 (a scenario's ``true_model.valve_*``).

    Parameters
    ----------
    null_offset : the input [V] at which the spool is hydraulically centred: the plant
        integrates eq 4 with ``u − null_offset`` (0: the paper's centred valve).
    bandwidth : natural frequency [Hz] (at most 10 kHz) of the spool's second-order response,
        ``s̈ = ω²·(u − s) − 2ζω·ṡ`` with ``ω = 2π·bandwidth``; eq 4 then sees the spool ``s``
        instead of ``u``. 0 (default): no spool dynamics, the paper's model.
    damping : the damping ratio ``ζ`` of that response.
    """

    what: ClassVar[str] = 'valve'

    null_offset: float = param(
        0.0, 'input at which the spool is hydraulically centred (true plant)', unit='V'
    )
    bandwidth: float = param(
        0.0,
        "natural frequency of the spool's response to its input; 0 = none",
        unit='Hz',
        ge=0.0,
        le=MAX_SPOOL_BANDWIDTH,
    )
    damping: float = param(0.7, "damping ratio of the spool's response", gt=0.0, le=10.0)


#: The ``true_model`` keys of a scenario that describe the valve (:class:`ValveTruth`),
#: ``valve_`` + a field name; the others are fields of the true plant's ModelParams.
VALVE_PREFIX = 'valve_'


def split_true_model(
    true_model: dict[str, object],
) -> tuple[dict[str, object], dict[str, object]]:
    """A scenario's ``true_model`` as (ModelParams overrides, :class:`ValveTruth` values)."""
    model = {k: v for k, v in true_model.items() if not k.startswith(VALVE_PREFIX)}
    valve = {
        k[len(VALVE_PREFIX) :]: v for k, v in true_model.items() if k.startswith(VALVE_PREFIX)
    }
    return model, valve


def derivative(
    t: float, x: State, u: float, p: ModelParams, disturbance: Disturbance
) -> tuple[State, bool]:
    """State derivative of eq 4 and whether ``g3``'s root argument was clamped."""
    x2 = x[1]
    x3 = x[2]
    d1, d2 = disturbance.at(t)
    load = x3 / p.x3_per_pa
    arg = p.Ps - load if u >= 0.0 else p.Ps + load
    clamped = arg < p.sqrt_floor
    if clamped:
        arg = p.sqrt_floor
    dx2 = x3 - p.b_over_j * x2 - p.af_over_j * math.tanh(p.friction_gain * x2) + d1
    dx3 = -p.f3_x2 * x2 - p.f3_x3 * x3 + p.g3_gain * math.sqrt(arg) * u + d2
    return (x2, dx2, dx3), clamped


def rk4_step(fun: Callable[[float, State], State], t: float, x: State, h: float) -> State:
    """One classical Runge-Kutta step of ``x' = fun(t, x)`` over ``[t, t + h]``."""
    k1 = fun(t, x)
    x_a = (x[0] + 0.5 * h * k1[0], x[1] + 0.5 * h * k1[1], x[2] + 0.5 * h * k1[2])
    k2 = fun(t + 0.5 * h, x_a)
    x_b = (x[0] + 0.5 * h * k2[0], x[1] + 0.5 * h * k2[1], x[2] + 0.5 * h * k2[2])
    k3 = fun(t + 0.5 * h, x_b)
    x_c = (x[0] + h * k3[0], x[1] + h * k3[1], x[2] + h * k3[2])
    k4 = fun(t + h, x_c)
    h6 = h / 6.0
    return (
        x[0] + h6 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
        x[1] + h6 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
        x[2] + h6 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
    )


def _integrate_held(
    x: State, t0: float, dt: float, n: int, u: float, p: ModelParams, dist: Disturbance
) -> tuple[float, float, float, int]:
    """RK4 over ``[t0, t0 + dt]`` in ``n`` sub-steps with ``u`` held.

    This is :func:`rk4_step` of :func:`derivative` written out on locals (the simulator's
    hot path, docs/architecture.md "Hot loops kept unrolled"; ``test_simulator`` checks that
    both agree).

    Stiffness guard: the flow term ``g3·u ∝ sqrt(Ps − sgn(u)·P_L)`` has the local pole
    ``λ = 4βe·Ct/Vt + g3_gain·|u|·(J/Dm)/(2·sqrt(Ps − sgn(u)·P_L))`` in ``x3``, which grows
    without bound as the load pressure approaches the supply (the unsaturated raw-step
    baselines drive it there with hundreds of volts). A sub-step with ``h·λ`` above
    :data:`_STIFF_LIMIT` is split into equal RK4 steps until it is below (RK4's real-axis
    stability limit is 2.79), so the plant stays accurate instead of settling above Ps; at
    most :data:`_MAX_SPLIT` pieces, so a runaway command cannot stall a real-time plant.
    """
    h_nominal = dt / n
    bj, afj, fg = p.friction_terms
    c2, c3, g3_gain, inv_c, Ps, floor = p.pressure_terms
    gu = g3_gain * u
    stiff_gain = 0.5 * abs(gu) * inv_c
    sgn = 1.0 if u >= 0.0 else -1.0
    tanh = math.tanh
    sqrt = math.sqrt
    sin = math.sin
    on = dist.enabled
    a1, w1, a2, w2 = dist.d1_amplitude, dist.d1_frequency, dist.d2_amplitude, dist.d2_frequency
    x1, x2, x3 = x
    clamps = 0
    # Unrolled rather than rk4_step(derivative): the hot loop (bench/bench_hot_loops.py).
    for i in range(n):
        t_sub = t0 + i * h_nominal
        arg = Ps - sgn * x3 * inv_c
        lam = c3 + stiff_gain / sqrt(arg if arg > floor else floor)
        ratio = lam * h_nominal / _STIFF_LIMIT  # compared as a float: no integer overflow
        if lam * h_nominal <= _STIFF_LIMIT:
            m = 1
        elif ratio < _MAX_SPLIT:
            m = math.ceil(ratio)
        else:  # also a non-finite λ (a state that diverged): the most pieces
            m = _MAX_SPLIT
        h = h_nominal / m
        h2 = 0.5 * h
        h6 = h / 6.0
        for j in range(m):
            t = t_sub + j * h
            if on:
                d1a, d2a = a1 * sin(w1 * t), a2 * sin(w2 * t)
                tm = t + h2
                d1m, d2m = a1 * sin(w1 * tm), a2 * sin(w2 * tm)
                te = t + h
                d1e, d2e = a1 * sin(w1 * te), a2 * sin(w2 * te)
            else:
                d1a = d2a = d1m = d2m = d1e = d2e = 0.0
            # k1
            arg = Ps - sgn * x3 * inv_c
            if arg < floor:
                arg = floor
                clamps += 1
            k1x1 = x2
            k1x2 = x3 - bj * x2 - afj * tanh(fg * x2) + d1a
            k1x3 = -c2 * x2 - c3 * x3 + gu * sqrt(arg) + d2a
            # k2
            y2 = x2 + h2 * k1x2
            y3 = x3 + h2 * k1x3
            arg = Ps - sgn * y3 * inv_c
            if arg < floor:
                arg = floor
                clamps += 1
            k2x1 = y2
            k2x2 = y3 - bj * y2 - afj * tanh(fg * y2) + d1m
            k2x3 = -c2 * y2 - c3 * y3 + gu * sqrt(arg) + d2m
            # k3
            y2 = x2 + h2 * k2x2
            y3 = x3 + h2 * k2x3
            arg = Ps - sgn * y3 * inv_c
            if arg < floor:
                arg = floor
                clamps += 1
            k3x1 = y2
            k3x2 = y3 - bj * y2 - afj * tanh(fg * y2) + d1m
            k3x3 = -c2 * y2 - c3 * y3 + gu * sqrt(arg) + d2m
            # k4
            y2 = x2 + h * k3x2
            y3 = x3 + h * k3x3
            arg = Ps - sgn * y3 * inv_c
            if arg < floor:
                arg = floor
                clamps += 1
            k4x1 = y2
            k4x2 = y3 - bj * y2 - afj * tanh(fg * y2) + d1e
            k4x3 = -c2 * y2 - c3 * y3 + gu * sqrt(arg) + d2e
            x1 = x1 + h6 * (k1x1 + 2.0 * k2x1 + 2.0 * k3x1 + k4x1)
            x2 = x2 + h6 * (k1x2 + 2.0 * k2x2 + 2.0 * k3x2 + k4x2)
            x3 = x3 + h6 * (k1x3 + 2.0 * k2x3 + 2.0 * k3x3 + k4x3)
    return x1, x2, x3, clamps


#: Largest ``h·ω`` of the spool in one RK4 step of :func:`_integrate_spool`.
_SPOOL_STEP = 0.25


def _integrate_spool(
    x: State,
    spool: tuple[float, float],
    t0: float,
    dt: float,
    n: int,
    u: float,
    p: ModelParams,
    dist: Disturbance,
    valve: ValveTruth,
) -> tuple[State, tuple[float, float], int]:
    """RK4 of eq 4 with the spool's second-order response (:class:`ValveTruth`) over
    ``[t0, t0 + dt]``, ``u`` held; the five states together. Only runs with a spool, so the
    paper's plant keeps :func:`_integrate_held` (and its bits)."""
    w = 2.0 * math.pi * valve.bandwidth
    zeta, null = valve.damping, valve.null_offset
    m = max(n, math.ceil(dt * w / _SPOOL_STEP))
    h = dt / m
    clamps = 0

    def fun(t: float, y: tuple[float, ...]) -> tuple[float, ...]:
        nonlocal clamps
        (dx1, dx2, dx3), clamped = derivative(t, (y[0], y[1], y[2]), y[3] - null, p, dist)
        clamps += clamped
        return dx1, dx2, dx3, y[4], w * w * (u - y[3]) - 2.0 * zeta * w * y[4]

    y: tuple[float, ...] = (*x, *spool)
    for i in range(m):
        t = t0 + i * h
        k1 = fun(t, y)
        k2 = fun(t + 0.5 * h, tuple(a + 0.5 * h * b for a, b in zip(y, k1, strict=True)))
        k3 = fun(t + 0.5 * h, tuple(a + 0.5 * h * b for a, b in zip(y, k2, strict=True)))
        k4 = fun(t + h, tuple(a + h * b for a, b in zip(y, k3, strict=True)))
        y = tuple(
            a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
            for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4, strict=True)
        )
    return (y[0], y[1], y[2]), (y[3], y[4]), clamps


class PlantSimulator:
    """The simulated actuator: state, RK4 sub-steps under a held command, sensors.

    Parameters
    ----------
    params : the *true* plant parameters (nominal model plus any ``true_*`` deviations).
    disturbance : the injected disturbances (eq 60).
    config : sub-steps, saturation and sensor models.
    valve : the true valve beyond eq 4 (its null offset).
    """

    def __init__(
        self,
        params: ModelParams,
        disturbance: Disturbance | None = None,
        config: PlantConfig | None = None,
        valve: ValveTruth | None = None,
    ) -> None:
        self.params = params
        self.disturbance = disturbance if disturbance is not None else Disturbance()
        self.config = config if config is not None else PlantConfig()
        self.valve = valve if valve is not None else ValveTruth()
        self._rng = random.Random(self.config.seed)
        self.x: State = (0.0, 0.0, 0.0)
        #: The spool's position [V of input] and rate (with ``valve.bandwidth`` only).
        self.spool = (0.0, 0.0)
        self.t = 0.0
        self.clamp_count = 0
        self.saturation_count = 0
        self.rejected_count = 0

    def reset(self, x: State = (0.0, 0.0, 0.0), t: float = 0.0) -> None:
        """Restart at state ``x`` (default: at rest at 0) and time ``t`` [s]."""
        self.x = (float(x[0]), float(x[1]), float(x[2]))
        self.spool = (0.0, 0.0)
        self.t = float(t)
        self._rng = random.Random(self.config.seed)
        self.clamp_count = 0
        self.saturation_count = 0
        self.rejected_count = 0

    def applied_command(self, u: float) -> float:
        """The valve command actually applied for a requested ``u`` [V].

        A non-finite request is rejected (0 V, counted); the rest is saturated at
        ``valve_limit`` (counted).
        """
        if not math.isfinite(u):
            self.rejected_count += 1
            return 0.0
        limit = self.config.valve_limit
        if u > limit:
            self.saturation_count += 1
            return limit
        if u < -limit:
            self.saturation_count += 1
            return -limit
        return float(u)

    def step(self, u: float, dt: float) -> float:
        """Integrate ``[t, t + dt]`` holding the command; returns the applied command [V]."""
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f'dt must be positive and finite, got {dt!r}')
        u_applied = self.applied_command(u)
        n = self.config.substeps
        if self.valve.bandwidth > 0.0:
            self.x, self.spool, clamps = _integrate_spool(
                self.x, self.spool, self.t, dt, n, u_applied, self.params, self.disturbance,
                self.valve,
            )  # fmt: skip
        else:
            spool = u_applied - self.valve.null_offset  # what eq 4's u is for this valve
            x1, x2, x3, clamps = _integrate_held(
                self.x, self.t, dt, n, spool, self.params, self.disturbance
            )
            self.x = (x1, x2, x3)
        self.t = self.t + dt
        self.clamp_count += clamps
        return u_applied

    def truth(self) -> Truth:
        """True state and disturbances at the current time."""
        d1, d2 = self.disturbance.at(self.t)
        return Truth(self.x[0], self.x[1], self.x[2], d1, d2)

    def measure(self) -> Measurement:
        """Sensor readings at the current time (quantised encoder, noisy pressures)."""
        cfg = self.config
        theta = self.x[0]
        if cfg.encoder_resolution > 0.0 and math.isfinite(theta):  # a diverged state stays NaN/inf
            theta = round(theta / cfg.encoder_resolution) * cfg.encoder_resolution
        p_a, p_b = chamber_pressures(self.x[2] / self.params.x3_per_pa, self.params)
        if cfg.pressure_noise_std > 0.0:
            p_a += self._rng.gauss(0.0, cfg.pressure_noise_std)
            p_b += self._rng.gauss(0.0, cfg.pressure_noise_std)
        return Measurement(theta, p_a, p_b)
