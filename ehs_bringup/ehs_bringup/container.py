# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The loop nodes in one process sharing one spin loop (``ehs_launch --compose``).

What a component container does for C++ nodes: plant, estimator, planner and controller are
constructed in this process, each with its own name (``plant``, ``estimator``, ``planner``,
``controller``), so one ``--params-file`` configures all of them (rcl applies the
``/ehs/<node>`` sections by node name)::

    python -m ehs_bringup.container --ros-args -r __ns:=/ehs --params-file params.yaml

The nodes are unchanged: they talk over the same topics and QoS as in separate processes
(Fast DDS delivers inside the process without a transport), so the monitor, a recorder and
any tool see the same graph. Only the spin loop differs: :class:`MultiSpinner` waits on one
rcl wait set over every node's entities and, after each wake-up, *drains*: it takes the
messages of every subscription in the nodes' order (plant, estimator, planner, controller),
pass after pass, until a pass finds nothing or ``drain_budget`` has elapsed. A message
published by a callback is ready at once, so in lockstep one pass is one whole sample
(command → plant → sensors → estimator and planner → controller → command) and no wait is
needed between the nodes; the wait (which serves timers, services and the other processes'
messages) comes back every ``drain_budget`` at most.

The process exits with the plant's exit code when the lockstep run is complete (0), 2 with a
one-line message naming the node and the parameter when a parameter is bad, 0 on Ctrl-C or
SIGTERM; every node's ``safe_state()`` runs on every exit.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from ehs_controller.controller_node import ControllerNode
from ehs_observers.estimator_node import EstimatorNode
from ehs_planner.planner_node import PlannerNode
from ehs_plant.errors import ConfigError, ParameterError
from ehs_plant.node_runtime import Spinner
from ehs_plant.plant_node import PlantNode

__all__ = ['LOOP_FACTORIES', 'MultiSpinner', 'main', 'run_container']

#: The loop nodes in pipeline order (the drain serves their subscriptions in this order).
LOOP_FACTORIES: tuple[tuple[str, Callable[[], Node]], ...] = (
    ('plant', PlantNode),
    ('estimator', EstimatorNode),
    ('planner', PlannerNode),
    ('controller', ControllerNode),
)

_MAX_TAKES_PER_PASS = 1000  # per subscription and pass: a flood cannot starve the rest


class MultiSpinner(Spinner):
    """:class:`~ehs_plant.node_runtime.Spinner` over several nodes, draining after each wake.

    Parameters
    ----------
    nodes : the nodes (one context); their subscriptions are drained in this order.
    slow_period : see :class:`~ehs_plant.node_runtime.Spinner`.
    drain_budget : the longest time [s] spent draining before the next wait.

    Attributes
    ----------
    passes : drain passes that took at least one message.
    """

    def __init__(
        self, nodes: Sequence[Node], *, slow_period: float = 0.05, drain_budget: float = 0.005
    ) -> None:
        if not nodes:
            raise ValueError('MultiSpinner needs at least one node')
        self.nodes = tuple(nodes)
        self.passes = 0
        self._drain_ns = int(drain_budget * 1e9)
        super().__init__(self.nodes[0], slow_period=slow_period)

    def _entities(self) -> tuple:
        groups: list[list] = [[], [], [], [], [], []]
        for node in self.nodes:
            for group, entities in zip(
                groups,
                (
                    node.subscriptions,
                    node.timers,
                    node.guards,
                    node.services,
                    node.clients,
                    node.waitables,
                ),
                strict=True,
            ):
                group.extend(entities)
        return tuple(tuple(group) for group in groups)

    def spin_once(self, timeout_sec: float | None = None) -> int:
        """Wait (see :meth:`Spinner.spin_once`), run what is ready, then drain."""
        ran = super().spin_once(timeout_sec)
        if ran:
            ran += self.drain()
        return ran

    def drain(self) -> int:
        """Take every subscription's messages, pass after pass, until none is left."""
        subs = self._subs
        deadline = time.monotonic_ns() + self._drain_ns
        total = 0
        while True:
            took = 0
            for _ptr, handle, msg_type, raw, callback, with_info in subs:
                for _ in range(_MAX_TAKES_PER_PASS):
                    taken = handle.take_message(msg_type, raw)
                    if taken is None:
                        break
                    result = callback(*taken) if with_info else callback(taken[0])
                    if result is not None:
                        raise RuntimeError('MultiSpinner callbacks must be plain functions')
                    took += 1
            if not took:
                break
            total += took
            self.passes += 1
            if time.monotonic_ns() >= deadline or not self.context.ok():
                break
        self.callbacks += total
        return total


def _one_line(exc: BaseException) -> str:
    return ' '.join(str(exc).split())


def run_container(
    args: Sequence[str] | None = None,
    factories: Sequence[tuple[str, Callable[[], Node]]] = LOOP_FACTORIES,
) -> int:
    """Construct the nodes, spin them together, return the exit code (see the module doc).

    Spinning stops when any node sets ``exit_code`` (the plant at the end of a lockstep run);
    that code is returned.
    """
    argv = list(sys.argv if args is None else args)
    try:
        rclpy.init(args=argv)
    except Exception as exc:  # noqa: BLE001 - rcl reports bad --ros-args as RCLError
        print(f'container: invalid command-line arguments: {_one_line(exc)}', file=sys.stderr)
        return 2
    nodes: list[Node] = []
    spinner: MultiSpinner | None = None
    label = 'container'
    code = 0

    def finished() -> bool:
        return any(getattr(node, 'exit_code', None) is not None for node in nodes)

    try:
        for name, factory in factories:
            label = name
            nodes.append(factory())
        label = 'container'
        spinner = MultiSpinner(nodes)
        spinner.spin(until=finished)
        code = next(int(n.exit_code) for n in nodes if getattr(n, 'exit_code', None) is not None)
    except (ParameterError, ConfigError) as exc:
        print(f'{label}: {_one_line(exc)}', file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        for node in nodes:
            safe_state = getattr(node, 'safe_state', None)
            if safe_state is not None:
                safe_state()
        if spinner is not None:
            spinner.shutdown()
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def main(args: list[str] | None = None) -> int:
    """Entry point: ``python -m ehs_bringup.container --ros-args ...``."""
    return run_container(args)


if __name__ == '__main__':
    sys.exit(main())
