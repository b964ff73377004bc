# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""How ``ehs_launch`` follows a started run, and the exit code it ends with.

Lockstep (:func:`connect_lockstep`, :func:`start_time`, :func:`follow_lockstep`): wait until
the graph is connected, trigger the plant, follow it to the end of the scenario. Real time
(:func:`run_realtime`): the rig's sequence of docs/realtime.md. Both stop on Ctrl-C/SIGTERM
(:class:`StopRequest`), when a node dies and at the run's wall-time limit; the caller stops
the processes. The monitor is :class:`ehs_bringup.monitor.Monitor`.
"""

from __future__ import annotations

import signal
import sys
import time
from collections.abc import Callable
from typing import Any

from ehs_bringup.launch_plan import LaunchPlan
from ehs_bringup.processes import ProcessGroup
from ehs_runtime.engagement import EngagementSettings
from ehs_workbench.offline import EXIT_DIVERGED

__all__ = [
    'EXIT_ACTUATOR_FAULT',
    'EXIT_DIVERGED',
    'EXIT_HELP',
    'EXIT_NODE_FAILED',
    'EXIT_NOT_CONNECTED',
    'EXIT_STALLED',
    'StopRequest',
    'connect_lockstep',
    'follow_lockstep',
    'log',
    'run_realtime',
    'start_time',
]

#: Exit code when a node died or failed.
EXIT_NODE_FAILED = 3
#: Exit code when the graph did not connect in time.
EXIT_NOT_CONNECTED = 4
#: Exit code when the actuator latched a fault during a real-time run (it is at 0 V).
EXIT_ACTUATOR_FAULT = 5
#: Exit code when a lockstep graph stalled (no new sample for ``--stall-timeout``) and the
#: run up to there had not diverged (one that had exits :data:`EXIT_DIVERGED`).
EXIT_STALLED = 7
#: ``ehs_launch``'s exit codes (its ``--help`` epilog; :data:`EXIT_DIVERGED` is 6).
EXIT_HELP = (
    'exit status: 0 the scenario completed and every node exited cleanly; 2 bad input, '
    'refused before any node starts; '
    f'{EXIT_NODE_FAILED} a node died or failed, or the run timed out; '
    f'{EXIT_NOT_CONNECTED} the graph did not connect in time, or the engagement was refused; '
    f'{EXIT_ACTUATOR_FAULT} the actuator latched a fault in a real-time run (valve at 0 V); '
    f'{EXIT_DIVERGED} the run diverged (a state or the command non-finite, or '
    '|x1 - x1d| beyond 0.5 rad more than the reference travel and the initial error '
    'explain), whether it completed or its lockstep graph stalled after it (a node refuses '
    'to pass on a non-finite value): the table says "diverged at t = ... s"; in real time '
    'also a run that did not keep time (more than --max-late of its samples late) or whose '
    'proposed controller left its funnel (the verdict line says which); '
    f'{EXIT_STALLED} the lockstep graph stalled (no new sample for --stall-timeout) in a run '
    'that had not diverged; 130 / 143 stopped by SIGINT (Ctrl-C) / '
    'SIGTERM, also after the scenario completed (docs/reliability.md)'
)
#: The real-time actuator's sensors are checked over this many samples before engaging.
SENSOR_CHECK_SAMPLES = 50
#: Engage this long [s] of actuator time after the latest sample seen (the parameter set
#: reaches both nodes before that stamp).
ENGAGE_DELAY = 0.2
#: How long [s] a refused arming is asked again (the controller's commands may not flow yet).
ARM_PATIENCE = 3.0
#: How long [s] the launcher waits, after a real-time run, for the recorder to have it all.
RECORDER_CATCH_UP = 10.0
#: Engagement requests before giving up (each one twice as far ahead as the one before).
ENGAGE_ATTEMPTS = 4
#: The controller's ramp to 0 V at the end of a real-time run [s].
STOP_RAMP = EngagementSettings().stop_ramp


def log(message: str) -> None:
    """One line of the launcher's own on stderr."""
    print(f'[ehs_launch] {message}', file=sys.stderr, flush=True)


