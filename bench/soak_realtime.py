# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Soak: the real-time loop for minutes, then what went wrong and what grew.

Runs ``ehs_launch --realtime --compose`` (the control nodes in one process, the actuator and
the recorder beside them) on case 2 lengthened to ``--minutes``, and prints:

- **watchdog trips**: the actuator's ``no fresh valve/command`` errors (each one put the
  valve at 0 V during the run);
- **late fraction** and missed actuator samples (the launcher's timing meta);
- **RSS growth** per process [MiB/min]: a least-squares slope of ``VmRSS`` sampled every
  ``--rss-period`` s, after a warm-up of ``--warmup`` s (allocators and DDS pools fill up
  first);
- **messages lost**: ``valve/applied`` samples missing from the bag between its first and
  last one. The actuator publishes exactly one per period, every period (missed ticks are
  stepped and published late), so the recorder's count must equal the published count
  ``(last - first) / T + 1``, less the jumps of an actuator suspended for over a second
  (more than :data:`MAX_REPLAYED` ticks at once are skipped, and counted apart).

``--emulate`` runs the actuator as the valve driver on the emulated board instead
(``ehs_launch --realtime --emulate``: authenticated protocol version 2, a fresh rig key per
run) with ``--frame-loss`` of the board's frames lost each way and ``--corrupt`` of its sensor
frames with a byte flipped (the emulator's fault plan, :data:`EMULATOR_FAULTS_FLAG`; the
driver drops a frame whose MAC fails); the board's own watchdog trips are counted too. With
the simulated plant (the default) there are no frames, and loss and corruption do not apply.

Example::

    .venv/bin/python bench/soak_realtime.py --minutes 10 --emulate   # 1 % lost, 0.1 % corrupted
    .venv/bin/python bench/soak_realtime.py --minutes 1 --json soak.json

Run ``bench/bench_offline.py`` beside it for the machine's speed.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))

from ros_harness import ManagedProcess, RosEnv, child_processes  # noqa: E402

#: The actuator's fault when its watchdog trips (plant_node or valve_driver_node:
#: ``SafetySupervisor``'s reason, logged when the fault latches).
WATCHDOG_TRIP = re.compile(r'watchdog: no valid valve/command for')
#: The emulated board's summary when it stops: its own watchdog trips (only when non-zero).
BOARD_TRIPS = re.compile(r'ehs_board_emulator: stopped: .*\bwatchdog_trips=(\d+)')
#: How ``ehs_launch --emulate`` is given the emulator's fault plan (``ehs_board_emulator
#: --faults YAML``).
EMULATOR_FAULTS_FLAG = '--emulator-faults'
#: The launcher's child names by a word of their command line.
CHILDREN = {
    'ehs_bringup.container': 'control',
    'plant_node': 'plant',
    'valve_driver_node': 'valve_driver',
    'recorder_node': 'recorder',
    'ehs_plant.emulator.cli': 'board',
}


@dataclass
class SoakResult:
    """What one soak run measured."""

    minutes: float
    actuator: str
    frame_loss: float | None
    exit_code: int
    watchdog_trips: int
    late_fraction: float | None
    overruns: int | None
    corrupt: float | None = None
    board_watchdog_trips: int = 0
    missed_fraction: float = float('nan')
    rss_mib: dict[str, list[float]] = field(default_factory=dict)
    rss_growth_mib_per_min: dict[str, float] = field(default_factory=dict)
    applied_published: int = 0
    applied_recorded: int = 0
    actuator_skipped: int = 0
    messages_lost: int = 0
    bag: str = ''

    def lines(self) -> list[str]:
        loss = 'n/a (simulated plant)' if self.frame_loss is None else f'{self.frame_loss:.1%}'
        if self.corrupt is not None:
            loss += f' each way, {self.corrupt:.1%} of sensor frames corrupted'
        growth = ', '.join(f'{n} {g:+.3f}' for n, g in sorted(self.rss_growth_mib_per_min.items()))
        final = ', '.join(f'{n} {v[-1]:.1f}' for n, v in sorted(self.rss_mib.items()) if v)
        late = 'n/a' if self.late_fraction is None else f'{self.late_fraction:.2%}'
        return [
            f'soak: {self.minutes:g} min real time, actuator {self.actuator}, '
            f'frame loss {loss}, launcher exit {self.exit_code}',
            f'watchdog trips: {self.watchdog_trips} (actuator), '
            f'{self.board_watchdog_trips} (board)',
            f'late fraction: {late}; missed actuator samples: {self.overruns} (launcher), '
            f'{self.missed_fraction:.1%} of the periods without an encoder sample (bag)',
            f'RSS growth [MiB/min]: {growth}',
            f'RSS at the end [MiB]: {final}',
            f'messages lost: {self.messages_lost} (valve/applied: {self.applied_recorded} '
            f'recorded of {self.applied_published} published; {self.actuator_skipped} '
            'samples skipped by a suspended actuator)',
        ]


def _scenario(folder: Path, minutes: float) -> Path:
    from ehs_workbench.scenario import scenario_path

    data = yaml.safe_load(scenario_path('case2').read_text())
    duration = minutes * 60.0
    data['scenario'].update(name='soak', duration=duration, metrics={'windows': [[0, duration]]})
    path = folder / 'soak.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


def _rss_mib(pid: int) -> float | None:
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def _slope_per_min(times: list[float], values: list[float]) -> float:
    if len(times) < 3:
        return float('nan')
    return float(np.polyfit(np.asarray(times) / 60.0, np.asarray(values), 1)[0])


#: A real-time plant that missed more ticks than this at once (suspended for over a second)
#: does not replay them (plant_node): such a jump is not a lost message.
MAX_REPLAYED = 1000


def _stamps(bag: Path, topic: str) -> set[int]:
    from rosbags.rosbag2 import Reader

    from ehs_runtime import contract, wire

    name = contract.resolve(topic)
    stamps = set()
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == name]
        for _c, _t, raw in reader.messages(connections=conns):
            stamps.add(wire.read_joint_state(raw)[0])
    return stamps


