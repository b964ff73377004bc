# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""``--help`` of a node process: every parameter a node declares, without creating it.

Each node class has a ``parameter_help()`` hook returning :class:`HelpRow` rows: the
``help()`` of its :class:`~ehs_runtime.node_parameters.NodeParameters`, the very items its
``__init__`` declares; :func:`print_parameter_help` prints them for
:func:`~ehs_runtime.lifecycle.run_nodes`. No DDS participant is created.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

from rclpy.node import Node


class HelpRow(NamedTuple):
    """One parameter as ``--help`` prints it (what its ROS descriptor says)."""

    name: str
    type: str
    default: Any
    range: str
    unit: str
    description: str
    read_only: bool


#: The exit codes of every node process (ehs_runtime.lifecycle.run_nodes), ending its --help.
NODE_EXIT_HELP = (
    'exit status: 0 stopped (Ctrl-C, SIGTERM, the end of its run) or --help, --version; 1 a '
    'failure it names (a safe state that failed, a bag it could not write); 2 a bad '
    'parameter, configuration or --ros-args (one line naming it) (docs/reliability.md)'
)


def print_parameter_help(factories: Sequence[tuple[str, Callable[[], Node]]], label: str) -> int:
    """``--help``: every node's parameters from its ``parameter_help()``; no node, no DDS.

    Returns 0. A factory without ``parameter_help`` is named as not describing its
    parameters (the ROS parameter services still do once it runs).
    """
    print(f'usage: {label} [--help] [--version] [--ros-args -p NAME:=VALUE | --params-file FILE]')
    for name, factory in factories:
        describe = getattr(factory, 'parameter_help', None)
        print(f'\n{name} parameters (name  type  default  range  unit  access  description):')
        if describe is None:
            print(
                '  (this node does not describe its parameters before it runs: use '
                '`ros2 param describe` on the running node)'
            )
            continue
        for row in describe():
            access = 'read-only' if row.read_only else 'runtime'
            print(
                f'  {row.name}  {row.type}  {row.default!r}  {row.range or "-"}  '
                f'{row.unit or "-"}  {access}  {row.description}'
            )
    print(f'\n{NODE_EXIT_HELP}')
    return 0