class StopRequest:
    """SIGINT or SIGTERM received by the launcher (install :meth:`on_signal` as handler)."""

    def __init__(self) -> None:
        self.signal: int | None = None

    def on_signal(self, signum: int, _frame: Any) -> None:
        self.signal = signum

    @property
    def requested(self) -> bool:
        return self.signal is not None

    def exit_code(self) -> int:
        """130 after SIGINT, 143 after SIGTERM (the shell's 128 + signal)."""
        return 130 if self.signal == signal.SIGINT else 143


class RunWatch:
    """The wall-time guard of a run: its timeout, and one progress line a second."""

    def __init__(self, timeout: float) -> None:
        self.start = time.monotonic()
        self.timeout = timeout
        self._last_progress = self.start

    def expired(self, now: float, t: float) -> bool:
        """True (and logged) once the run has taken longer than its timeout."""
        if now - self.start <= self.timeout:
            return False
        log(f'run timeout after {self.timeout:.0f} s at t = {t:.3f} s')
        return True

    def progress_due(self, now: float) -> bool:
        if now - self._last_progress < 1.0:
            return False
        self._last_progress = now
        return True


def connect_lockstep(
    monitor: Any, group: ProcessGroup, plan: LaunchPlan, stop: StopRequest
) -> int:
    """Wait until the lockstep graph is connected: 0, or the exit code of why not."""
    log(f'{plan.scenario.name} / {plan.controller}: waiting for the graph to connect')
    if monitor.wait_connected(
        plan.connect_timeout,
        alive=lambda: group.first_exited() is None and not stop.requested,
    ):
        return 0
    dead = group.first_exited()
    if stop.requested:
        log('stop requested before the start')
        return 130
    if dead is not None:
        log(f'node {dead.name!r} exited with code {dead.poll()} before the start')
        return EXIT_NODE_FAILED
    log(f'graph not connected after {plan.connect_timeout} s: {monitor.missing()}')
    return EXIT_NOT_CONNECTED


def start_time(monitor: Any) -> bool:
    """Trigger the lockstep plant (``sim/start``); False (logged) when it did not accept."""
    log('graph connected: starting time')
    if monitor.start_plant(10.0):
        return True
    log('the plant did not accept sim/start')
    return False


def follow_lockstep(monitor: Any, group: ProcessGroup, plan: LaunchPlan, stop: StopRequest) -> int:
    """Spin the monitor until the plant finishes, a node dies, Ctrl-C, the graph stalls
    (:data:`EXIT_STALLED`: the caller judges the run up to there), or the timeout."""
    watch = RunWatch(plan.run_timeout)
    wall0 = watch.start
    plant_name = 'loop' if any(c.name == 'loop' for c in group.children) else 'plant'
    duration = plan.scenario.duration
    while True:
        monitor.spin_once(0.05)
        now = time.monotonic()
        if stop.requested:
            log('stop requested: shutting down')
            return stop.exit_code()
        dead = group.first_exited()
        if dead is not None:
            if dead.name == plant_name and dead.poll() == 0:
                monitor.drain(2.0)
                monitor.wall_s = now - wall0
                rate = monitor.steps_per_s() or 0.0
                log(
                    f'scenario complete: {monitor.samples()} samples in {now - wall0:.1f} s '
                    f'({rate:.0f} steps/s while running)'
                )
                return 0
            log(f'node {dead.name!r} died with code {dead.poll()}: stopping the rest')
            return EXIT_NODE_FAILED
        if watch.expired(now, monitor.sim_time()):
            return EXIT_NODE_FAILED
        quiet = min(monitor.since_new_sample(), now - wall0)
        # once every sample is in, the plant is finishing (it waits for its readers)
        if quiet > plan.stall_timeout and monitor.samples() < plan.scenario.samples:
            at = monitor.latest_stamp() * 1e-9
            log(
                f'the graph stalled at t = {at:.3f} s: no new sample for {quiet:.1f} s '
                '(--stall-timeout): stopping'
            )
            monitor.wall_s = now - wall0
            return EXIT_STALLED
        if watch.progress_due(now):
            rate = monitor.steps_per_s() or 0.0
            log(f't = {monitor.sim_time():6.3f} / {duration:.3f} s ({rate:.0f} steps/s)')


