# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The live view's parameter capability: the loop nodes' run-time parameters for clients.

Parameters ``/ehs/<node>.<name>`` of the nodes of ``parameter_nodes``, read and set with the
ROS parameter services (``get_parameters`` / ``set_parameters``), so a change goes through
the node's own validated on-set callback (:class:`ehs_runtime.ros_params.RuntimeParameters`).
A refusal's reason goes back to the clients as a Foxglove status message and into the log.
The requests come on the SDK's threads and wait there for the services' answers
(:meth:`ehs_bringup.live_view_control.SpinJobs.call`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import foxglove
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from ehs_bringup.live_view_control import SpinJobs

__all__ = ['ParameterBridge']

#: rclpy's own writable parameters, which no ehs_ppc node reads (no node uses sim time).
_NOT_OFFERED = ('use_sim_time',)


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


class ParameterBridge:
    """Get and set the run-time parameters of ``nodes`` (names in ``node``'s namespace) for
    the clients; ``sets`` and ``refused`` count the changes made and refused."""

    def __init__(
        self, node: Node, jobs: SpinJobs, refuse: Callable[[str], None], nodes: Sequence[str]
    ) -> None:
        self._node = node
        self._jobs = jobs
        self._refuse = refuse
        namespace = node.get_namespace().rstrip('/')
        self._clients: dict[str, AsyncParameterClient] = {
            f'{namespace}/{name}': AsyncParameterClient(node, name) for name in nodes
        }
        self._writable: dict[str, list[str]] = {}  # node -> run-time parameter names
        self._values: dict[str, Any] = {}  # '/ehs/node.name' -> last value seen
        self.sets = 0
        self.refused = 0

    def _split(self, name: str) -> tuple[str, str]:
        node, _, parameter = name.partition('.')
        return (node, parameter) if node in self._clients and parameter else ('', '')

    def _discover(self) -> None:
        """The run-time (writable) parameters of each node, once per node that answers."""
        missing = [n for n in self._clients if n not in self._writable]
        if not missing:
            return
        listed = self._jobs.call(lambda: [self._clients[n].list_parameters() for n in missing])
        if listed is None:
            return
        names = {n: list(r.result.names) for n, r in zip(missing, listed, strict=True)}
        described = self._jobs.call(
            lambda: [self._clients[n].describe_parameters(names[n]) for n in missing]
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
        answers = self._jobs.call(
            lambda: [self._clients[n].get_parameters(wanted[n]) for n in nodes]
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
                self._values[full] = python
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
                self.refused += 1
                self._refuse(
                    f'set {p.name} refused: not a parameter of {", ".join(self._clients)} '
                    '(names are /ehs/<node>.<parameter>)'
                )
                continue
            if p.name not in self._values:
                self.client_get_parameters([p.name])
            targets.append((node, _to_ros(name, value, self._values.get(p.name)), value))
        if targets:
            self._set(targets, names)
        return self.client_get_parameters(names)

    def _set(self, targets: list[tuple[str, Parameter, Any]], names: list[str]) -> None:
        """Call ``set_parameters`` of each target's node; log and count each answer."""
        answers = self._jobs.call(
            lambda: [self._clients[n].set_parameters([ros]) for n, ros, _ in targets]
        )
        if answers is None:
            self._refuse('set parameters timed out: ' + ', '.join(names))
            return
        for (node, ros, value), response in zip(targets, answers, strict=True):
            result = response.results[0]
            if result.successful:
                self.sets += 1
                self._node.get_logger().info(f'{node}.{ros.name} = {value!r} set by a client')
            else:
                self.refused += 1
                self._refuse(f'set {node}.{ros.name} = {value!r} refused: {result.reason}')
