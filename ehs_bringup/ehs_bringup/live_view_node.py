# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The live view node: the run served to the Foxglove app over its WebSocket protocol.

Node ``live_view`` in ``/ehs``, started by ``ehs_launch --foxglove [PORT]``
(docs/visualisation.md). It runs a ``foxglove-sdk`` WebSocket server (``ws://127.0.0.1:8765``
by default; parameter ``host`` to bind elsewhere) that advertises one channel per topic of
the contract (:func:`ehs_bringup.live_view.channel_specs`: every ``/ehs`` topic, ``/clock`` and
``/diagnostics``; ``cdr`` messages with ``ros2msg`` schemas, as in the bags).

- **Lazy, best-effort readers.** A DDS reader exists only while a client subscribes to its
  channel, so an idle live view costs the loop nothing. It is best-effort (it never holds a
  publisher back: no acknowledgements) and raw (the CDR bytes are forwarded as received,
  never deserialized).
- **Woken by a timer, never by a message.** A forwarding thread wakes ``max_rate`` times
  per second (a sleep on the steady clock) and takes, per subscribed topic, what its reader
  holds: the loop topics are KEEP_LAST 1, so that is the newest sample, and every sample DDS
  overwrote in between cost no Python work; ``/diagnostics`` and ``setpoint`` keep
  ``depth`` and all of theirs are forwarded. The readers are in no wait set
  (:class:`_LatestReader`): a wake-up per message was what made a subscribed client cost the
  lockstep loop 20 %. ``max_rate`` 0 forwards every message, taken every ``batch_period``
  from KEEP_LAST ``depth`` readers. ``nice`` lowers the priority of all the process's
  threads (DDS's and the SDK's too), so that the view takes only the CPU the loop leaves.
- **Log time** = the recorder's (docs/recording.md): the header stamp (``/clock``: its
  clock), and for ``/diagnostics`` and ``setpoint`` the newest sample time seen; with the
  ``time`` capability the server tells clients that sample time, so a live run and its bag
  show the same time axis.
- **Control** (``control: sim|hardware``, off by default; refused at start with a hardware
  actuator unless ``hardware`` is given, :func:`ehs_bringup.live_view.check_control`):
  client-publish on ``/ehs/setpoint`` (std_msgs/Float64, ``cdr`` or ``json``), checked against
  ``[setpoint_min, setpoint_max]`` and refused with a logged reason beyond them; and the
  parameter capability: parameters ``/ehs/<node>.<name>`` of the loop nodes' run-time
  parameters, read and set with the ROS parameter services (``get_parameters`` /
  ``set_parameters``), so a change goes through the node's own validated on-set callback
  (:class:`ehs_runtime.ros_params.RuntimeParameters`). A refusal's reason goes back to
  the clients as a Foxglove status message (level error) and into the log.

**Fed by a host** (``fed_by``, :mod:`ehs_bringup.live_view_hosted_node`: the recorder's process,
the default of ``ehs_launch --foxglove`` with a recorder): no reader at all; the host hands
each batch it has taken to :meth:`LiveViewNode.offer`, which sends the newest message of each
subscribed topic at most ``max_rate`` times per second (every ``/diagnostics`` and
``setpoint`` message), on the host's thread; the rest of the node runs on a thread of its own
at normal scheduling and niceness ``nice`` (:func:`lower_thread_priority`).

