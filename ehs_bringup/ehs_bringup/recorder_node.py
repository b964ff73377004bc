# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The recorder node: every loop topic, ``/clock`` and ``/diagnostics`` into one MCAP bag.

Node ``recorder`` in ``/ehs``, started by ``ehs_launch`` (``--no-record`` skips it), which
waits for its subscriptions before time starts. It subscribes with raw callbacks (the CDR
bytes are written as received, never deserialized) and
:data:`~ehs_runtime.contract.RECORDER_QOS` (reliable, keep-all), and writes a rosbag2
version-9 MCAP bag with
:class:`~ehs_workbench.bag.writer.BagWriter` (layout: :mod:`ehs_workbench.bag.format`,
docs/recording.md):

- folder ``<bag_dir>/<scenario>_<controller>_<YYYYmmdd-HHMMSS>`` (``-2``, ``-3`` … if taken);
- log time = the header stamp (lockstep: the sample time t_k; ``/clock``: its clock;
  ``/diagnostics`` and ``setpoint``, which carry no sample time: the newest sample time seen),
  or the receive time with ``log_time:=receive``;
- one channel per topic, created at its first message with the QoS its publishers offer
  (as the graph reports them, like ``ros2 bag record``);
- ``custom_data``: scenario (name, file and text), controller, git revision, the nodes'
  parameters and the command that repeats the run; at the end also the recorder's figures.

Per wake-up the :class:`~ehs_runtime.spinner.Spinner` hands over every ready message;
the callbacks only read the stamp and queue the bytes, and the batch is sorted by log time and
written after the wake-up. Every ``flush_period`` s of wall time the chunk in progress goes to
the OS, which bounds what a SIGKILL loses (``ehs_bag_recover`` salvages the rest).

Live view: ``recorder_node --live-view name=value ... --ros-args ...`` (``ehs_launch
--foxglove`` with a recorder) also serves the Foxglove live view from this process: a
:class:`~ehs_bringup.live_view_hosted_node.LiveViewHost` gets each batch after it is sorted
(:meth:`RecorderNode.write_batch`), so the view needs no reader of its own; it runs on its
own thread at normal scheduling and low priority, never blocks the recording, and is closed
after the bag.

