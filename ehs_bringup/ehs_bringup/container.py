# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The loop nodes in one process sharing one spin loop (``ehs_launch --compose``).

What a component container does for C++ nodes: plant, estimator, planner and controller are
constructed in this process, each with its own name (``plant``, ``estimator``, ``planner``,
``controller``), so one ``--params-file`` configures all of them (rcl applies the
``/ehs/<node>`` sections by node name)::

    python -m ehs_bringup.container --ros-args -r __ns:=/ehs --params-file params.yaml

The nodes are unchanged and the graph is the same as with separate processes (the same
topics, QoS, publishers and subscriptions), so the monitor, a recorder and any tool see
the same graph. What differs is the delivery and the spin loop. A loop topic that one of
these nodes publishes and another takes goes from node to node inside the process, and its
DDS publication is held until the sample has passed through all of them
(:mod:`~ehs_runtime.intra_process`, as rclcpp's intra-process communication:
in real time the valve command leaves before the sample's messages go into DDS;
``EHS_INTRA_PROCESS=0`` turns it off). And one
:class:`~ehs_runtime.spinner.Spinner` over all of them, ``Spinner(nodes, drain=True)``,
waits on one rcl wait set over every node's entities and, after each wake-up, *drains*: it
takes the messages of every subscription in the order one sample flows
(:data:`~ehs_runtime.contract.PIPELINE_TOPICS`: sensors, estimate, references,
command), pass after pass, until a pass finds nothing or its budget (5 ms) has elapsed. A
message published by a callback is ready at once, so one pass is one whole sample (sensors →
estimator and planner → controller → command → actuator; in lockstep the plant then
publishes the next sample's sensors) and no wait is needed between the nodes; the wait
(which serves timers, services and the other processes' messages) comes back every 5 ms at
most. With ``EHS_PROFILE=<folder>`` the spin loop runs
under cProfile and writes ``<folder>/container.prof``.

``python -m ehs_bringup.container --control --ros-args ...`` composes only the control nodes
(estimator, planner, controller) for a real-time run, where the actuator (the simulated plant
in real-time mode, or a valve driver) is a process of its own, as ros2_control's controller
manager holds the controllers beside a hardware interface. ``--control --driver`` adds the
valve driver (first, so its sensors are taken before the controllers run) for a real-time run
on a board: the hardware interface and the controllers in one process, run as one loop of
direct calls, read → update → write, in one thread (:mod:`~ehs_runtime.direct_loop`;
``EHS_DIRECT_LOOP=0``: the spin loop above, the driver reading the board in a thread).
``--record-feed`` publishes every loop message the nodes send on ``record_feed`` as well, in
batches of 10 ms, for a recorder told to take those topics from there (``feed_topics``): their
own DDS publications then have no reader in the recorder, which saves the loop a DDS delivery
per message (:mod:`~ehs_runtime.record_feed`).

The process exits with the plant's exit code when the lockstep run is complete (0), 2 with a
one-line message naming the node and the parameter when a parameter is bad, 0 on Ctrl-C or
SIGTERM; every node's ``safe_state()`` runs on every exit.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence

from rclpy.node import Node

from ehs_bringup.compose_options import (
    CONTROL_OPTION,
    DIRECT_LOOP_ENV,
    DRIVER_OPTION,
    INTRA_PROCESS_ENV,
    RECORD_FEED_OPTION,
)
from ehs_controller.controller_node import ControllerNode
from ehs_hardware.valve_driver_node import ValveDriverNode
from ehs_observers.estimator_node import EstimatorNode
from ehs_planner.planner_node import PlannerNode
from ehs_plant.plant_node import PlantNode
from ehs_runtime import contract
from ehs_runtime.lifecycle import run_nodes

__all__ = ['CONTROL_FACTORIES', 'LOOP_FACTORIES', 'main', 'run_container']

#: The loop nodes in pipeline order (the drain serves their subscriptions in this order).
LOOP_FACTORIES: tuple[tuple[str, Callable[[], Node]], ...] = (
    ('plant', PlantNode),
    ('estimator', EstimatorNode),
    ('planner', PlannerNode),
    ('controller', ControllerNode),
)
#: The control nodes of a real-time run (every loop node but the actuator).
CONTROL_FACTORIES = LOOP_FACTORIES[1:]


class DirectValveDriverNode(ValveDriverNode):
    """The valve driver without a reader thread: the process's direct loop reads the board
    (:mod:`~ehs_runtime.direct_loop`)."""

    def __init__(self) -> None:
        super().__init__(direct=True)


def run_container(
    args: Sequence[str] | None = None,
    factories: Sequence[tuple[str, Callable[[], Node]]] = LOOP_FACTORIES,
    record_feed: bool = False,
) -> int:
    """Construct the nodes, spin them together, return the exit code (see the module doc).

    Spinning stops when any node sets ``exit_code`` (the plant at the end of a lockstep run);
    that code is returned. The lifecycle is :func:`~ehs_runtime.lifecycle.run_nodes`;
    the container takes SIGINT/SIGTERM itself, so every ``safe_state()`` runs with the
    context up (the valve driver publishes the ``valve/applied`` of its safe state).
    """
    return run_nodes(
        factories,
        args,
        label='container',
        drain=True,
        drain_order=contract.PIPELINE_TOPICS,
        own_signals=True,
        intra_process=os.environ.get(INTRA_PROCESS_ENV, '1') != '0',
        record_feed=record_feed,
    )


def main(args: list[str] | None = None) -> int:
    """Entry point: ``python -m ehs_bringup.container [--control [--driver]]
    [--record-feed] --ros-args ...``."""
    argv = list(sys.argv if args is None else args)
    record_feed = RECORD_FEED_OPTION in argv
    if record_feed:
        argv.remove(RECORD_FEED_OPTION)
    if CONTROL_OPTION in argv:
        argv.remove(CONTROL_OPTION)
        factories = CONTROL_FACTORIES
        if DRIVER_OPTION in argv:
            argv.remove(DRIVER_OPTION)
            direct = all(
                os.environ.get(v, '1') != '0' for v in (DIRECT_LOOP_ENV, INTRA_PROCESS_ENV)
            )
            driver = DirectValveDriverNode if direct else ValveDriverNode
            factories = (('valve_driver', driver), *CONTROL_FACTORIES)
        return run_container(argv, factories, record_feed)
    return run_container(argv, record_feed=record_feed)


if __name__ == '__main__':
    sys.exit(main())
