# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The actuator's default safety limits never trip on a healthy run of the paper's cases.

The stuck-encoder check (docs/hardware.md §5 row 18) faults when the valve is driven at
``stuck_encoder_volts`` or more while the encoder reads one value for
``stuck_encoder_time``. Holding a position against the eq-60 load takes a steady valve input:
in case 1's hold (before the step at 5 s) the proposed controller keeps the encoder on one
count for over a second at 1-3 V. A real-time run on the emulated board tripped the former
1 V default there, 3.5 s into a healthy run. The offline runs below feed every sample (the
encoder quantised as the installed board's encoder is) to a :class:`SafetySupervisor` with
the default limits: no fault; and the former 1 V default does fault, so the check can fail.
"""

from __future__ import annotations

import pytest

from ehs_hardware.backend import AppliedReport, SensorReading
from ehs_hardware.board.calibration import load_calibration
from ehs_hardware.safety import SafetyLimits, SafetySupervisor
from ehs_workbench.offline import run_offline
from ehs_workbench.scenario import load_scenario

_NOW = 10**12  # [ns] host time: fresh samples and a streaming controller throughout


def _first_fault(case: str, limits: SafetyLimits) -> str:
    scenario = load_scenario(case)
    signals = run_offline(scenario, 'proposed').signals
    resolution = load_calibration().encoder.resolution  # the rig's encoder (board.yaml)
    sup = SafetySupervisor(limits, scenario.period)
    sup.command_valid(_NOW)
    sup.arm(_NOW)
    prev = None
    for k, (x1, u) in enumerate(zip(signals['x1'], signals['u_applied'], strict=True)):
        applied = AppliedReport(float(u), float(u), 0, k, 0, True, False)
        r = SensorReading(
            seq=k,
            boot_id=1,
            time_ns=k * scenario.period_ns,
            received_ns=_NOW,
            theta=round(float(x1) / resolution) * resolution,
            p_a=5.0e6,
            p_b=5.0e6,
            applied=applied,
            armed=True,
        )
        cause = sup.sample_fault(r, prev)
        if cause:
            return f'{k * scenario.period:.3f} s: {cause}'
        prev = r
    return ''


@pytest.mark.parametrize('case', ['case1', 'case2'])
def test_the_default_limits_never_trip_a_healthy_paper_run(case: str) -> None:
    limits = SafetyLimits(theta_min=-10.0, theta_max=10.0)
    assert limits.stuck_encoder_volts == 5.0  # the default this test is about
    assert _first_fault(case, limits) == ''


def test_the_former_1_volt_stuck_encoder_threshold_trips_case_1s_hold() -> None:
    limits = SafetyLimits(theta_min=-10.0, theta_max=10.0, stuck_encoder_volts=1.0)
    fault = _first_fault('case1', limits)
    assert 'stuck encoder' in fault
    assert float(fault.split(' s:')[0]) < 5.0  # in the hold, before the step