Threads: the SDK calls the listener on its own threads. Subscribe and unsubscribe go to the
forwarding thread (a queue), which alone creates, takes and destroys the readers; the rest
that touches ROS is posted to the node's spin loop (a job queue and :meth:`Spinner.wake`),
which serves the parameter services, the diagnostics and the control jobs; the parameter
requests wait on the SDK's thread for the services' answers (at most ``service_timeout``).
"""

from __future__ import annotations

import importlib
import math
import os
import queue
import struct
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import foxglove
from foxglove.websocket import Capability, ChannelView, Client, ClientChannel, ServerListener
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from rclpy.type_support import check_is_valid_msg_type
from std_msgs.msg import Float64

from ehs_bringup.live_view import (
    MAX_RATE,
    channel_specs,
    check_control,
    check_setpoint,
    decode_setpoint,
)
from ehs_runtime import contract, wire
from ehs_runtime.config import config_path, load_yaml, section
from ehs_runtime.diagnostics import Diagnostics, Report, StatusRule
from ehs_runtime.errors import ParameterError
from ehs_runtime.lifecycle import run_nodes
from ehs_runtime.node_help import HelpRow, help_row, help_rows
from ehs_runtime.params import FieldError, Params, Spec, param
from ehs_runtime.ros_params import declare_value, from_parameters, unused_overrides
from ehs_runtime.timebase import NS_PER_S
from ehs_workbench.bag.format import MESSAGE_ENCODING, SCHEMA_ENCODING
from ehs_workbench.node_params import LOOP_NODES

__all__ = ['LiveViewNode', 'LiveViewSettings', 'lower_priority', 'lower_thread_priority', 'main']


_STAMP_LE = struct.Struct('<4xiI').unpack_from  # encapsulation, stamp.sec, stamp.nanosec
_STAMP_BE = struct.Struct('>4xiI').unpack_from
_UNSTAMPED = (contract.resolve(contract.TOPIC_SETPOINT), contract.TOPIC_DIAGNOSTICS)
_SETPOINT = contract.resolve(contract.TOPIC_SETPOINT)
#: rclpy's own writable parameters, which no ehs_ppc node reads (no node uses sim time).
_NOT_OFFERED = ('use_sim_time',)
_TIME_PERIOD_NS = 50_000_000  # the server tells the clients the sample time at 20 Hz
_PARAMETER_NODES = Spec(
    'nodes (in this namespace) whose run-time parameters clients may get and set (control on)'
)


def _defaults() -> dict[str, Any]:
    """The node's defaults: section ``live_view`` of ``config/live_view.yaml``."""
    path = config_path('ehs_bringup', 'live_view.yaml')
    return section(load_yaml(path), 'live_view', path)


def lower_priority(nice: int) -> int:
    """Raise the niceness of every thread of this process to at least ``nice``; the result.

    On Linux a thread's niceness is its own and a new thread inherits its creator's, so every
    thread that exists now (rclpy's, DDS's) is set and the ones started later by this thread
    (the WebSocket server's) inherit it. Raising it needs no privilege; it is never lowered.
    """
    for task in os.listdir('/proc/self/task'):
        tid = int(task)
        try:
            if os.getpriority(os.PRIO_PROCESS, tid) < nice:
                os.setpriority(os.PRIO_PROCESS, tid, nice)
        except (ProcessLookupError, PermissionError):  # a thread that has just ended
            continue
    return os.getpriority(os.PRIO_PROCESS, 0)


def lower_thread_priority(nice: int) -> int:
    """Give the calling thread alone the normal scheduling class and a niceness of at least
    ``nice``; its niceness.

    For the view hosted in another node's process (:mod:`ehs_bringup.live_view_hosted_node`): the
    host's threads keep their priority (a real-time recorder's SCHED_FIFO), this thread
    leaves a real-time class if it inherited one, and the threads it starts afterwards (the
    WebSocket server's) inherit its class and niceness. Neither needs a privilege.
    """
    if os.sched_getscheduler(0) != os.SCHED_OTHER:  # 0: the calling thread
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    tid = threading.get_native_id()
    if os.getpriority(os.PRIO_PROCESS, tid) < nice:
        os.setpriority(os.PRIO_PROCESS, tid, nice)
    return os.getpriority(os.PRIO_PROCESS, tid)


