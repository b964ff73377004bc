# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Interpolated versus held measurements inside the sample interval (docs/spec.md §2 convention).

Holding ``y_(k−1)`` over ``[t_(k−1), t_k]`` feeds the observer a staircase ``x1`` that lags by
up to ``x2·T`` (≈ 2e-3 rad at 2 rad/s, twice δ). The ESMO's boundary-layer pole (≈ 9000 1/s,
time constant ≈ T/9) follows every stair, so the sample-rate jumps are injected into ``x̂2``
and ``x̂e1``; the linear ESOs (poles ≤ 1500 1/s at speed) filter them more. Linear
interpolation makes ``x1`` continuous with an error of at most ``T²/8·|ẍ1|``.
"""

from __future__ import annotations

import math

import pytest

from ehs_observers.estimators import make_estimator
from ehs_observers.params import ObserverParams

T = 1.0e-3
SETTLED = round(1.0 / T)


def rms_velocity_error(model, recording, run, kind: str, interpolate: bool) -> float:
    est = run(make_estimator(kind, model, ObserverParams(interpolate=interpolate)), recording)
    errs = [
        tr.x2 - e.x2_hat for tr, e in zip(recording.truth[SETTLED:], est[SETTLED:], strict=True)
    ]
    return math.sqrt(sum(e * e for e in errs) / len(errs))


# Measured held/interpolated RMS ratios: 129, 6.7 and 4.2 (docs/spec.md §2.6); the factors
# asserted are safely below them.
@pytest.mark.parametrize(('kind', 'factor'), [('esmo_leso', 30.0), ('deso', 3.0), ('seso', 3.0)])
def test_interpolated_measurements_beat_held_ones(kind, factor, model, open_loop, run):
    recording = open_loop(1.0, 10.0)
    interpolated = rms_velocity_error(model, recording, run, kind, True)
    held = rms_velocity_error(model, recording, run, kind, False)
    assert held > factor * interpolated, (held, interpolated)