def missed_fraction(bag: Path, period_ns: int) -> float:
    """The fraction of periods without an encoder sample (the actuator's missed ticks)."""
    from ehs_runtime import contract

    stamps = _stamps(bag, contract.TOPIC_ENCODER)
    if len(stamps) < 2:
        return 1.0
    return 1.0 - len(stamps) / ((max(stamps) - min(stamps)) // period_ns + 1)


def applied_counts(bag: Path, period_ns: int) -> tuple[int, int, int]:
    """``valve/applied`` in the bag: (published, recorded, skipped by the actuator).

    Published: every period between the first and the last recorded sample, less the
    samples of jumps longer than :data:`MAX_REPLAYED` (skipped, never published).
    """
    from ehs_runtime import contract

    stamps = _stamps(bag, contract.TOPIC_VALVE_APPLIED)
    if not stamps:
        return 0, 0, 0
    steps = np.diff(np.sort(np.fromiter(stamps, dtype=np.int64))) // period_ns
    skipped = int((steps[steps > MAX_REPLAYED + 1] - 1).sum())
    published = int(steps.sum()) + 1 - skipped
    return published, len(stamps), skipped


def soak(
    minutes: float,
    *,
    emulate: bool = False,
    frame_loss: float = 0.01,
    corrupt: float = 0.001,
    rss_period: float = 5.0,
    warmup: float = 20.0,
    work: Path | None = None,
    log: Any = None,
) -> SoakResult:
    """Run the soak and return its figures (see the module doc); the launcher's output goes
    to ``<work>/launcher.log``."""
    work = Path(work or tempfile.mkdtemp(prefix='soak_'))
    bag_dir, out = work / 'bags', work / 'run.json'
    argv = [sys.executable, '-m', 'ehs_bringup.launcher', '--realtime', '--compose']
    argv += ['--scenario', str(_scenario(work, minutes)), '--controller', 'proposed']
    argv += ['--bag-dir', str(bag_dir), '--json', str(out)]
    argv += ['--run-timeout', str(minutes * 60.0 * 3 + 120.0)]
    # The soak judges its own figures (trips, losses, growth): a run that completed is one to
    # judge, however many of its commands the injected frame loss made late.
    argv += ['--max-late', '1']
    if emulate:
        faults = work / 'faults.yaml'  # the emulator's fault plan: % of frames lost each way
        pct = 100.0 * frame_loss
        plan = {'drop': pct, 'drop_commands': pct, 'corrupt': 100.0 * corrupt, 'seed': 1}
        faults.write_text(yaml.safe_dump(plan))
        argv += ['--emulate', EMULATOR_FAULTS_FLAG, str(faults)]
    # The launcher claims a free domain itself; RosEnv gives the discovery range and logs.
    env = RosEnv.create(0, work / 'ros_log').env
    env.pop('ROS_DOMAIN_ID', None)
    proc = ManagedProcess(argv, env, name='soak')
    rss: dict[str, list[float]] = {}
    rss_t: dict[str, list[float]] = {}
    t0: float | None = None
    try:
        proc.wait_for_line(r'engaging at actuator stamp', timeout=300.0)
        t0 = time.monotonic()
        # Sampled while the run goes on: after it the launcher reads the whole bag for the
        # metrics, which is not growth.
        while proc.running() and 'scenario complete' not in proc.output:
            now = time.monotonic() - t0
            pids = {'launcher': proc.pid}
            for pid, cmd in child_processes(proc.pid).items():
                name = next((n for word, n in CHILDREN.items() if word in cmd), None)
                if name is not None:
                    pids[name] = pid
            for name, pid in pids.items():
                value = _rss_mib(pid)
                if value is not None:
                    rss.setdefault(name, []).append(value)
                    rss_t.setdefault(name, []).append(now)
            if log is not None and int(now) % 60 < rss_period and now > 1.0:
                log(
                    f'{now / 60.0:5.1f} min: RSS '
                    + ', '.join(f'{n} {v[-1]:.1f}' for n, v in rss.items())
                )
            end = time.monotonic() + rss_period
            while proc.running() and time.monotonic() < end:
                time.sleep(0.2)
        code = proc.wait(timeout=60.0)
    finally:
        proc.stop()
        (work / 'launcher.log').write_text(proc.output + '\n')
    growth = {}
    for name, values in rss.items():
        keep = [i for i, t in enumerate(rss_t[name]) if t >= warmup]
        growth[name] = _slope_per_min([rss_t[name][i] for i in keep], [values[i] for i in keep])
    meta: dict[str, Any] = {}
    if out.is_file():
        meta = json.loads(out.read_text()).get('meta', {})
    from ehs_workbench.bag.reader import find_bags

    bags = find_bags([bag_dir]) if bag_dir.is_dir() else []
    published = recorded = skipped = 0
    missed = float('nan')
    if bags:
        published, recorded, skipped = applied_counts(bags[0], 1_000_000)
        missed = missed_fraction(bags[0], 1_000_000)
    return SoakResult(
        minutes=minutes,
        actuator='valve driver on the emulated board' if emulate else 'simulated plant',
        frame_loss=frame_loss if emulate else None,
        corrupt=corrupt if emulate else None,
        exit_code=code,
        watchdog_trips=sum(1 for line in proc.lines if WATCHDOG_TRIP.search(line)),
        board_watchdog_trips=sum(
            int(m.group(1)) for line in proc.lines if (m := BOARD_TRIPS.search(line))
        ),
        late_fraction=meta.get('late_fraction'),
        overruns=meta.get('overruns'),
        missed_fraction=missed,
        rss_mib=rss,
        rss_growth_mib_per_min=growth,
        applied_published=published,
        applied_recorded=recorded,
        actuator_skipped=skipped,
        messages_lost=published - recorded,
        bag=str(bags[0]) if bags else '',
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--minutes', type=float, default=10.0, help='real time to run [min]')
    parser.add_argument(
        '--emulate', action='store_true', help='the valve driver on the emulated board'
    )
    parser.add_argument(
        '--frame-loss', type=float, default=0.01, help='with --emulate: board frames lost'
    )
    parser.add_argument(
        '--corrupt',
        type=float,
        default=0.001,
        help='with --emulate: sensor frames with a byte flipped (fraction)',
    )
    parser.add_argument('--rss-period', type=float, default=5.0, help='RSS sampling [s]')
    parser.add_argument('--warmup', type=float, default=20.0, help='RSS ignored before [s]')
    parser.add_argument('--json', type=Path, help='write the figures here')
    args = parser.parse_args()
    result = soak(
        args.minutes,
        emulate=args.emulate,
        frame_loss=args.frame_loss,
        corrupt=args.corrupt,
        rss_period=args.rss_period,
        warmup=args.warmup,
        log=lambda m: print(m, flush=True),
    )
    for line in result.lines():
        print(line)
    if args.json:
        args.json.write_text(json.dumps(asdict(result), indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
