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
any tool see the same graph. Only the spin loop differs: one
:class:`~ehs_plant.runtime.node_runtime.Spinner` over all of them, ``Spinner(nodes, drain=True)``,
waits on one rcl wait set over every node's entities and, after each wake-up, *drains*: it
takes the messages of every subscription in the nodes' order (plant, estimator, planner,
controller), pass after pass, until a pass finds nothing or its budget (5 ms) has elapsed. A
message published by a callback is ready at once, so in lockstep one pass is one whole sample
(command → plant → sensors → estimator and planner → controller → command) and no wait is
needed between the nodes; the wait (which serves timers, services and the other processes'
messages) comes back every 5 ms at most. With ``EHS_PROFILE=<folder>`` the spin loop runs
under cProfile and writes ``<folder>/container.prof``.

The process exits with the plant's exit code when the lockstep run is complete (0), 2 with a
one-line message naming the node and the parameter when a parameter is bad, 0 on Ctrl-C or
SIGTERM; every node's ``safe_state()`` runs on every exit.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from ehs_controller.controller_node import ControllerNode
from ehs_observers.estimator_node import EstimatorNode
from ehs_planner.planner_node import PlannerNode
from ehs_plant.errors import ConfigError, ParameterError
from ehs_plant.plant_node import PlantNode
from ehs_plant.runtime.node_runtime import Spinner, profiled

__all__ = ['LOOP_FACTORIES', 'main', 'run_container']

#: The loop nodes in pipeline order (the drain serves their subscriptions in this order).
LOOP_FACTORIES: tuple[tuple[str, Callable[[], Node]], ...] = (
    ('plant', PlantNode),
    ('estimator', EstimatorNode),
    ('planner', PlannerNode),
    ('controller', ControllerNode),
)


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
    spinner: Spinner | None = None
    label = 'container'
    code = 0

    def finished() -> bool:
        return any(getattr(node, 'exit_code', None) is not None for node in nodes)

    try:
        for name, factory in factories:
            label = name
            nodes.append(factory())
        label = 'container'
        spinner = Spinner(nodes, drain=True)
        profiled('container', lambda: spinner.spin(until=finished))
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
