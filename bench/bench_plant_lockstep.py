# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Lockstep throughput of the plant node against stand-in nodes, with CPU per process.

Modes (every node is a separate process, started with this interpreter and the sources):

- ``echo`` (default): the plant against a minimal controller that answers each encoder
  sample with a valve/command of the same stamp (``--subscribe-all``: it also subscribes to
  every other plant topic, like estimator + recorder would);
- ``graph``: the shape of the real loop with trivial cores: planner (on /clock → reference/raw
  and reference/planned), estimator (encoder, pressure/a, pressure/b at t_k and valve/applied
  at t_(k−1), matched by stamp → estimate), controller (estimate + reference/planned →
  valve/command): 4 processes, the message pattern of docs/spec.md §6;
- ``pingpong``: two processes bouncing one JointState; prints the per-hop cost (half the
  round trip) of a spin method.

The launcher part (this process) waits until every subscription of the graph is matched,
calls ``/ehs/sim/start`` and then leaves the domain. Steps/s is measured by the last node of
the loop between the first and the last sample; CPU per process is utime + stime from
``/proc/<pid>/stat`` over the same interval. ``--spin`` picks the spin method of every node
(``EHS_SPIN``: waitset, events, stock; several, comma-separated, are run one after another).

Example::

    .venv/bin/python bench/bench_plant_lockstep.py --samples 5000 --spin waitset,stock
    .venv/bin/python bench/bench_plant_lockstep.py --mode graph --samples 5000
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))
for _pkg in ('ehs_plant',):
    sys.path.insert(0, str(ROOT / _pkg))

from ros_harness import (  # noqa: E402
    ManagedProcess,
    RosEnv,
    cleanup_shm,
    node_command,
    shm_files,
)

T_NS = 1_000_000
_DONE = re.compile(r'DONE first=(\d+) last=(\d+) n=(\d+)')
_TICK = os.sysconf('SC_CLK_TCK')


# -- stand-in nodes (run as child processes) -------------------------------------------


def _stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


_TRACE_WINDOW = range(1000, 1050)  # samples whose message timeline --trace records


def _trace_subscriptions(node, trace: list) -> None:
    """Wrap every later subscription: record (topic, k, publish, DDS receive, callback) ns.

    Publish and receive times are the DDS source and reception timestamps (system clock),
    the callback time is ``time.time_ns()`` on entry.
    """
    create = node.create_subscription

    def create_traced(msg_type, topic, callback, qos):
        def traced(msg, info):
            now = time.time_ns()
            header = getattr(msg, 'header', None)
            stamp = msg.clock if header is None else header.stamp
            k = _stamp_ns(stamp) // T_NS
            if k in _TRACE_WINDOW:
                trace.append((topic, k, info['source_timestamp'], info['received_timestamp'], now))
            return callback(msg)

        return create(msg_type, topic, traced, qos)

    node.create_subscription = create_traced


