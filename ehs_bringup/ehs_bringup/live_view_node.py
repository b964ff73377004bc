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
  (:class:`~ehs_bringup.live_view_forwarding.LatestReader`), so no message wakes the view.
  ``max_rate`` 0 forwards every message, taken every ``batch_period``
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

**Fed by a host** (:mod:`ehs_bringup.live_view_hosted_node`: the recorder's process, the
default of ``ehs_launch --foxglove`` with a recorder): the same view
(:class:`~ehs_bringup.live_view_core.LiveView`) with no reader at all; the host hands each batch
it has taken to :meth:`~ehs_bringup.live_view_forwarding.HostFeed.offer`, which sends the newest
message of each subscribed topic at most ``max_rate`` times per second (every ``/diagnostics``
and ``setpoint`` message), on the host's thread; the rest of the view runs on a thread of its
own at normal scheduling and niceness ``nice``
(:func:`~ehs_bringup.live_view_priority.lower_thread_priority`).

Threads: the SDK calls the listener on its own threads. Subscribe and unsubscribe go to the
forwarding thread (a queue), which alone creates, takes and destroys the readers; the rest
that touches ROS is posted to the node's spin loop (a job queue and :meth:`Spinner.wake`),
which serves the parameter services, the diagnostics and the control jobs; the parameter
requests wait on the SDK's thread for the services' answers (at most ``service_timeout``).
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from typing import Any

from rclpy.node import Node

from ehs_bringup.live_view_core import LiveView
from ehs_bringup.live_view_settings import LIVE_VIEW_PARAMETERS
from ehs_runtime.lifecycle import run_nodes
from ehs_runtime.node_help import HelpRow

__all__ = ['LiveViewNode', 'main']


class LiveViewNode(Node):
    """Serves the run to Foxglove clients; optionally takes setpoints and parameter changes
    (the node around a :class:`~ehs_bringup.live_view_core.LiveView` with its own readers)."""

    #: Every parameter ``__init__`` declares, in order (``--help`` lists the same).
    PARAMETERS = LIVE_VIEW_PARAMETERS

    @classmethod
    def parameter_help(cls) -> list[HelpRow]:
        """What ``__init__`` declares, for ``--help`` (no node is created)."""
        return cls.PARAMETERS.help()

    def __init__(self, **node_options: Any) -> None:
        super().__init__('live_view', **node_options)
        self.view = LiveView(self)

    def spin_loop(self, spinner: Any, stopped: Callable[[], bool]) -> None:
        """Spin and run the posted jobs until ``stopped()`` (a run_nodes hook)."""
        self.view.spin_loop(spinner, stopped)

    def safe_state(self) -> None:
        """Stop forwarding and the server (a run_nodes hook): clients are disconnected, the
        readers destroyed (by the forwarding thread, before the node is)."""
        self.view.safe_state()


def main(args: Sequence[str] | None = None) -> int:
    """Entry point ``live_view_node``."""
    return run_nodes([('live_view', LiveViewNode)], args, label='live_view')


if __name__ == '__main__':
    sys.exit(main())
