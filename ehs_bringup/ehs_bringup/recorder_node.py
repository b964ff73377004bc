# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The recorder node: every loop topic, ``/clock`` and ``/diagnostics`` into one MCAP bag.

Node ``recorder`` in ``/ehs``, started by ``ehs_launch`` (``--no-record`` skips it), which
waits for its subscriptions before time starts. It subscribes with raw callbacks
(:class:`~ehs_bringup.recorder_capture.Capture`: the CDR bytes are written as received, never
deserialized) and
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

import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from ehs_bringup.recorder_bag import new_bag
from ehs_bringup.recorder_capture import Capture
from ehs_bringup.recorder_settings import (
    FEED_TOPICS,
    RECORDER_PARAMETERS,
    SETTINGS,
    TOPICS,
    check_topics,
)
from ehs_runtime import contract
from ehs_runtime.diagnostics import Diagnostics, Report, StatusRule
from ehs_runtime.errors import ParameterError
from ehs_runtime.lifecycle import run_nodes
from ehs_runtime.node_help import HelpRow
from ehs_runtime.ros_params import unused_overrides
from ehs_runtime.spinner import Spinner
from ehs_workbench.bag.errors import BagError

__all__ = ['RecorderNode', 'main']


class RecorderNode(Node):
    """Records the node graph's topics into one rosbag2 MCAP bag."""

    #: Every parameter ``__init__`` declares, in order (``--help`` lists the same).
    PARAMETERS = RECORDER_PARAMETERS

    @classmethod
    def parameter_help(cls) -> list[HelpRow]:
        """What ``__init__`` declares, for ``--help`` (no node, no bag is created)."""
        return cls.PARAMETERS.help()

    def __init__(self, live_view: Sequence[str] | None = None) -> None:
        """``live_view``: host the live view in this process, with these ``name:=value``
        parameters (:mod:`ehs_bringup.live_view_hosted_node`); ``None``: no live view."""
        super().__init__('recorder')
        declared = self.PARAMETERS.declare(self)
        self.settings = s = declared[SETTINGS]
        topics, fed_topics = declared[TOPICS], declared[FEED_TOPICS]
        check_topics(s, topics, fed_topics)
        for name in unused_overrides(self):
            self.get_logger().warning(f'parameter {name!r} is not a parameter of the recorder')
        self.exit_code: int | None = None
        self.write_error: OSError | None = None  # a failed write stopped the recording
        self.bag, self._period_ns, self._samples = new_bag(s)
        # log_time 'receive': the system time at reception, as rosbag2 records
        receive_clock = time.time_ns if s.log_time == 'receive' else None
        self.capture = Capture(self, self.bag, topics, fed_topics, receive_clock)
        self._newest = 0

        # Figures (reported on /diagnostics and at the end).
        self.messages = 0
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

            self.live = self.capture.live = LiveViewHost(self, live_view)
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

    def missing_samples(self) -> dict[str, int]:
        """Samples missing per stamped topic: against the run length when the params file
        gives it (``duration / period`` samples per topic), else gaps between the first and
        the last stamp on the period grid. Empty when the period is unknown."""
        if not self._period_ns or self.settings.log_time != 'stamp':
            return {}
        return self.capture.missing_samples(self._period_ns, self._samples)

    # -- writing ------------------------------------------------------------------------

    def write_batch(self) -> int:
        """Write the messages taken in the last wake-up, sorted by log time."""
        batch = self.capture.batch
        unstamped = self.capture.unstamped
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
            'resent_duplicates': float(self.capture.resent_duplicates),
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
            'topics_seen': sum(1 for c in self.capture.channels if c),
            'max_batch': self._max_batch,
            # what a launcher waits for before stopping the publishers (nothing lost)
            'newest_command_ns': self.capture.newest_stamp(contract.TOPIC_VALVE_COMMAND),
        }
        warnings = []
        silent = self.capture.silent()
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