@dataclass(frozen=True)
class LiveViewSettings(Params):
    """Parameters of the live view node (defaults: ``ehs_bringup/config/live_view.yaml``)."""

    what: ClassVar[str] = 'live view'

    host: str = param('127.0.0.1', 'address the WebSocket server binds to')
    port: int = param(8765, 'WebSocket port; 0 = any free port (logged)', ge=0, le=65535)
    max_rate: float = param(
        100.0,
        'the view wakes this many times per second and forwards the newest message of each '
        'subscribed topic (KEEP_LAST 1: what DDS overwrote in between costs nothing); '
        '0 = every message',
        unit='Hz',
        ge=0.0,
        le=MAX_RATE,
    )
    depth: int = param(
        100,
        'KEEP_LAST depth of the /diagnostics and setpoint readers (all their messages are '
        'forwarded), and of every reader with max_rate 0',
        ge=1,
        le=100000,
    )
    batch_period: float = param(
        0.02,
        'with max_rate 0, the view wakes this often and forwards every message queued '
        '(up to depth per topic)',
        unit='s',
        gt=0.0,
        le=0.5,
    )
    nice: int = param(
        19,
        "niceness of the view's threads (in its own process all of them, DDS's too; served "
        "from the recorder its own and the WebSocket server's): 19 = the lowest CPU "
        'priority, the view takes only what the loop leaves; 0 = unchanged',
        ge=0,
        le=19,
    )
    control: str = param(
        'none',
        'setpoints and parameter changes from clients: none, sim (refused with a hardware '
        'actuator) or hardware (allowed with one)',
        choices=('none', 'sim', 'hardware'),
    )
    actuator: str = param('sim', 'what the plant is: sim or hardware', choices=('sim', 'hardware'))
    setpoint_min: float = param(-math.pi, 'soft position limit, low end of a setpoint', unit='rad')
    setpoint_max: float = param(math.pi, 'soft position limit, high end of a setpoint', unit='rad')
    service_timeout: float = param(
        2.0, "wait this long for a loop node's parameter service", unit='s', gt=0.0, le=60.0
    )

    def validate(self) -> None:
        if not self.setpoint_min < self.setpoint_max:
            raise FieldError('setpoint_max', 'must be above setpoint_min', self.setpoint_max)
        try:
            check_control('' if self.control == 'none' else self.control, self.actuator)
        except ParameterError:
            raise FieldError(
                'control',
                "must be 'hardware' (ehs_launch --foxglove-control hardware) to allow control "
                'from Foxglove with a hardware actuator',
                self.control,
            ) from None


def _message_class(msgtype: str) -> Any:
    """The rclpy message class of ``pkg/msg/Type``."""
    package, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


def _to_foxglove(name: str, value: Any) -> foxglove.Parameter:
    """A ROS parameter value as a Foxglove parameter (doubles keep their type)."""
    if isinstance(value, float):
        return foxglove.Parameter(name, value=value, type=foxglove.ParameterType.Float64)
    if isinstance(value, (list, tuple)) and value and all(isinstance(v, float) for v in value):
        return foxglove.Parameter(
            name, value=list(value), type=foxglove.ParameterType.Float64Array
        )
    if isinstance(value, tuple):
        value = list(value)
    return foxglove.Parameter(name, value=value)


def _to_ros(name: str, value: Any, like: Any) -> Parameter:
    """A client's value as the ROS parameter ``name``, in the type of ``like`` (its value)."""
    if isinstance(like, float) and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    return Parameter(name, value=value)


def _send(sink: tuple[Any, Callable[[bytes], None], bool], data: bytes) -> int:
    """Send ``data`` through ``sink`` if a client subscribes its channel; 1 if sent."""
    if sink[0].has_sinks():
        sink[1](data)
        return 1
    return 0


class _LatestReader:
    """A raw, best-effort DDS reader of one topic that no wait set holds.

    :meth:`Node.create_subscription` would put it in the node's wait set (the spin loop
    serves every subscription of the node), so each message would wake the spin thread.
    This reader is only ever *taken*, by the forwarding thread at its ticks: at most ``depth``
    messages wait in DDS (KEEP_LAST), newer ones overwrite the oldest there. Created, taken
    and destroyed on the forwarding thread only.
    """

    def __init__(
        self, node: Node, msg_type: Any, topic: str, qos: QoSProfile, forward: Callable
    ) -> None:
        check_is_valid_msg_type(msg_type)  # imports the type support
        with node.handle:
            self._handle = _rclpy.Subscription(
                node.handle, msg_type, topic, qos.get_c_qos_profile()
            )
        self._msg_type = msg_type
        self._forward = forward
        self._max = qos.depth

    def forward_all(self) -> int:
        """Forward what the reader holds, oldest first (at most ``depth``); the count."""
        take = self._handle.take_message
        for n in range(self._max):
            taken = take(self._msg_type, True)
            if taken is None:
                return n
            self._forward(taken[0])
        return self._max

    def destroy(self) -> None:
        self._handle.destroy_when_not_in_use()