def _child(role: str, samples: int, subscribe_all: bool) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import FluidPressure, JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from ehs_plant import contract
    from ehs_runtime.spinner import make_spinner

    qos = contract.LOOP_QOS
    rclpy.init()
    node = Node(f'bench_{role.replace("-", "_")}', namespace='/ehs')
    state = {'n': 0, 'first': 0, 'last': 0}
    trace_dir = os.environ.get('EHS_BENCH_TRACE')
    trace: list[tuple] = []
    if trace_dir:
        _trace_subscriptions(node, trace)

    def count() -> None:
        now = time.monotonic_ns()
        if state['n'] == 0:
            state['first'] = now
        state['last'] = now
        state['n'] += 1

    def command_pub():
        pub = node.create_publisher(JointState, contract.TOPIC_VALVE_COMMAND, qos)
        msg = JointState()
        msg.name = [contract.VALVE_NAME]

        def send(header, u: float) -> None:
            msg.header.stamp = header.stamp
            msg.effort = [u]
            pub.publish(msg)

        return send

    if role in ('echo', 'ping-echo'):
        send = command_pub()

        def on_encoder(msg) -> None:
            count()
            send(msg.header, 1.0)

        node.create_subscription(JointState, contract.TOPIC_ENCODER, on_encoder, qos)
        if subscribe_all:
            for msg_type, topic in (
                (FluidPressure, contract.TOPIC_PRESSURE_A),
                (FluidPressure, contract.TOPIC_PRESSURE_B),
                (JointState, contract.TOPIC_VALVE_APPLIED),
                (JointState, contract.TOPIC_SIM_TRUTH),
                (Clock, contract.TOPIC_CLOCK),
            ):
                node.create_subscription(msg_type, topic, lambda _m: None, qos)
    elif role == 'pinger':
        pub = node.create_publisher(JointState, contract.TOPIC_ENCODER, qos)
        ping = JointState()
        ping.name = [contract.JOINT_NAME]

        def send_ping(k: int) -> None:
            contract.set_stamp(ping.header, k * T_NS)
            ping.position = [0.0]
            pub.publish(ping)

        def on_command(msg) -> None:
            count()
            if state['n'] < samples:
                send_ping(state['n'])

        node.create_subscription(JointState, contract.TOPIC_VALVE_COMMAND, on_command, qos)
        while pub.get_subscription_count() == 0:
            time.sleep(0.01)
        time.sleep(0.5)
        send_ping(0)
    elif role == 'planner':
        raw = node.create_publisher(JointTrajectory, contract.TOPIC_REFERENCE_RAW, qos)
        planned = node.create_publisher(JointTrajectory, contract.TOPIC_REFERENCE_PLANNED, qos)
        traj = JointTrajectory()
        traj.joint_names = [contract.JOINT_NAME]

        def on_clock(msg) -> None:
            count()
            traj.header.stamp = msg.clock
            traj.points = [
                JointTrajectoryPoint(positions=[0.1], velocities=[0.0], accelerations=[0.0])
            ]
            raw.publish(traj)
            planned.publish(traj)

        node.create_subscription(Clock, contract.TOPIC_CLOCK, on_clock, qos)
    elif role == 'estimator':
        pub = node.create_publisher(JointState, contract.TOPIC_ESTIMATE, qos)
        est = JointState()
        est.name = list(contract.ESTIMATE_NAMES)
        held: dict[str, dict[int, object]] = {'e': {}, 'a': {}, 'b': {}, 'u': {}}
        next_k = [0]

        def try_step() -> None:
            k = next_k[0]
            t = k * T_NS
            if t in held['e'] and t in held['a'] and t in held['b']:
                if k > 0 and (t - T_NS) not in held['u']:
                    return
                msg = held['e'].pop(t)
                held['a'].pop(t)
                held['b'].pop(t)
                held['u'].pop(t - T_NS, None)
                count()
                est.header.stamp = msg.header.stamp
                est.position = [msg.position[0], 0.0, 0.0, 0.0, 0.0, 0.0]
                pub.publish(est)
                next_k[0] = k + 1

        def keep(key):
            def callback(msg) -> None:
                held[key][_stamp_ns(msg.header.stamp)] = msg
                try_step()

            return callback

        node.create_subscription(JointState, contract.TOPIC_ENCODER, keep('e'), qos)
        node.create_subscription(FluidPressure, contract.TOPIC_PRESSURE_A, keep('a'), qos)
        node.create_subscription(FluidPressure, contract.TOPIC_PRESSURE_B, keep('b'), qos)
        node.create_subscription(JointState, contract.TOPIC_VALVE_APPLIED, keep('u'), qos)
    elif role == 'controller':
        send = command_pub()
        held_est: dict[int, object] = {}
        held_ref: dict[int, object] = {}

        def try_command(t: int) -> None:
            if t in held_est and t in held_ref:
                msg = held_est.pop(t)
                held_ref.pop(t)
                count()
                send(msg.header, 20.0 * (0.1 - msg.position[0]))

        def on_estimate(msg) -> None:
            t = _stamp_ns(msg.header.stamp)
            held_est[t] = msg
            try_command(t)

        def on_reference(msg) -> None:
            t = _stamp_ns(msg.header.stamp)
            held_ref[t] = msg
            try_command(t)

        node.create_subscription(JointState, contract.TOPIC_ESTIMATE, on_estimate, qos)
        node.create_subscription(
            JointTrajectory, contract.TOPIC_REFERENCE_PLANNED, on_reference, qos
        )
    else:
        raise SystemExit(f'unknown role {role!r}')

    spinner = make_spinner(node)
    print(f'READY {role}', flush=True)
    try:
        spinner.spin(until=lambda: state['n'] >= samples)
        if trace_dir:
            Path(trace_dir, f'{role}.json').write_text(json.dumps(trace))
        wakeups = getattr(spinner, 'wakeups', None)  # the wait-set Spinner counts them
        print(f'DONE first={state["first"]} last={state["last"]} n={state["n"]}', flush=True)
        if wakeups is not None:
            print(f'{role}: {wakeups / max(state["n"], 1):.2f} wake-ups per sample', flush=True)
        time.sleep(0.5)  # let the last messages be acknowledged
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        spinner.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


# -- the launcher part ------------------------------------------------------------------


def _cpu_seconds(pid: int) -> float | None:
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / _TICK


