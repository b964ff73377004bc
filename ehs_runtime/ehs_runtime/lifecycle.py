# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The one lifecycle of every ehs_ppc process: :func:`run_nodes` (and :func:`run_node`).

One node (the ``main()`` of each node), the composed container or the recorder: ``--version``,
``--help`` (each node's ``parameter_help()`` rows, printed without creating a node:
:mod:`~ehs_runtime.node_help`), init with the command-line arguments, construct the nodes,
refuse to run beside a node of the same name and watch for incompatible-QoS peers
(:mod:`~ehs_runtime.graph_guard`), turn a bad parameter or configuration into a one-line
message on stderr and exit code 2, spin (:mod:`~ehs_runtime.spinner`, or a node's own
``spin_loop``), treat Ctrl-C / SIGTERM / an external shutdown as a normal stop, and always
call every node's ``safe_state()``, then ``destroy_node()`` one after another (a process that
ended its run, or that takes SIGINT/SIGTERM itself, first waits until the readers have
acknowledged every publication, :func:`wait_for_readers`), and ``rclpy.try_shutdown()``.
With ``EHS_PROFILE=<folder>`` in the environment the spin loop runs under cProfile and its
statistics go to ``<folder>/<label>.prof`` (:func:`profiled`; ``bench/bench_lockstep.py``
reads them).
"""

from __future__ import annotations

import cProfile
import gc
import os
import signal
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from ehs_runtime.dds_profile import use_default_profile
from ehs_runtime.errors import ConfigError, ParameterError
from ehs_runtime.intra_process import IntraProcessBus, publications_of
from ehs_runtime.node_help import print_parameter_help
from ehs_runtime.record_feed import RecordFeed
from ehs_runtime.spinner import ExecutorSpinner, Spinner, make_spinner
from ehs_runtime.version import package_version

#: Environment variable: a folder where :func:`run_node` and the container write a cProfile
#: of their spin loop (``<label>.prof``) when they stop.
PROFILE_ENV = 'EHS_PROFILE'


def _node_label(factory: Callable[[], Node], name: str | None) -> str:
    return name or str(getattr(factory, '__name__', 'node'))


def profiled(label: str, spin: Callable[[], None]) -> None:
    """Run ``spin()``; under cProfile when ``$EHS_PROFILE`` names a folder.

    The profile goes to ``$EHS_PROFILE/<label>.prof`` (pstats format) however ``spin``
    ends, so a node stopped by SIGINT still writes it. Without ``EHS_PROFILE`` this is
    ``spin()``.
    """
    folder = os.environ.get(PROFILE_ENV, '')
    if not folder:
        spin()
        return
    profile = cProfile.Profile()
    try:
        profile.runcall(spin)
    finally:
        os.makedirs(folder, exist_ok=True)
        profile.dump_stats(os.path.join(folder, f'{label}.prof'))


#: What a node may define for :func:`run_nodes` (all optional):
#:
#: - ``parameter_help()`` (on the node *class*, a static or class method): the
#:   :class:`~ehs_runtime.node_help.HelpRow` of every parameter the node declares, without
#:   creating the node (``--help`` prints them): the ``help()`` of the node's
#:   :class:`~ehs_runtime.node_parameters.NodeParameters`;
#: - ``exit_code``: ``None`` while running; the process stops once a node sets it, and
#:   returns the first code set;
#: - ``spin_loop(spinner, stopped)``: the node's own loop instead of ``spinner.spin`` (the
#:   recorder drains its queue after a stop); it must return once ``stopped()`` is true;
#: - ``safe_state()``: called on every exit, before any node is destroyed (the plant puts the
#:   valve at 0 V, the recorder closes its bag); an exception in it is printed and makes the
#:   exit code 1, and the other nodes still reach theirs.
NODE_HOOKS = ('parameter_help', 'exit_code', 'spin_loop', 'safe_state')


#: After a node ended its run (``exit_code``): the longest wall time the process waits for
#: the readers of its publications to acknowledge them before it destroys its nodes [s].
FINISH_ACK_TIMEOUT = 10.0
#: The same after Ctrl-C or SIGTERM [s]: a recorder starved by a real-time loop was seen
#: 1.4 s behind at 500 Hz; within the launcher's 5 s SIGINT grace with an actuator's 1 s
#: safe-state read (a reader killed with the graph never acknowledges).
STOP_ACK_TIMEOUT = 3.0


def wait_for_readers(nodes: Sequence[Node], timeout: float) -> bool:
    """Wait until every reliable reader has acknowledged every publication of ``nodes``, at
    most ``timeout`` [s] in all; whether all were acknowledged.

    A process that destroys its nodes right after its last publication loses what the DDS
    writers still hold for a reader that has not acknowledged it yet (the composed
    container ended a lockstep run that way with some of the last valve/commands never
    reaching the test's reader). Nothing to wait for once the context is shut down.
    """
    deadline = time.monotonic() + timeout
    acked = True
    for node in nodes:
        if not node.context.ok():
            return False
        for publisher in node.publishers:
            left = deadline - time.monotonic()
            if left <= 0.0:
                return False
            try:
                done = publisher.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
            except Exception:  # noqa: BLE001 - a publisher gone with its context: no wait
                done = False
            acked = done and acked
    return acked


def _record_feed(nodes: Sequence[Node]) -> RecordFeed:
    """The :class:`RecordFeed` of ``nodes``' loop publications, published by the first."""
    from std_msgs.msg import UInt8MultiArray

    from ehs_runtime import contract

    publisher = nodes[0].create_publisher(
        UInt8MultiArray, contract.TOPIC_RECORD_FEED, contract.RECORD_FEED_QOS
    )
    return RecordFeed(publications_of(nodes), publisher.handle.publish_raw)


def run_node(
    factory: Callable[[], Node],
    args: Sequence[str] | None = None,
    *,
    name: str | None = None,
    spin_method: str | None = None,
) -> int:
    """``main()`` of a one-node process: :func:`run_nodes` with ``[(name, factory)]``."""
    label = _node_label(factory, name)
    return run_nodes([(label, factory)], args, label=label, spin_method=spin_method)


def run_nodes(
    factories: Sequence[tuple[str, Callable[[], Node]]],
    args: Sequence[str] | None = None,
    *,
    label: str,
    drain: bool = False,
    drain_order: Sequence[str] = (),
    spin_method: str | None = None,
    own_signals: bool = False,
    intra_process: bool = False,
    record_feed: bool = False,
    start_errors: tuple[type[BaseException], ...] = (),
) -> int:
    """The one lifecycle of every ehs_ppc process: a node, or nodes composed in one process.

    Parameters
    ----------
    factories : ``(name, factory)`` pairs; each factory builds a node (after ``rclpy.init``),
        declares its parameters and raises :class:`~ehs_runtime.errors.ParameterError` (or
        ``ConfigError``, or one of ``start_errors``) when one is bad.
    args : command-line arguments (``None``: ``sys.argv``).
    label : the process's name in messages (``--version``, bad ``--ros-args``).
    drain : spin all nodes on one :class:`Spinner` that drains (the composed container);
        otherwise one node is spun by :func:`make_spinner` (``spin_method`` or ``$EHS_SPIN``).
    drain_order : with ``drain``, the topics the drain takes first, in this order
        (:class:`Spinner`).
    own_signals : take SIGINT/SIGTERM from rclpy: they only set the ``stopped()`` flag that
        a node's ``spin_loop`` watches (the recorder keeps its context alive to drain).
    intra_process : with ``drain``, the topics the nodes publish to each other go from node
        to node in the process, their DDS publications after each sample
        (:class:`~ehs_runtime.intra_process.IntraProcessBus`).
    record_feed : with ``drain``, publish every loop message the nodes send on
        ``record_feed`` as well, in batches, for a recorder that takes them from there
        (:class:`~ehs_runtime.record_feed.RecordFeed`); its last batch goes out at
        exit, before the readers are waited for.
    start_errors : further exception types that mean "bad configuration" (exit 2).

    Returns
    -------
    int
        0 after a normal stop (Ctrl-C, SIGTERM, external shutdown, or ``exit_code = 0``) and
        for ``--version``; 2 for a bad parameter, configuration or ``--ros-args``, with one
        line on stderr naming the node; the first ``exit_code`` a node set; 1 if a
        ``safe_state()`` failed. Other exceptions propagate (exit 1 with a traceback) after
        the clean-up. The hooks a node may define are :data:`NODE_HOOKS`.

    Nodes are constructed in order and destroyed one after another in reverse order (Fast
    DDS has hung when several participants were destroyed at the same instant).
    """
    argv = list(sys.argv if args is None else args)
    own_args = argv[1 : argv.index('--ros-args')] if '--ros-args' in argv else argv[1:]
    if '--version' in own_args:
        print(f'{label} {_version_of(factories[0][1])}')
        return 0
    if '--help' in own_args or '-h' in own_args:
        return print_parameter_help(factories, label)
    use_default_profile()
    try:
        if own_signals:
            rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
        else:
            rclpy.init(args=argv)
    except Exception as exc:  # noqa: BLE001 - rcl reports bad --ros-args as RCLError
        print(f'{label}: invalid command-line arguments: {_one_line(exc)}', file=sys.stderr)
        return 2
    run = _Run(label, own_signals)
    config_errors: tuple[type[BaseException], ...] = (ParameterError, ConfigError, *start_errors)
    code = 0
    try:
        run.start(factories, drain, drain_order, spin_method, intra_process, record_feed)
        code = run.spin()
    except config_errors as exc:
        print(f'{run.current}: {_one_line(exc)}', file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        code = run.exit(code)
    return code


class _Run:
    """One :func:`run_nodes` process after ``rclpy.init``: its nodes, its spinner, its stop
    flag, and the exit sequence every path ends with (:meth:`exit`)."""

    def __init__(self, label: str, own_signals: bool) -> None:
        self.label = label
        self.current = label  # who a configuration error is reported for
        self.own_signals = own_signals
        self.nodes: list[tuple[str, Node]] = []
        self.spinner: Spinner | ExecutorSpinner | None = None
        self.feed: RecordFeed | None = None
        self.held: Any = None  # the graph guard's name locks, for the process's life
        self.signal = 0
        self.previous: dict[int, Any] = {}
        if own_signals:
            self.previous = {
                sig: signal.signal(sig, self._on_signal) for sig in (signal.SIGINT, signal.SIGTERM)
            }

    def _on_signal(self, signum: int, _frame: Any) -> None:
        self.signal = signum
        if self.spinner is not None:
            self.spinner.wake()

    def stopped(self) -> bool:
        """A signal came (``own_signals``) or a node set its ``exit_code``."""
        return bool(self.signal) or any(
            getattr(node, 'exit_code', None) is not None for _, node in self.nodes
        )

    def start(
        self,
        factories: Sequence[tuple[str, Callable[[], Node]]],
        drain: bool,
        drain_order: Sequence[str],
        spin_method: str | None,
        intra_process: bool,
        record_feed: bool,
    ) -> None:
        """Construct the nodes in order, guard their names, build the spinner."""
        for name, factory in factories:
            self.current = name
            self.nodes.append((name, factory()))
        self.current = self.label
        from ehs_runtime.graph_guard import guard  # imports diagnostics, which imports us

        self.held = guard([node for _, node in self.nodes])
        if drain or len(self.nodes) > 1:
            spun = [node for _, node in self.nodes]
            self.feed = _record_feed(spun) if record_feed and drain else None
            bus = IntraProcessBus(spun) if intra_process and drain else None
            self.spinner = Spinner(
                spun, drain=drain, drain_order=drain_order, bus=bus, feed=self.feed
            )
        else:
            self.spinner = make_spinner(self.nodes[0][1], spin_method)

    def spin(self) -> int:
        """Spin until stopped; the first ``exit_code`` a node set, else 0."""
        spinner = self.spinner
        assert spinner is not None
        # Everything built so far lives as long as the process: out of the collector's way,
        # so a full collection in the loop scans only what the loop allocated since.
        gc.collect()
        gc.freeze()
        loop = getattr(self.nodes[0][1], 'spin_loop', None) if len(self.nodes) == 1 else None
        sources = (getattr(n, 'direct_source', None) for _, n in self.nodes)
        source = next((s for s in sources if s is not None), None)
        if loop is not None:
            profiled(self.label, lambda: loop(spinner, self.stopped))
        elif source is not None:  # the composed real-time loop: read → update → write
            from ehs_runtime.direct_loop import DirectLoop

            direct = DirectLoop(spinner, source)
            profiled(self.label, lambda: direct.run(until=self.stopped))
        else:
            profiled(self.label, lambda: spinner.spin(until=self.stopped))
        codes = (getattr(n, 'exit_code', None) for _, n in self.nodes)
        return next((int(c) for c in codes if c is not None), 0)

    def exit(self, code: int) -> int:
        """Every node's ``safe_state()``, the feed's last batch, the readers' wait, the
        spinner, the nodes destroyed in reverse order, rclpy shut down, the signal handlers
        restored; ``code``, or 1 if a safe state or the feed failed."""
        code = self._safe_states(code)
        code = self._flush_feed(code)
        if self.spinner is not None:
            self._wait_for_readers()
            self.spinner.shutdown()
        for _, node in reversed(self.nodes):
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
        return code

    def _safe_states(self, code: int) -> int:
        for name, node in self.nodes:
            safe_state = getattr(node, 'safe_state', None)
            if safe_state is None:
                continue
            try:
                safe_state()
            except Exception as exc:  # noqa: BLE001 - every node must still reach its own
                print(f'{name}: {_one_line(exc)}', file=sys.stderr)
                code = code or 1
        return code

    def _flush_feed(self, code: int) -> int:
        if self.feed is not None and self.nodes[0][1].context.ok():
            try:
                self.feed.flush()  # the last batch, before the readers are waited for
            except Exception as exc:  # noqa: BLE001 - the nodes must still be destroyed
                print(f'{self.label}: record_feed: {_one_line(exc)}', file=sys.stderr)
                code = code or 1
        return code

    def _wait_for_readers(self) -> None:
        finished = any(getattr(n, 'exit_code', None) is not None for _, n in self.nodes)
        # After rclpy's own SIGINT handler the context is being shut down (from its
        # thread, while KeyboardInterrupt ends the spin): nothing more can be delivered,
        # and a wait there can meet a context going away or the launcher's second SIGINT.
        if finished or self.own_signals:
            try:
                wait_for_readers(
                    [node for _, node in self.nodes],
                    FINISH_ACK_TIMEOUT if finished else STOP_ACK_TIMEOUT,
                )
            except KeyboardInterrupt:  # a second Ctrl-C: stop waiting, clean up
                pass


def _version_of(factory: Callable[[], Node]) -> str:
    """The installed version of the package that defines ``factory``."""
    return package_version(getattr(factory, '__module__', '').split('.')[0])


def _one_line(exc: BaseException) -> str:
    return ' '.join(str(exc).split())