class _Listener(ServerListener):
    """The SDK's server listener: runs on the SDK's threads, hands everything to the node."""

    def __init__(self, node: LiveViewNode) -> None:
        self._node = node
        self._client_channels: dict[tuple[int, int], tuple[str, str]] = {}

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self._node.client_subscribed(channel.topic, +1)

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        self._node.client_subscribed(channel.topic, -1)

    def on_client_advertise(self, client: Client, channel: ClientChannel) -> None:
        self._client_channels[(client.id, channel.id)] = (channel.topic, channel.encoding)

    def on_client_unadvertise(self, client: Client, client_channel_id: int) -> None:
        self._client_channels.pop((client.id, client_channel_id), None)

    def on_message_data(self, client: Client, client_channel_id: int, data: bytes) -> None:
        topic, encoding = self._client_channels.get((client.id, client_channel_id), ('', ''))
        self._node.client_message(topic, encoding, bytes(data))

    def on_get_parameters(
        self, client: Client, param_names: list[str], request_id: str | None = None
    ) -> list[foxglove.Parameter]:
        return self._node.client_get_parameters(param_names)

    def on_set_parameters(
        self,
        client: Client,
        parameters: list[foxglove.Parameter],
        request_id: str | None = None,
    ) -> list[foxglove.Parameter]:
        return self._node.client_set_parameters(parameters)


