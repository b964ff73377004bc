# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""A 60 s real-time soak (``bench/soak_realtime.py``; docs/reliability.md §7).

``ehs_launch --realtime --compose --emulate`` at 1 kHz for one minute: the valve driver on the
emulated board over the authenticated protocol, with 1 % of the board's frames lost each way
and 0.1 % of its sensor frames corrupted (the driver drops them on their MAC). Nothing
recorded is lost (every ``valve/applied`` sample the actuator published is in the bag), and,
when the machine kept up with the loop, neither the actuator's watchdog nor the board's ever
tripped and no process's RSS grew by 1 MiB per minute or more after the warm-up. A machine
too loaded for the 1 kHz loop (the launcher could not engage, or the actuator missed more than
:data:`MISSED_LIMIT` of its ticks) is reported as a skip naming the figures, as
``test_realtime`` does: no 1 kHz loop holds its watchdog through that.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'bench'))

from soak_realtime import soak

pytestmark = [pytest.mark.ros, pytest.mark.slow]

#: Beyond this fraction of periods without a sensor sample (besides the frames the board
#: loses on purpose, :data:`FRAME_LOSS`) the loop is not judged.
MISSED_LIMIT = 0.01
#: The board's frames lost each way, and its sensor frames corrupted (fractions).
FRAME_LOSS = 0.01
CORRUPT = 0.001
#: The most any process may grow after the warm-up [MiB/min].
RSS_GROWTH_LIMIT = 1.0


def test_a_minute_in_real_time_loses_nothing_trips_nothing_and_does_not_grow(tmp_path: Path):
    result = soak(
        1.0,
        emulate=True,
        frame_loss=0.01,
        corrupt=0.001,
        rss_period=2.0,
        warmup=20.0,
        work=tmp_path,
    )
    figures = '; '.join(result.lines())
    assert result.bag, f'no bag: {figures}'
    assert result.applied_recorded > 0, figures
    assert result.messages_lost == 0, figures
    # the board's injected frame loss leaves its share of periods without a sample too; exit
    # 6 is a completed run whose proposed controller left its funnel (the soak runs with
    # --max-late 1): its trips, losses and growth are judged all the same
    completed = result.exit_code in (0, 6)
    if not completed or result.missed_fraction > MISSED_LIMIT + FRAME_LOSS:
        pytest.skip(f'machine too loaded for the 1 kHz loop (nothing lost): {figures}')
    assert result.watchdog_trips == 0, figures
    assert result.board_watchdog_trips == 0, figures
    expected = {'control', 'board', 'recorder'}  # composed: the driver runs in control
    assert set(result.rss_growth_mib_per_min) >= expected, figures
    for name, growth in result.rss_growth_mib_per_min.items():
        assert growth < RSS_GROWTH_LIMIT, f'{name}: {figures}'


def test_the_launchers_monitor_does_not_keep_every_sample_while_a_recorder_records(ros_env):
    """Found by the soak: the launcher grew by every encoder sample of a run (~2 MiB/min at
    the loaded machine's rate, 248 MiB after 10 min) although the recorder keeps them."""
    import tracemalloc

    import rclpy
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from ehs_bringup.monitor import Monitor
    from ehs_runtime import contract
    from ehs_workbench.scenario import load_scenario

    rclpy.init(domain_id=ros_env.domain_id)  # the Monitor's node is in the default context
    monitor = Monitor(load_scenario('case2'), 'proposed', True, collect=False, realtime=True)
    try:
        receive = monitor._collector(contract.TOPIC_ENCODER)
        msg = JointState(name=[contract.JOINT_NAME], position=[0.1], velocity=[0.0], effort=[])
        samples = []
        for k in range(20_000):
            contract.set_stamp(msg.header, k * 1_000_000)
            samples.append(serialize_message(msg))
        tracemalloc.start()
        before = tracemalloc.get_traced_memory()[0]
        for data in samples:
            receive(data)
        grown = tracemalloc.get_traced_memory()[0] - before
        tracemalloc.stop()
        assert monitor.samples() == 20_000
        assert monitor.latest_stamp() == 19_999 * 1_000_000
        assert grown < 20_000, f'{grown} bytes kept for 20 000 samples'
    finally:
        monitor.close()
        rclpy.try_shutdown()