class CpuSampler(threading.Thread):
    """Samples utime + stime of some processes every 10 ms: (monotonic ns, cpu s) series."""

    def __init__(self, procs: dict[str, ManagedProcess]) -> None:
        super().__init__(daemon=True)
        self.procs = procs
        self.series: dict[str, list[tuple[int, float]]] = {name: [] for name in procs}
        self.stop_event = threading.Event()

    def run(self) -> None:
        while not self.stop_event.is_set():
            now = time.monotonic_ns()
            for name, proc in self.procs.items():
                cpu = _cpu_seconds(proc.pid)
                if cpu is not None:
                    self.series[name].append((now, cpu))
            time.sleep(0.01)

    def between(self, name: str, t0: int, t1: int) -> float:
        series = self.series[name]

        def at(t: int) -> float:
            before = [c for ts, c in series if ts <= t]
            return before[-1] if before else (series[0][1] if series else 0.0)

        return at(t1) - at(t0)


def _wait_graph(env: RosEnv, subs: dict[str, int], pubs: dict[str, int], timeout: float) -> None:
    """Like the launcher: wait for the subscriptions, then call /ehs/sim/start."""
    import rclpy
    from rclpy.context import Context
    from std_srvs.srv import Trigger

    from ehs_runtime.contract import SERVICE_SIM_START
    from ehs_runtime.spinner import Spinner

    os.environ.update({k: env.env[k] for k in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_LOG_DIR')})
    context = Context()
    rclpy.init(context=context, domain_id=env.domain_id)
    node = rclpy.create_node('bench_launcher', namespace='/ehs', context=context)
    spinner = Spinner(node)
    try:
        deadline = time.monotonic() + timeout
        client = node.create_client(Trigger, SERVICE_SIM_START)
        spinner.refresh()

        def matched() -> bool:
            return all(node.count_subscribers(t) >= n for t, n in subs.items()) and all(
                node.count_publishers(t) >= n for t, n in pubs.items()
            )

        while not (matched() and client.service_is_ready()):
            if time.monotonic() > deadline:
                raise SystemExit('the graph did not come up')
            spinner.spin_once(0.05)
        time.sleep(0.3)  # endpoint discovery completes on both sides
        future = client.call_async(Trigger.Request())
        while not future.done():
            spinner.spin_once(0.05)
        if not future.result().success:
            raise SystemExit(f'sim/start failed: {future.result().message}')
    finally:
        spinner.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def run_once(
    mode: str, spin: str, samples: int, subscribe_all: bool, domain_id: int, trace: bool = False
) -> dict:
    with tempfile.TemporaryDirectory(prefix='ehs_bench_log_') as tmp:
        return _run_once(mode, spin, samples, subscribe_all, domain_id, trace, Path(tmp))


def _run_once(
    mode: str,
    spin: str,
    samples: int,
    subscribe_all: bool,
    domain_id: int,
    trace: bool,
    log_dir: Path,
) -> dict:
    env = RosEnv.create(domain_id, log_dir)
    env.env['EHS_SPIN'] = spin
    if trace:
        env.env['EHS_BENCH_TRACE'] = str(log_dir)
    me = [sys.executable, str(Path(__file__).resolve())]
    common = ['--samples', str(samples)] + (['--subscribe-all'] if subscribe_all else [])
    procs: dict[str, ManagedProcess] = {}
    if mode == 'pingpong':
        procs['echo'] = ManagedProcess([*me, '--role', 'ping-echo', *common], env.env, 'echo')
        procs['pinger'] = ManagedProcess([*me, '--role', 'pinger', *common], env.env, 'pinger')
        last = 'pinger'
    else:
        duration = samples * T_NS * 1e-9
        plant_cmd = node_command('ehs_plant.plant_node', '-p', f'duration:={duration!r}')
        procs['plant'] = ManagedProcess(plant_cmd, env.env, 'plant')
        roles = ['echo'] if mode == 'echo' else ['planner', 'estimator', 'controller']
        for role in roles:
            procs[role] = ManagedProcess([*me, '--role', role, *common], env.env, role)
        last = roles[-1]
    sampler = CpuSampler(procs)
    sampler.start()
    try:
        for name, proc in procs.items():
            if name != 'plant':
                proc.wait_for_line(r'READY', timeout=30.0)
        if mode != 'pingpong':
            subs = {'/ehs/encoder': 1, '/ehs/valve/command': 1}
            pubs = {'/ehs/valve/command': 1}
            if mode == 'graph':
                subs.update(
                    {
                        '/clock': 1,
                        '/ehs/pressure/a': 1,
                        '/ehs/pressure/b': 1,
                        '/ehs/valve/applied': 1,
                        '/ehs/estimate': 1,
                        '/ehs/reference/planned': 1,
                    }
                )
            _wait_graph(env, subs, pubs, 30.0)
        match = procs[last].wait_for_line(_DONE, timeout=60.0 + samples * 5e-3)
        t0, t1, n = (int(g) for g in match.groups())
        for proc in procs.values():  # every node ends by itself after the last sample
            proc.wait(timeout=30.0)
    finally:
        sampler.stop_event.set()
        sampler.join()
        codes = {name: proc.stop() for name, proc in procs.items()}
    elapsed = (t1 - t0) * 1e-9
    steps = (n - 1) / elapsed
    cpu = {name: sampler.between(name, t0, t1) / elapsed for name in procs}
    notes = [line for p in procs.values() for line in p.lines if 'wake-ups per sample' in line]
    if trace:
        notes += _timeline(log_dir, list(procs))
    return {
        'mode': mode,
        'spin': spin,
        'steps_per_s': steps,
        'cpu': cpu,
        'codes': codes,
        'notes': notes,
    }


def _timeline(trace_dir: Path, names: list[str]) -> list[str]:
    """Median over the traced samples of each message's publish / receive / callback times.

    Times are in µs after the publication of the encoder sample of the same k.
    """
    from ehs_runtime.contract import TOPIC_ENCODER

    rows: dict[tuple[str, str], list[tuple[float, float, float]]] = {}
    starts: dict[int, int] = {}
    records = []
    for name in names:
        path = trace_dir / f'{name}.json'
        if path.exists():
            for topic, k, sent, received, called in json.loads(path.read_text()):
                records.append((name, topic, k, sent, received, called))
                if topic == TOPIC_ENCODER:
                    starts[k] = sent if k not in starts else min(starts[k], sent)
    for name, topic, k, sent, received, called in records:
        if k in starts:
            t0 = starts[k]
            rows.setdefault((name, topic), []).append(
                ((sent - t0) / 1e3, (received - t0) / 1e3, (called - t0) / 1e3)
            )
    out = ['timeline (µs after the encoder of sample k is published; median of 50 samples):']
    for (name, topic), values in sorted(rows.items(), key=lambda kv: sorted(kv[1])[0][0]):
        med = [sorted(v[i] for v in values)[len(values) // 2] for i in range(3)]
        out.append(
            f'  {topic:24s} -> {name:10s} published {med[0]:7.0f}  received {med[1]:7.0f}  '
            f'callback {med[2]:7.0f}'
        )
    return out


def _report(result: dict, samples: int) -> None:
    cpu = ', '.join(f'{name} {100 * share:.0f} %' for name, share in result['cpu'].items())
    total = sum(result['cpu'].values())
    if result['mode'] == 'pingpong':
        hop = 0.5e6 / result['steps_per_s']
        print(
            f'pingpong {result["spin"]:8s}: {hop:6.1f} us/hop '
            f'({result["steps_per_s"]:.0f} round trips/s); CPU of a core: {cpu}'
        )
        return
    print(
        f'{result["mode"]:5s} {result["spin"]:8s}: {result["steps_per_s"]:7.0f} steps/s over '
        f'{samples} samples; CPU of a core: {cpu} (total {100 * total:.0f} %, '
        f'{1e6 * total / result["steps_per_s"]:.0f} us CPU per step); exit codes '
        f'{result["codes"]}'
    )
    for note in result['notes']:
        print(f'    {note}')


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--mode', choices=('echo', 'graph', 'pingpong'), default='echo')
    parser.add_argument('--samples', type=int, default=5000)
    parser.add_argument('--spin', default='waitset', help='waitset,events,stock (comma list)')
    parser.add_argument('--subscribe-all', action='store_true')
    parser.add_argument(
        '--trace', action='store_true', help='print the median message timeline of a sample'
    )
    parser.add_argument('--role', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.role:
        return _child(args.role, args.samples, args.subscribe_all)
    import domain_coordinator

    error: BaseException | None = None
    before = shm_files()
    with domain_coordinator.domain_id() as domain_id:
        # domain_id() cannot take an exception thrown into it: keep it out, re-raise after.
        try:
            for spin in args.spin.split(','):
                _report(
                    run_once(
                        args.mode, spin, args.samples, args.subscribe_all, domain_id, args.trace
                    ),
                    args.samples,
                )
        except BaseException as exc:  # noqa: BLE001 - re-raised below
            error = exc
    cleanup_shm(before)  # Fast DDS files a killed child may have left
    if error is not None:
        raise error
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