#: The processes of the loop itself (the actuator and the control nodes, composed or not):
#: ``loop_cpu_fraction`` is theirs.
LOOP_PROCESSES = frozenset(
    {'control', 'loop', 'estimator', 'planner', 'controller', 'plant', 'valve_driver'}
)


def _cpu_fractions(
    start: tuple[float, dict[str, float | None]], end: tuple[float, dict[str, float | None]]
) -> dict[str, float]:
    """Each process's CPU time over a wall-time interval, as a fraction of one core."""
    wall = end[0] - start[0]
    out = {}
    for name, cpu in end[1].items():
        before = start[1].get(name)
        if cpu is not None and before is not None and wall > 0.0:
            out[name] = (cpu - before) / wall
    return out


def loop_cpu_fraction(fractions: dict[str, float]) -> float | None:
    """The loop processes' (:data:`LOOP_PROCESSES`) share of one core, None without one."""
    mine = [v for k, v in fractions.items() if k in LOOP_PROCESSES]
    return sum(mine) if mine else None


def run_realtime(
    monitor: Any,
    group: ProcessGroup,
    plan: LaunchPlan,
    stop: StopRequest,
    start_actuator: Callable[[], None],
) -> int:
    """The rig's sequence (docs/realtime.md): connect, check sensors, standby, engage, run,
    safe stop. Returns the exit code; the caller stops every process (actuator at 0 V)."""
    rig = _RealtimeRun(monitor, group, plan, stop)
    code = rig.connect(start_actuator)
    if code is None:
        code = rig.arm()
    if code is not None:
        return code
    stamp = rig.engage()
    if stamp is None:
        return EXIT_NOT_CONNECTED
    end = stamp + round((plan.scenario.duration + STOP_RAMP + 0.1) * 1e9)
    code = rig.follow(stamp, end)
    return rig.finish(end) if code is None else code