class LiveViewNode(Node):
    """Serves the run to Foxglove clients; optionally takes setpoints and parameter changes."""

    @staticmethod
    def parameter_help() -> list[HelpRow]:
        """What ``__init__`` declares, for ``--help`` (no node is created)."""
        return [
            *help_rows(LiveViewSettings, defaults=_defaults()),
            help_row('parameter_nodes', list, list(LOOP_NODES), _PARAMETER_NODES),
        ]

    def __init__(self, *, fed_by: str = '', **node_options: Any) -> None:
        """``fed_by``: '' for a view with its own readers; else the name of the node whose
        process hosts it and feeds it (:meth:`bind`, :meth:`offer`; construct it on the
        thread that will spin it, :class:`ehs_bringup.live_view_hosted_node.LiveViewHost`)."""
        super().__init__('live_view', **node_options)
        self.settings = s = from_parameters(self, LiveViewSettings, defaults=_defaults())
        nodes = declare_value(self, 'parameter_nodes', list(LOOP_NODES), _PARAMETER_NODES)
        for name in unused_overrides(self):
            self.get_logger().warning(f'parameter {name!r} is not a parameter of the live view')
        self.fed_by = fed_by
        # before the SDK starts its threads
        self.niceness = lower_thread_priority(s.nice) if fed_by else lower_priority(s.nice)
        self.control = s.control != 'none'
        self._every = every = s.max_rate == 0.0
        self._qos_latest, self._qos_queue = (
            QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=depth,
                reliability=ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.VOLATILE,
            )
            for depth in (s.depth if every else 1, s.depth)
        )
        self._jobs: queue.SimpleQueue[Callable[[], None]] = queue.SimpleQueue()
        self._spinner: Any = None

        self._counts = [0, 0]  # messages forwarded, ticks that forwarded some
        self.forwarding_error = ''
        self._newest = [0]  # newest sample time seen [ns]
        self.setpoints = 0
        self.rejected_setpoints = 0
        self.parameter_sets = 0
        self.refused_parameter_sets = 0
        self.service_timeouts = 0

        self.fg_context = foxglove.Context()
        self._channels: dict[str, tuple[Any, str]] = {}
        for topic, msgtype, text in channel_specs():
            channel = foxglove.Channel(
                topic,
                schema=foxglove.Schema(name=msgtype, encoding=SCHEMA_ENCODING, data=text.encode()),
                message_encoding=MESSAGE_ENCODING,
                context=self.fg_context,
            )
            self._channels[topic] = (channel, msgtype)
        # Owned by the forwarding thread: subscriber counts, readers; fed by _changes.
        self._subscribers: dict[str, int] = {}
        self._readers: dict[str, _LatestReader] = {}
        self._changes: queue.SimpleQueue[tuple[str, int]] = queue.SimpleQueue()
        self._wanted = threading.Event()  # set: a change is queued, or stop
        self._stopping = False
        # Fed by a host: its keys -> (channel, forward, unstamped); subscribed topics.
        self._sinks: dict[int, tuple[Any, Callable[[bytes], None], bool]] = {}
        self._subscribed = 0
        self._lock = threading.Lock()
        self._next_tick_ns = 0

        self._param_clients: dict[str, AsyncParameterClient] = {}
        self._writable: dict[str, list[str]] = {}  # node -> run-time parameter names
        self._param_values: dict[str, Any] = {}  # '/ehs/node.name' -> last value seen
        capabilities = [Capability.Time]
        encodings = None
        if self.control:
            capabilities += [Capability.ClientPublish, Capability.Parameters]
            encodings = [MESSAGE_ENCODING, 'json']
            self._setpoint_pub = self.create_publisher(
                Float64, contract.TOPIC_SETPOINT, contract.LOOP_QOS
            )
            self._encode_setpoint = wire.Float64Encoder().encode
            namespace = self.get_namespace().rstrip('/')
            for node in nodes:
                self._param_clients[f'{namespace}/{node}'] = AsyncParameterClient(self, node)
        try:
            self.server = foxglove.start_server(
                name='ehs_ppc',
                host=s.host,
                port=s.port,
                capabilities=capabilities,
                server_listener=_Listener(self),
                supported_encodings=encodings,
                context=self.fg_context,
            )
        except Exception as exc:  # noqa: BLE001 - the SDK raises its own error types
            raise ParameterError(
                f'live view: cannot serve on {s.host}:{s.port}: {" ".join(str(exc).split())}'
            ) from None
        self._stopped = False
        self._status = StatusRule()
        self.diagnostics = Diagnostics(self, self._report, task='live view')
        self._next_time_ns = 0
        self._period_ns = round(NS_PER_S * (s.batch_period if every else 1.0 / s.max_rate))
        self._forwarding = threading.Thread(
            target=self._forward_loop, name='live_view_forward', daemon=True
        )
        if not fed_by:
            self._forwarding.start()
        rate = 'every message' if every else f'the newest message {s.max_rate:g} times/s'
        source = f'fed by the {fed_by}' if fed_by else 'own DDS readers'
        self.get_logger().info(
            f'live view on ws://{s.host}:{self.server.port} ({len(self._channels)} channels, '
            f'{rate}, {source}, nice {self.niceness}, control {s.control})'
        )

    # -- jobs on the spin thread ------------------------------------------------------------

    def post(self, job: Callable[[], None]) -> None:
        """Run ``job`` on the node's spin thread (thread-safe)."""
        self._jobs.put(job)
        if self._spinner is not None:
            self._spinner.wake()

    def _run_jobs(self) -> None:
        while True:
            try:
                job = self._jobs.get_nowait()
            except queue.Empty:
                return
            try:
                job()
            except Exception as exc:  # noqa: BLE001 - a client's request must not stop the node
                self.get_logger().error(f'live view job failed: {exc!r}')

    def spin_loop(self, spinner: Any, stopped: Callable[[], bool]) -> None:
        """Spin and run the posted jobs until ``stopped()`` (a run_nodes hook).

        The spin loop's wait set holds the diagnostics timer, the guard conditions and
        (every 50 ms) the services and clients, but no reader: it wakes for those and when
        :meth:`post` wakes it, never per message (the readers are the forwarding thread's).
        """
        self._spinner = spinner
        while not stopped():
            spinner.spin_once()
            self._run_jobs()

    def _await(self, start: Callable[[], list[Future]]) -> list[Any] | None:
        """From an SDK thread: ``start()`` on the spin thread, wait for its futures' results.

        ``None`` if they are not all done within ``service_timeout``.
        """
        box: list[list[Future]] = []
        started = threading.Event()

        def job() -> None:
            try:
                box.append(start())
            finally:
                started.set()

        self.post(job)
        deadline = time.monotonic() + self.settings.service_timeout
        if not started.wait(self.settings.service_timeout) or not box:
            self.service_timeouts += 1
            return None
        futures = box[0]
        while not all(f.done() for f in futures):
            if time.monotonic() >= deadline:
                self.service_timeouts += 1
                return None
            time.sleep(0.002)
        return [f.result() for f in futures]

    # -- channels (the forwarding thread) ----------------------------------------------------

    def client_subscribed(self, topic: str, change: int) -> None:
        """A client (un)subscribed ``topic`` (thread-safe): counted when fed by a host, else
        queued for the forwarding thread."""
        if self.fed_by:
            with self._lock:
                count = max(self._subscribers.get(topic, 0) + change, 0)
                self._subscribers[topic] = count
                self._subscribed = sum(1 for c in self._subscribers.values() if c)
            return
        self._changes.put((topic, change))
        self._wanted.set()

    def _apply_changes(self) -> None:
        """Create the reader of each topic a client subscribes, destroy the unwanted ones."""
        while True:
            try:
                topic, change = self._changes.get_nowait()
            except queue.Empty:
                return
            count = max(self._subscribers.get(topic, 0) + change, 0)
            self._subscribers[topic] = count
            reader = self._readers.get(topic)
            if count and reader is None and topic in self._channels:
                channel, msgtype = self._channels[topic]
                qos = self._qos_queue if topic in _UNSTAMPED else self._qos_latest
                forward = self._forwarder(topic, channel.base.log)
                msg_class = _message_class(msgtype)
                self._readers[topic] = _LatestReader(self, msg_class, topic, qos, forward)
            elif not count and reader is not None:
                self._readers.pop(topic).destroy()

    def _forwarder(self, topic: str, log: Callable[..., None]) -> Callable[[bytes], None]:
        """The function that sends one message of ``topic`` to the clients, at its log time."""
        newest = self._newest
        if topic in _UNSTAMPED:
            return lambda data: log(data, newest[0])

        def forward(data: bytes) -> None:
            sec, nsec = _STAMP_LE(data) if data[1] == 1 else _STAMP_BE(data)
            t_ns = sec * NS_PER_S + nsec
            if t_ns > newest[0]:
                newest[0] = t_ns
            log(data, t_ns)

        return forward

    def _forward_loop(self) -> None:
        """The forwarding thread: every period, forward what each reader holds.

        A plain sleep on the steady clock: a wake-up costs ~40 µs of CPU here against
        ~250 µs for one of the spin loop's wait set, and no message wakes it. With no reader
        it sleeps until a client subscribes. It owns the readers and destroys them on stop.
        """
        next_ns = time.monotonic_ns()
        try:
            while not self._stopping:
                self._apply_changes()
                if not self._readers:
                    self._wanted.wait()
                    self._wanted.clear()
                    next_ns = time.monotonic_ns()
                    continue
                next_ns += self._period_ns
                delay = next_ns - time.monotonic_ns()
                if delay > 0:
                    time.sleep(delay / NS_PER_S)
                else:  # late (a loaded machine): no burst of ticks to catch up
                    next_ns -= delay
                self._tick()
        except Exception as exc:  # noqa: BLE001 - e.g. the context shut down under a take
            if not self._stopping and self.context.ok():
                self.get_logger().error(f'live view: forwarding stopped: {exc!r}')
                self.forwarding_error = repr(exc)
        finally:
            while self._readers:
                self._readers.popitem()[1].destroy()

    def _tick(self) -> None:
        """Forward what every reader holds; tell the clients the sample time (20 Hz)."""
        forwarded = 0
        for reader in self._readers.values():
            forwarded += reader.forward_all()
        self._ticked(forwarded, time.monotonic_ns())

    def _ticked(self, forwarded: int, now: int) -> None:
        """Count a tick's ``forwarded`` messages; tell the clients the sample time (20 Hz)."""
        if forwarded:
            self._counts[0] += forwarded
            self._counts[1] += 1
        if now >= self._next_time_ns and self._newest[0]:
            self._next_time_ns = now + _TIME_PERIOD_NS
            self.server.broadcast_time(self._newest[0])

    # -- fed by a host (on the host's thread) ----------------------------------------------

    def bind(self, key: int, topic: str) -> None:
        """The host's messages under ``key`` are those of ``topic`` (absolute name); a topic
        this view does not serve is left out."""
        if topic in self._channels:
            channel = self._channels[topic][0].base
            self._sinks[key] = (channel, self._forwarder(topic, channel.log), topic in _UNSTAMPED)

    def offer(
        self, batch: Sequence[tuple[int, int, bytes]], unstamped: Sequence[tuple[int, bytes]] = ()
    ) -> int:
        """Forward what the clients want of the host's messages; the number forwarded.

        ``batch``: ``(log time, key, CDR)`` in log-time order; ``unstamped``: ``(key, CDR)``
        of topics without a sample time (or in ``batch``). With no subscription this is one
        attribute test. Else, at most ``max_rate`` times per second of wall time (at the
        first batch after each tick is due; no burst after a gap), the newest message of
        each subscribed stamped topic is sent; every ``/diagnostics`` and ``setpoint``
        message is sent (every message with ``max_rate`` 0). Never blocks: the SDK queues a
        message per client and drops the oldest of a full queue.
        """
        if not self._subscribed:
            return 0
        now = time.monotonic_ns()
        due = self._every or now >= self._next_tick_ns
        if due:
            self._next_tick_ns = max(self._next_tick_ns + self._period_ns, now)
        sinks = self._sinks
        sent = 0
        newest: dict[int, bytes] = {}
        for _, key, data in batch:
            sink = sinks.get(key)
            if sink is None:
                continue
            if self._every or sink[2]:
                sent += _send(sink, data)
            elif due:
                newest[key] = data
        for key, data in newest.items():
            sent += _send(sinks[key], data)
        for key, data in unstamped:
            sink = sinks.get(key)
            if sink is not None:
                sent += _send(sink, data)
        self._ticked(sent, now)
        return sent

    # -- control: setpoints (SDK thread, then spin thread) ---------------------------------

    def _refuse(self, what: str) -> None:
        self.get_logger().warning(what)
        self.server.publish_status(what, foxglove.StatusLevel.Error)

    def client_message(self, topic: str, encoding: str, data: bytes) -> None:
        """A message a client published: only ``/ehs/setpoint`` is taken."""
        if topic != _SETPOINT:
            self.rejected_setpoints += 1
            self._refuse(
                f'refused a client message on {topic or "an unknown channel"}: clients '
                f'may publish only {_SETPOINT}'
            )
            return
        try:
            value = decode_setpoint(data, encoding)
        except ValueError as exc:
            self.rejected_setpoints += 1
            self._refuse(f'refused a setpoint: {exc}')
            return
        reason = check_setpoint(value, self.settings.setpoint_min, self.settings.setpoint_max)
        if reason:
            self.rejected_setpoints += 1
            self._refuse(f'refused a setpoint: {reason}')
            return
        payload = self._encode_setpoint(value)

        def publish() -> None:
            self._setpoint_pub.publish(payload)
            self.setpoints += 1
            self.get_logger().info(f'setpoint {value:g} rad from a Foxglove client')

        self.post(publish)

    # -- control: parameters (SDK thread) ---------------------------------------------------

    def _split(self, name: str) -> tuple[str, str]:
        node, _, parameter = name.partition('.')
        return (node, parameter) if node in self._param_clients and parameter else ('', '')

    def _discover(self) -> None:
        """The run-time (writable) parameters of each node, once per node that answers."""
        missing = [n for n in self._param_clients if n not in self._writable]
        if not missing:
            return
        listed = self._await(lambda: [self._param_clients[n].list_parameters() for n in missing])
        if listed is None:
            return
        names = {n: list(r.result.names) for n, r in zip(missing, listed, strict=True)}
        described = self._await(
            lambda: [self._param_clients[n].describe_parameters(names[n]) for n in missing]
        )
        if described is None:
            return
        for node, response in zip(missing, described, strict=True):
            self._writable[node] = [
                d.name
                for d in response.descriptors
                if not d.read_only and d.name not in _NOT_OFFERED
            ]

    def client_get_parameters(self, names: Sequence[str]) -> list[foxglove.Parameter]:
        """The values of ``/ehs/<node>.<name>`` (all run-time parameters when ``names`` is
        empty), from the nodes' ``get_parameters`` services."""
        wanted: dict[str, list[str]] = {}
        if names:
            for full in names:
                node, parameter = self._split(full)
                if node:
                    wanted.setdefault(node, []).append(parameter)
        else:
            self._discover()
            wanted = {n: list(p) for n, p in self._writable.items() if p}
        if not wanted:
            return []
        nodes = list(wanted)
        answers = self._await(
            lambda: [self._param_clients[n].get_parameters(wanted[n]) for n in nodes]
        )
        if answers is None:
            self._refuse('parameter request timed out: ' + ', '.join(nodes))
            return []
        out = []
        for node, response in zip(nodes, answers, strict=True):
            for parameter, value in zip(wanted[node], response.values, strict=False):
                full = f'{node}.{parameter}'
                python = parameter_value_to_python(value)
                if python is None:  # not set / not declared
                    continue
                self._param_values[full] = python
                out.append(_to_foxglove(full, python))
        return out

    def client_set_parameters(
        self, parameters: Sequence[foxglove.Parameter]
    ) -> list[foxglove.Parameter]:
        """Set each parameter through its node's ``set_parameters`` service (the node's own
        on-set checks decide); a refusal's reason goes to the clients and the log. Returns
        the values the nodes hold afterwards."""
        names = [p.name for p in parameters]
        targets: list[tuple[str, Parameter, Any]] = []
        for p in parameters:
            node, name = self._split(p.name)
            value = p.get_value()
            if not node:
                self.refused_parameter_sets += 1
                self._refuse(
                    f'set {p.name} refused: not a parameter of {", ".join(self._param_clients)} '
                    '(names are /ehs/<node>.<parameter>)'
                )
                continue
            if p.name not in self._param_values:
                self.client_get_parameters([p.name])
            targets.append((node, _to_ros(name, value, self._param_values.get(p.name)), value))
        if targets:
            answers = self._await(
                lambda: [self._param_clients[n].set_parameters([ros]) for n, ros, _ in targets]
            )
            if answers is None:
                self._refuse('set parameters timed out: ' + ', '.join(names))
            else:
                for (node, ros, value), response in zip(targets, answers, strict=True):
                    result = response.results[0]
                    if result.successful:
                        self.parameter_sets += 1
                        self.get_logger().info(f'{node}.{ros.name} = {value!r} set by a client')
                    else:
                        self.refused_parameter_sets += 1
                        self._refuse(f'set {node}.{ros.name} = {value!r} refused: {result.reason}')
        return self.client_get_parameters(names)

    # -- lifecycle and diagnostics ----------------------------------------------------------

    def safe_state(self) -> None:
        """Stop forwarding and the server (a run_nodes hook): clients are disconnected, the
        readers destroyed (by the forwarding thread, before the node is)."""
        self._stopping = True
        self._wanted.set()
        if self._forwarding.is_alive():
            self._forwarding.join(timeout=2.0)
        if not self._stopped:
            self._stopped = True
            self.server.stop()

    def _report(self) -> Report:
        forwarded, ticks = self._counts
        values = {
            'port': 0 if self._stopped else self.server.port,
            'subscribed_topics': self._subscribed if self.fed_by else len(self._readers),
            'forwarded': forwarded,
            'forwarding_ticks': ticks,
            'nice': self.niceness,
            'control': self.settings.control,
            'setpoints': self.setpoints,
            'rejected_setpoints': self.rejected_setpoints,
            'parameter_sets': self.parameter_sets,
            'refused_parameter_sets': self.refused_parameter_sets,
            'service_timeouts': self.service_timeouts,
        }
        serving = self._subscribed if self.fed_by else self._readers
        state = 'serving' if serving else 'waiting for clients'
        fault = f'forwarding stopped: {self.forwarding_error}' if self.forwarding_error else ''
        anomalies = (
            (self.rejected_setpoints, 'rejected setpoints'),
            (self.refused_parameter_sets, 'refused parameter changes'),
            (self.service_timeouts, 'parameter service timeouts'),
        )
        return self._status.report(values, state, fault=fault, anomalies=anomalies)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point ``live_view_node``."""
    return run_nodes([('live_view', LiveViewNode)], args, label='live_view')


if __name__ == '__main__':
    sys.exit(main())