Stopping: SIGINT and SIGTERM (own handlers: rclpy's would shut the context down before the
last messages are taken) end the recording: the recorder takes what is still arriving (until
``drain_quiet`` s pass without a message, at most ``drain_timeout`` s), closes the bag,
writes ``metadata.yaml``, logs its figures (messages, messages/s, CPU per message) and exits 0.
"""

from __future__ import annotations

import math
import struct
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rosbags.interfaces import Qos
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Float64, UInt8MultiArray
from trajectory_msgs.msg import JointTrajectory

from ehs_runtime import contract
from ehs_runtime.contract import TOPIC_TYPES
from ehs_runtime.diagnostics import Diagnostics, Report, StatusRule
from ehs_runtime.errors import ConfigError, ParameterError
from ehs_runtime.lifecycle import run_nodes
from ehs_runtime.node_help import HelpRow, help_rows
from ehs_runtime.params import FieldError, Params, param
from ehs_runtime.record_feed import decode_batch
from ehs_runtime.ros_params import (
    declare_string_array,
    declare_value,
    from_parameters,
    unused_overrides,
)
from ehs_runtime.spinner import Spinner
from ehs_runtime.throttled_log import ThrottledLog
from ehs_runtime.timebase import NS_PER_S
from ehs_runtime.wire import MalformedMessageError
from ehs_workbench.bag.errors import BagError
from ehs_workbench.bag.format import (
    bag_name,
    plant_parameters,
    qos_profile,
    run_custom_data,
)
from ehs_workbench.bag.writer import COMPRESSIONS, BagWriter

__all__ = ['DEFAULT_TOPICS', 'RecorderNode', 'RecorderSettings', 'main', 'offered_qos']

#: What the recorder records by default: every topic of docs/spec.md §6.
DEFAULT_TOPICS = tuple(TOPIC_TYPES)
_TOPICS_HELP = 'topics to record (relative names resolve in the node namespace)'
_FEED_HELP = (
    "of those, the ones to take from the composed process's record_feed instead of their "
    'own topic (ehs_launch sets them; empty: every topic from its own)'
)

_MSG_CLASSES = {
    'sensor_msgs/msg/JointState': JointState,
    'sensor_msgs/msg/FluidPressure': FluidPressure,
    'trajectory_msgs/msg/JointTrajectory': JointTrajectory,
    'std_msgs/msg/Float64': Float64,
    'rosgraph_msgs/msg/Clock': Clock,
    'diagnostic_msgs/msg/DiagnosticArray': DiagnosticArray,
}
#: Topics whose messages carry no sample time (their log time is the newest one seen).
_UNSTAMPED = (contract.TOPIC_SETPOINT, contract.TOPIC_DIAGNOSTICS)
_LOG_TIMES = ('stamp', 'receive')

_STAMP_LE = struct.Struct('<iI').unpack_from
_STAMP_BE = struct.Struct('>iI').unpack_from


def _plain_name(name: str, value: str) -> None:
    if '/' in value or value in ('.', '..'):
        raise FieldError(name, 'must be a plain folder name', value)


@dataclass(frozen=True)
class RecorderSettings(Params):
    """Parameters of the recorder node (``topics`` is declared separately)."""

    what: ClassVar[str] = 'recorder'

    bag_dir: str = param('bags', 'folder that receives one bag folder per run')
    bag_name: str = param(
        '', "bag folder name; '' = <scenario>_<controller>_<time>", rule=_plain_name
    )
    scenario: str = param('', 'scenario name (bag name and custom_data)')
    controller: str = param('', 'controller name (bag name and custom_data)')
    scenario_file: str = param('', 'scenario YAML, stored in the bag as text')
    params_file: str = param('', "the nodes' --params-file, stored as text")
    compression: str = param('zstd', 'MCAP chunk compression', choices=tuple(COMPRESSIONS))
    chunk_size: int = param(1 << 20, 'uncompressed MCAP chunk size', unit='B', ge=1024, le=1 << 30)
    flush_period: float = param(
        1.0,
        'wall time between flushes to the OS (bounds a crash loss)',
        unit='s',
        ge=0.01,
        le=3600.0,
    )
    batch_period: float = param(
        0.01,
        'after a wake-up with messages, wait this long before taking more (messages queue in '
        'the reader, keep-all; fewer, larger batches cost less CPU per message); 0 = take at '
        'once',
        unit='s',
        ge=0.0,
        le=0.5,
    )
    log_time: str = param(
        'stamp',
        "bag log time: 'stamp' (header stamp, lockstep) or 'receive' (system time at reception)",
        choices=_LOG_TIMES,
    )
    drain_quiet: float = param(
        0.3, 'on stop: close once no message arrived for this long', unit='s', ge=0.0, le=60.0
    )
    drain_timeout: float = param(
        2.0, 'on stop: close after this long at most', unit='s', ge=0.0, le=60.0
    )

    def validate(self) -> None:
        if not self.bag_dir:
            raise FieldError('bag_dir', 'must not be empty', self.bag_dir)


def _ns(duration: Any) -> int | None:
    """Nanoseconds of an rclpy Duration; None for infinite (rosbag2 writes RMW's ∞)."""
    ns = int(duration.nanoseconds)
    return None if ns >= 2**63 - 1 else ns


def offered_qos(profile: Any) -> Qos:
    """An rclpy ``QoSProfile`` (as the graph reports a publisher's) as rosbag2 records it."""
    return qos_profile(
        history=profile.history.name.lower(),
        depth=profile.depth,
        reliability=profile.reliability.name.lower(),
        durability=profile.durability.name.lower(),
        deadline_ns=_ns(profile.deadline),
        lifespan_ns=_ns(profile.lifespan),
        liveliness=profile.liveliness.name.lower(),
        liveliness_lease_duration_ns=_ns(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions,
    )


def _read_text(path: str) -> str:
    if not path:
        return ''
    try:
        return Path(path).read_text(encoding='utf-8')
    except OSError as exc:
        raise ParameterError(f'cannot read {path}: {exc}') from None


def _free_path(folder: Path, name: str) -> Path:
    path = folder / name
    n = 1
    while path.exists():
        n += 1
        path = folder / f'{name}-{n}'
    return path


class RecorderNode(Node):
    """Records the node graph's topics into one rosbag2 MCAP bag."""

    @staticmethod
    def parameter_help() -> list[HelpRow]:
        """What ``__init__`` declares, for ``--help`` (no node, no bag is created)."""
        topics = HelpRow(
            'topics', 'string_array', list(DEFAULT_TOPICS), '', '', _TOPICS_HELP, True
        )
        fed = HelpRow('feed_topics', 'string_array', None, '', '', _FEED_HELP, True)  # unset
        return [*help_rows(RecorderSettings), topics, fed]

    def __init__(self, live_view: Sequence[str] | None = None) -> None:
        """``live_view``: host the live view in this process, with these ``name:=value``
        parameters (:mod:`ehs_bringup.live_view_hosted_node`); ``None``: no live view."""
        super().__init__('recorder')
        self.settings = s = from_parameters(self, RecorderSettings)
        topics = declare_value(
            self,
            'topics',
            list(DEFAULT_TOPICS),
            description=_TOPICS_HELP,
        )
        unknown = [t for t in topics if t not in TOPIC_TYPES]
        if unknown:
            raise ParameterError(
                f"parameter 'topics': unknown topic(s) {', '.join(unknown)} (the recorder "
                f'knows {", ".join(TOPIC_TYPES)})'
            )
        fed_topics = declare_string_array(self, 'feed_topics', _FEED_HELP)
        not_recorded = [t for t in fed_topics if t not in topics]
        if not_recorded:
            raise ParameterError(
                f"parameter 'feed_topics': {', '.join(not_recorded)} not among the recorded "
                "'topics'"
            )
        if fed_topics and s.log_time == 'receive':
            raise ParameterError(
                "parameter 'feed_topics': needs log_time 'stamp' (a fed message is received "
                'with its batch, up to 10 ms after it was published)'
            )
        for name in unused_overrides(self):
            self.get_logger().warning(f'parameter {name!r} is not a parameter of the recorder')
        self.exit_code: int | None = None
        self.write_error: OSError | None = None  # a failed write stopped the recording

        scenario_file = s.scenario_file
        if not scenario_file and s.scenario:
            try:
                from ehs_workbench.scenario import scenario_path

                scenario_file = str(scenario_path(s.scenario))
            except ConfigError:
                scenario_file = ''
        params_yaml = _read_text(s.params_file)
        self._period_ns, self._samples = _timing(plant_parameters(params_yaml))
        custom = run_custom_data(
            scenario=s.scenario,
            controller=s.controller,
            source='node_graph',
            scenario_file=scenario_file,
            scenario_yaml=_read_text(scenario_file),
            params_file=s.params_file,
            params_yaml=params_yaml,
            log_time=s.log_time,
            created=time.strftime('%Y-%m-%dT%H:%M:%S%z'),
        )
        name = s.bag_name or bag_name(s.scenario or 'run', s.controller or 'graph')
        self.bag = BagWriter(
            _free_path(Path(s.bag_dir).expanduser().resolve(), name),
            compression=s.compression,
            chunk_size=s.chunk_size,
            custom_data=custom,
        )

        # Hot-path state: the callbacks append (log time, channel id, CDR bytes) to _batch.
        self._batch: list[tuple[int, int, bytes]] = []
        self._unstamped: list[tuple[int, bytes]] = []
        self._newest = 0
        self._names: list[str] = []
        self._types: list[str] = []
        self._channels: list[int] = []
        self._spans: list[list[int]] = []  # per topic: first stamp, last stamp, count
        self._subs = []
        #: Callbacks of the topics taken from record_feed, by fully qualified name.
        self._fed: dict[str, Callable[[bytes], None]] = {}
        #: record_feed messages that were not a valid batch (each logged, throttled).
        self.malformed_feed = 0
        self._feed_log = ThrottledLog(self.get_logger(), 5.0)
        receive = s.log_time == 'receive'
        for topic in topics:
            index = len(self._names)
            resolved = self.resolve_topic_name(topic)
            msgtype = TOPIC_TYPES[topic]
            self._names.append(resolved)
            self._types.append(msgtype)
            self._channels.append(0)
            self._spans.append([-1, -1, 0])
            if receive:
                callback = self._receive_callback(index)
            elif topic in _UNSTAMPED:
                callback = self._unstamped_callback(index)
            else:
                callback = self._stamp_callback(index)
            if topic in fed_topics:
                self._fed[resolved] = callback
                continue
            self._subs.append(
                self.create_subscription(
                    _MSG_CLASSES[msgtype], topic, callback, contract.RECORDER_QOS, raw=True
                )
            )
        if self._fed:
            self._subs.append(
                self.create_subscription(
                    UInt8MultiArray,
                    contract.TOPIC_RECORD_FEED,
                    self._on_feed,
                    contract.RECORDER_QOS,
                    raw=True,
                )
            )

        # Figures (reported on /diagnostics and at the end).
        self.messages = 0
        #: Samples received twice, identical, in a row (recorded once).
        self.resent_duplicates = 0
        self.flushes = 0
        self._first_wall: float | None = None
        self._first_cpu = 0.0
        self._last_wall = 0.0
        self._last_cpu = 0.0
        self._max_batch = 0
        self._next_flush = 0.0
        self._dirty = False
        self._cpu_window = (time.monotonic(), time.process_time())
        self._status = StatusRule()
        self.diagnostics = Diagnostics(self, self._report, task='recorder', hardware_id='')
        #: The live view served from what this recorder takes (``--live-view``), or None.
        self.live: Any = None
        if live_view is not None:
            from ehs_bringup.live_view_hosted_node import LiveViewHost

            self.live = LiveViewHost(self, live_view)
        try:  # last: nothing can fail after the bag exists (main() closes it)
            self.bag.open()
        except OSError as exc:
            if self.live is not None:
                self.live.close()
            raise ParameterError(f"parameter 'bag_dir': cannot create the bag: {exc}") from None
        self.get_logger().info(
            f'recording {len(topics)} topics to {self.bag.path} (log time: {s.log_time}, '
            f'{s.compression} chunks, flush every {s.flush_period:g} s)'
        )

    # -- callbacks (hot path) -------------------------------------------------------------

    def _on_feed(self, data: bytes) -> None:
        """A record_feed batch: each message of a fed topic to that topic's callback."""
        try:
            entries = decode_batch(data)
        except MalformedMessageError as exc:
            self.malformed_feed += 1
            self._feed_log.warning(f'ignored a record_feed message: {exc}')
            return
        fed = self._fed
        for topic, buf in entries:
            callback = fed.get(topic)
            if callback is not None:
                callback(buf)

    def _channel(self, index: int) -> int:
        """Create the channel of topic ``index`` at its first message (QoS from the graph)."""
        name = self._names[index]
        offers = []
        hash_ = None
        try:
            for info in self.get_publishers_info_by_topic(name):
                offers.append(offered_qos(info.qos_profile))
                hash_ = hash_ or getattr(info, 'topic_type_hash', None) or None
        except Exception as exc:  # noqa: BLE001 - the graph query must not stop recording
            self.get_logger().warning(f'no publisher QoS for {name}: {exc}')
        hash_text = str(hash_) if hash_ and str(hash_).startswith('RIHS01_') else None
        channel = self.bag.add_topic(name, self._types[index], offers, type_hash=hash_text)
        self._channels[index] = channel
        if self.live is not None:
            self.live.bind(channel, name)
        return channel

    def _stamp_callback(self, index: int) -> Callable[[bytes], None]:
        append = self._batch.append
        channels = self._channels
        span = self._spans[index]

        last: list[bytes] = [b'']

        def record(data: bytes) -> None:
            channel = channels[index] or self._channel(index)
            sec, nsec = _STAMP_LE(data, 4) if data[1] == 1 else _STAMP_BE(data, 4)
            t_ns = sec * NS_PER_S + nsec
            if t_ns == span[1] and data == last[0]:
                # the same sample once more (the lockstep plant re-sends an unanswered one):
                # recorded once
                self.resent_duplicates += 1
                return
            last[0] = data
            append((t_ns, channel, data))
            span[2] += 1
            if t_ns > span[1]:
                span[1] = t_ns
                if span[0] < 0:
                    span[0] = t_ns

        return record

    def missing_samples(self) -> dict[str, int]:
        """Samples missing per stamped topic: against the run length when the params file
        gives it (``duration / period`` samples per topic), else gaps between the first and
        the last stamp on the period grid. Empty when the period is unknown."""
        if not self._period_ns or self.settings.log_time != 'stamp':
            return {}
        out = {}
        for name, msgtype, (first, last, count) in zip(
            self._names, self._types, self._spans, strict=True
        ):
            if msgtype in _UNSTAMPED_TYPES:
                continue
            if self._samples:
                expected = self._samples
            elif count:
                expected = (last - first) // self._period_ns + 1
            else:
                continue
            if expected != count:
                out[name] = expected - count
        return out

    def _unstamped_callback(self, index: int) -> Callable[[bytes], None]:
        append = self._unstamped.append
        channels = self._channels

        def record(data: bytes) -> None:
            append((channels[index] or self._channel(index), data))

        return record

    def _receive_callback(self, index: int) -> Callable[[bytes], None]:
        append = self._batch.append
        channels = self._channels
        now = time.time_ns

        def record(data: bytes) -> None:
            append((now(), channels[index] or self._channel(index), data))

        return record

    # -- writing ------------------------------------------------------------------------

    def write_batch(self) -> int:
        """Write the messages taken in the last wake-up, sorted by log time."""
        batch = self._batch
        unstamped = self._unstamped
        if not batch and not unstamped:
            return 0
        if self._first_wall is None and batch:  # the clock starts with the loop's traffic
            self._first_wall = time.monotonic()
            self._first_cpu = time.process_time()
        if batch:
            batch.sort(key=_log_time)
            if batch[-1][0] > self._newest:
                self._newest = batch[-1][0]
        if self.live is not None:
            self.live.offer(batch, unstamped)
        if unstamped:
            newest = self._newest
            batch.extend((newest, channel, data) for channel, data in unstamped)
            unstamped.clear()
        n = self.bag.write_many(batch)
        self._max_batch = max(self._max_batch, n)
        batch.clear()
        self.messages += n
        self._dirty = True
        self._last_wall = time.monotonic()
        self._last_cpu = time.process_time()
        return n

    def maybe_flush(self, now: float) -> None:
        if self._dirty and now >= self._next_flush:
            self.bag.flush()
            self.flushes += 1
            self._dirty = False
            self._next_flush = now + self.settings.flush_period

    def spin_loop(self, spinner: Spinner, stopped: Callable[[], bool]) -> None:
        """Record until ``stopped()`` (a signal), then drain and return (a run_nodes hook)."""
        pause = self.settings.batch_period
        try:
            while not stopped() and self.exit_code is None:
                spinner.spin_once()
                if self.write_batch() and pause > 0.0:
                    time.sleep(pause)
                self.maybe_flush(time.monotonic())
            self.drain(spinner)
        except OSError as exc:  # disk full, file size limit, the folder gone: stop recording
            self._write_failed(exc)

    def _write_failed(self, exc: OSError) -> None:
        """Stop recording after a failed write: close the file as it is, exit code 1."""
        self.write_error = exc
        self.exit_code = 1
        self.bag.abort()

    def drain(self, spinner: Spinner) -> None:
        """Take what is still arriving: until ``drain_quiet`` s without a message."""
        s = self.settings
        deadline = time.monotonic() + s.drain_timeout
        quiet_since = time.monotonic()
        while True:
            now = time.monotonic()
            if now >= deadline or now - quiet_since >= s.drain_quiet:
                break
            try:
                ran = spinner.spin_once(min(0.05, max(deadline - now, 0.001)))
            except ExternalShutdownException:
                break
            if self.write_batch():
                quiet_since = time.monotonic()
            elif ran:
                quiet_since = time.monotonic()

    def safe_state(self) -> None:
        """Close the bag, then the live view, on every exit (a run_nodes hook); a failure to
        close the bag is a BagError."""
        try:
            self._close_recording()
        finally:
            if self.live is not None:
                self.live.close()

    def _close_recording(self) -> None:
        if self.write_error is None:
            try:
                self.close_bag()
            except OSError as exc:
                self._write_failed(exc)
            except BagError as exc:
                raise BagError(f'could not close the bag: {exc}') from exc
        if self.write_error is not None:
            path = self.bag.path
            raise BagError(
                f'cannot write the bag {path}: {self.write_error.strerror or self.write_error}; '
                f'recording stopped after {self.messages} messages; `ehs_bag_recover {path}` '
                'salvages what was flushed'
            )

    def close_bag(self) -> dict[str, Any] | None:
        """Close the bag (idempotent); log and store the recorder's figures."""
        if self.bag.closed:
            return None
        self.write_batch()
        figures = self.figures()
        for key, value in figures.items():
            self.bag.set_custom_data(f'recorder_{key}', f'{value:.6g}')
        missing = self.missing_samples()
        text = ', '.join(f'{name} {n}' for name, n in missing.items())
        self.bag.set_custom_data('recorder_missing', text or 'none')
        info = self.bag.close()
        if missing:
            self.get_logger().error(
                'stamps missing from the bag on the period grid (lost, or in real time '
                f'also samples the actuator skipped: its overruns): {text}'
            )
        elif self._period_ns and self._samples:
            self.get_logger().info(f'all {self._samples} samples of every loop topic recorded')
        self.get_logger().info(
            f'closed {self.bag.path}: {info["message_count"]} messages on '
            f'{len(info["topics_with_message_count"])} topics, '
            f'{figures["bytes"] / 1e6:.2f} MB; {figures["messages_per_s"]:.0f} msg/s over '
            f'{figures["wall_s"]:.2f} s, CPU {figures["cpu_s"]:.2f} s '
            f'({figures["cpu_us_per_message"]:.1f} us/message, '
            f'{100.0 * figures["cpu_fraction"]:.0f} % of a core)'
        )
        return info

    def figures(self) -> dict[str, float]:
        """Messages, wall and CPU time between the first and the last message, rates."""
        wall = self._last_wall - self._first_wall if self._first_wall is not None else 0.0
        cpu = self._last_cpu - self._first_cpu if self._first_wall is not None else 0.0
        n = self.messages
        return {
            'messages': float(n),
            'wall_s': wall,
            'cpu_s': cpu,
            'messages_per_s': n / wall if wall > 0 else 0.0,
            'cpu_us_per_message': 1e6 * cpu / n if n else 0.0,
            'cpu_fraction': cpu / wall if wall > 0 else 0.0,
            'bytes': float(self.bag.bytes_written),
            'max_batch': float(self._max_batch),
            'resent_duplicates': float(self.resent_duplicates),
        }

    def _report(self) -> Report:
        now, cpu = time.monotonic(), time.process_time()
        wall0, cpu0 = self._cpu_window
        self._cpu_window = (now, cpu)
        values = {
            'bag': str(self.bag.path),
            'messages': self.messages,
            'messages_per_s': self.diagnostics.rate(self.messages),
            'cpu_percent': 100.0 * (cpu - cpu0) / max(now - wall0, 1e-9),
            'bytes': self.bag.bytes_written,
            'flushes': self.flushes,
            'topics_seen': sum(1 for c in self._channels if c),
            'max_batch': self._max_batch,
            # what a launcher waits for before stopping the publishers (nothing lost)
            'newest_command_ns': next(
                (
                    span[1]
                    for n, span in zip(self._names, self._spans, strict=True)
                    if n.endswith('/' + contract.TOPIC_VALVE_COMMAND)
                ),
                -1,
            ),
        }
        warnings = []
        silent = [n for n, c in zip(self._names, self._channels, strict=True) if not c]
        if self.messages and any(n.endswith('/encoder') for n in silent):
            warnings.append('no encoder messages')
        if not self._samples:  # unbounded run: gaps between first and last stamp
            missing = self.missing_samples()
            values['missing_samples'] = sum(missing.values())
            if missing:
                warnings.append(f'samples missing on {len(missing)} topics')
        return self._status.report(
            values, 'recording' if self.messages else 'waiting for messages', warnings=warnings
        )


def _log_time(item: tuple[int, int, bytes]) -> int:
    return item[0]


_UNSTAMPED_TYPES = ('std_msgs/msg/Float64', 'diagnostic_msgs/msg/DiagnosticArray')


def _timing(plant: dict[str, Any]) -> tuple[int, int]:
    """``(period [ns], samples)`` of the run from the plant's parameters (0 if unknown)."""
    try:
        period = float(plant.get('period', 0.0))
        duration = float(plant.get('duration', 0.0))
    except (TypeError, ValueError):
        return 0, 0
    if not (period > 0.0 and math.isfinite(period)):
        return 0, 0
    period_ns = round(period * NS_PER_S)
    samples = round(duration / period) if duration > 0.0 and math.isfinite(duration) else 0
    return period_ns, samples


def _hosting(assignments: list[str]) -> Callable[[], RecorderNode]:
    """The recorder's factory with the live view in its process (these parameters)."""

    def recorder() -> RecorderNode:
        return RecorderNode(live_view=assignments)

    recorder.parameter_help = RecorderNode.parameter_help  # type: ignore[attr-defined]
    return recorder


def main(args: Sequence[str] | None = None) -> int:
    """Entry point ``recorder_node``: record until SIGINT/SIGTERM, then close the bag.

    The recorder takes the signals itself (``own_signals``): a stop only ends its loop, and
    the context stays alive to drain what is still arriving before the bag is closed.
    ``recorder_node --live-view NAME:=VALUE ... --ros-args ...`` also serves the live view
    from this process (:mod:`ehs_bringup.live_view_hosted_node`; ``ehs_launch --foxglove``).
    """
    from ehs_bringup.live_view import hosted_parameters

    live = hosted_parameters(sys.argv[1:] if args is None else list(args)[1:])
    return run_nodes(
        [('recorder', RecorderNode if live is None else _hosting(live))],
        args,
        label='recorder',
        own_signals=True,
        start_errors=(BagError,),
    )


if __name__ == '__main__':
    sys.exit(main())
