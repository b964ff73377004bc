# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The parameters of the live view (node ``live_view``, :mod:`ehs_bringup.live_view_node`).

:data:`LIVE_VIEW_PARAMETERS` declares them, in order: :class:`LiveViewSettings`, then the
loop nodes whose run-time parameters clients may get and set, the string array
``parameter_nodes`` (:data:`PARAMETER_NODES`). Defaults: section ``live_view`` of
``ehs_bringup/config/live_view.yaml`` (:func:`live_view_defaults`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

from ehs_bringup.live_view import MAX_RATE, check_control
from ehs_runtime.config import config_path, load_yaml, section
from ehs_runtime.errors import ParameterError
from ehs_runtime.node_parameters import NodeParameters, Settings, Value
from ehs_runtime.params import FieldError, Params, Spec, param
from ehs_workbench.node_params import LOOP_NODES

__all__ = [
    'LIVE_VIEW_PARAMETERS',
    'NODES',
    'PARAMETER_NODES',
    'SETTINGS',
    'LiveViewSettings',
    'live_view_defaults',
]

#: The parameter ``parameter_nodes`` (declared apart from :class:`LiveViewSettings`).
PARAMETER_NODES = Spec(
    'nodes (in this namespace) whose run-time parameters clients may get and set (control on)'
)


def live_view_defaults() -> dict[str, Any]:
    """The view's defaults: section ``live_view`` of ``config/live_view.yaml``."""
    path = config_path('ehs_bringup', 'live_view.yaml')
    return section(load_yaml(path), 'live_view', path)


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


SETTINGS = Settings(LiveViewSettings, defaults=lambda _: live_view_defaults())
NODES = Value('parameter_nodes', list(LOOP_NODES), PARAMETER_NODES)
#: Every parameter of the live view, in declaration order (``--help`` lists the same).
LIVE_VIEW_PARAMETERS = NodeParameters(SETTINGS, NODES)