class _RealtimeRun:
    """The steps of :func:`run_realtime`; each returns None to go on, else the exit code."""

    def __init__(
        self, monitor: Any, group: ProcessGroup, plan: LaunchPlan, stop: StopRequest
    ) -> None:
        self.monitor = monitor
        self.group = group
        self.plan = plan
        self.stop = stop
        self.scenario = plan.scenario

    def alive(self) -> bool:
        return self.group.first_exited() is None and not self.stop.requested

    def failed(self, what: str) -> int:
        dead = self.group.first_exited()
        if self.stop.requested:
            log(f'stop requested {what}')
            return self.stop.exit_code()
        if dead is not None:
            log(f'node {dead.name!r} exited with code {dead.poll()} {what}')
            return EXIT_NODE_FAILED
        log(f'timed out {what}: {self.monitor.missing()}')
        return EXIT_NOT_CONNECTED

    def connect(self, start_actuator: Callable[[], None]) -> int | None:
        """Control nodes up, then the actuator started, connected, its sensors streaming."""
        monitor, timeout = self.monitor, self.plan.connect_timeout
        name = f'{self.scenario.name} / {self.plan.controller}'
        log(f'{name}: real time at {1.0 / self.scenario.period:g} Hz; starting the control nodes')
        if not monitor.wait_subscribed(timeout, self.alive):
            return self.failed('while the control nodes started')
        what = (
            'valve driver on the board' if self.plan.board else 'simulated plant, real-time mode'
        )
        log(f'control nodes up: starting the actuator ({what})')
        start_actuator()
        if not monitor.wait_connected(timeout, self.alive):
            return self.failed('while connecting to the actuator')
        if not monitor.wait_sensors(SENSOR_CHECK_SAMPLES, timeout, self.alive):
            return self.failed('while checking the sensors')
        return None

    def arm(self) -> int | None:
        """Arm the driver, or make sure the self-arming simulated plant is armed.

        A pause of the standby commands at start-up may have latched the plant's watchdog,
        which only an explicit arm clears once the commands stream again. Either arms only
        once the controller's standby commands reach it (they start with the first
        estimates), so a refusal is asked again for a while. From the engagement on, a
        latched fault stops the run.
        """
        monitor = self.monitor
        who = 'valve driver' if self.plan.board else 'simulated plant'
        deadline = time.monotonic() + ARM_PATIENCE
        while True:
            armed, reply = monitor.arm(True, 10.0)
            if armed or time.monotonic() > deadline or not self.alive():
                break
            monitor.spin_once(0.1)
        if not armed:
            log(f'the {who} refused to arm: {reply}')
            return EXIT_NODE_FAILED
        log(f'{who}: {reply}')
        monitor.last_diagnostics.pop(self.plan.actuator, None)  # a cleared fault
        return None

    def engage(self) -> int | None:
        """Engage planner and controller at one actuator stamp: that stamp, None if refused.

        On the grid, ahead of the newest sample by enough for the request to arrive: a node
        that has already seen the stamp refuses it, so both engage at this one. The newest
        encoder sample is taken now (the monitor takes it at its wake-ups only).
        """
        monitor = self.monitor
        T = round(self.scenario.period * 1e9)
        delay = ENGAGE_DELAY
        for _attempt in range(ENGAGE_ATTEMPTS):
            monitor.spin_once(0.0)
            stamp: int = monitor.latest_stamp() + round(delay * 1e9 / T) * T
            log(f'sensors ok, controller in standby (0 V): engaging at actuator stamp {stamp} ns')
            if monitor.engage(stamp, 10.0):
                return stamp
            log(f'engagement refused: {monitor.refusals}')
            delay *= 2.0
        return None

    def follow(self, stamp: int, end: int) -> int | None:
        """The scenario from the engagement at ``stamp`` to ``end`` (the ramp to 0 V done)."""
        from rclpy.parameter import Parameter

        monitor, plan = self.monitor, self.plan
        # The simulated plant's load from the engagement (the emulated board starts its own then).
        disturbance_pending = self.scenario.disturbance.enabled and not plan.board
        watch = RunWatch(plan.run_timeout)
        cpu0: tuple[float, dict[str, float | None]] | None = None
        while monitor.latest_stamp() < end:
            monitor.spin_once(0.05)
            now = time.monotonic()
            if cpu0 is None and monitor.latest_stamp() >= stamp:
                cpu0 = (now, self._cpu())
            if not self.alive():
                return self.failed('during the run')
            fault = monitor.last_diagnostics.get(plan.actuator, {}).get('latched_fault', 'none')
            if fault != 'none':
                who = 'the valve driver' if plan.board else 'the simulated plant'
                log(f'{who} latched a fault: {fault} (valve at 0 V): stopping the run')
                return EXIT_ACTUATOR_FAULT
            if disturbance_pending and monitor.latest_stamp() >= stamp:
                disturbance_pending = False
                on = Parameter('disturbance.enabled', Parameter.Type.BOOL, True)
                if not monitor.set_parameters({'plant': [on]}, 5.0):
                    log('the plant refused disturbance.enabled')
                    return EXIT_NODE_FAILED
            t = max(0.0, (monitor.latest_stamp() - stamp) * 1e-9)
            if watch.expired(now, t):
                return EXIT_NODE_FAILED
            if watch.progress_due(now):
                log(f't = {t:6.3f} / {self.scenario.duration:.3f} s')
        monitor.wall_s = time.monotonic() - watch.start
        if cpu0 is not None:
            monitor.engaged_cpu = _cpu_fractions(cpu0, (time.monotonic(), self._cpu()))
        return None

    def _cpu(self) -> dict[str, float | None]:
        return {c.name: c.cpu_seconds() for c in self.group.children}

    def finish(self, end: int) -> int:
        """The recorder has it all, the driver disarmed: 0, or the exit code."""
        monitor = self.monitor
        if self.plan.record and not monitor.wait_recorded(end, RECORDER_CATCH_UP):
            log(f'the recorder has not recorded the run to its end after {RECORDER_CATCH_UP:g} s')
        if self.plan.board:
            disarmed, reply = monitor.arm(False, 5.0)
            log(f'scenario complete, command ramped to 0 V; valve driver: {reply}')
            if not disarmed:
                return EXIT_NODE_FAILED  # the driver still goes to 0 V on the stop below
        log('scenario complete, command ramped to 0 V: stopping (actuator safe state 0 V)')
        return 0
