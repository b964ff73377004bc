# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The ROS-free side of the live view: channels, setpoint checks, parameters, launcher hook.

The live view node (:mod:`ehs_bringup.live_view_node`) serves the run over the Foxglove
WebSocket protocol with the ``foxglove-sdk`` package. What it serves is what a bag holds
(docs/recording.md): one channel per topic of :data:`ehs_runtime.contract.TOPIC_TYPES`,
message encoding ``cdr`` (the bytes as received), schema encoding ``ros2msg`` with the full
message definition of :func:`ehs_workbench.bag.format.message_definition`, so the Foxglove app
decodes a live run and a recorded bag the same way and one layout serves both
(``config/foxglove/ehs_layout.json``, docs/visualisation.md).

This module also holds what the launcher needs (:func:`add_arguments`,
:func:`launch_parameters`, :func:`live_view_command` for the view's own process,
:func:`hosted_command` for the view in the recorder's process) so that
``ehs_bringup.launcher`` only calls it, and the rule that keeps control from Foxglove away from
hardware (:func:`actuator_kind`, :func:`check_control`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

from ehs_runtime import contract, wire
from ehs_runtime.errors import ParameterError
from ehs_workbench.bag.format import MESSAGE_ENCODING, message_definition

__all__ = [
    'DEFAULT_PORT',
    'HOST_OPTION',
    'MAX_RATE',
    'SIM_PLANTS',
    'actuator_kind',
    'add_arguments',
    'channel_specs',
    'check_control',
    'check_setpoint',
    'decode_setpoint',
    'hosted_command',
    'hosted_parameters',
    'launch_command',
    'launch_parameters',
    'layout_path',
    'live_view_command',
]

#: The port of ``ehs_launch --foxglove`` without a value (the Foxglove app's default).
DEFAULT_PORT = 8765
#: Plant modules the launcher may start that simulate the actuator; any other is hardware.
SIM_PLANTS = ('ehs_plant.plant_node',)
#: Values of ``--foxglove-control``: ``sim`` (simulated plant only) or ``hardware`` (also
#: with a hardware actuator: the explicit opt-in).
CONTROL_CHOICES = ('sim', 'hardware')
#: The highest ``max_rate`` [Hz] of the live view (a tick per ms: the loop's own rate).
MAX_RATE = 1000.0
#: The recorder's option that hosts the live view in its process, followed by the live
#: view's parameters as ``name=value`` words (:func:`hosted_command`).
HOST_OPTION = '--live-view'


def channel_specs() -> list[tuple[str, str, str]]:
    """``(absolute topic, message type, ros2msg text)`` of every topic the live view serves."""
    return [
        (contract.resolve(topic), msgtype, message_definition(msgtype)[0])
        for topic, msgtype in contract.TOPIC_TYPES.items()
    ]


def decode_setpoint(data: bytes, encoding: str) -> float:
    """The value of a std_msgs/Float64 a client sent as ``cdr`` or ``json`` ``{"data": x}``.

    Raises ``ValueError`` when it is neither.
    """
    if encoding == MESSAGE_ENCODING:
        return wire.read_float64(data)
    if encoding == 'json':
        try:
            doc = json.loads(data)
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f'not JSON: {exc}') from None
        value = doc.get('data') if isinstance(doc, dict) else None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f'a std_msgs/Float64 in JSON is {{"data": <number>}}, got {doc!r}')
        return float(value)
    raise ValueError(f'encoding {encoding!r} is not supported (cdr or json)')


def check_setpoint(value: float, low: float, high: float) -> str:
    """Why the setpoint ``value`` [rad] is refused ('' if it is inside ``[low, high]``)."""
    if not math.isfinite(value):
        return f'setpoint {value!r} is not a finite number'
    if not low <= value <= high:
        return (
            f'setpoint {value:g} rad is outside the soft position limits [{low:g}, {high:g}] '
            'rad (parameters setpoint_min, setpoint_max)'
        )
    return ''


def actuator_kind(plant_module: str) -> str:
    """``'sim'`` for a plant module that simulates the actuator, else ``'hardware'``."""
    return 'sim' if plant_module in SIM_PLANTS else 'hardware'


def check_control(control: str, actuator: str) -> None:
    """Refuse control from Foxglove with a hardware actuator unless asked for explicitly.

    ``control``: '' (off), 'sim' or 'hardware' (``--foxglove-control [sim|hardware]``);
    ``actuator``: what :func:`actuator_kind` says. Raises :class:`ParameterError`.
    """
    if control and control not in CONTROL_CHOICES:
        raise ParameterError(
            f'control must be one of {", ".join(CONTROL_CHOICES)}, got {control!r}'
        )
    if control == 'sim' and actuator != 'sim':
        raise ParameterError(
            'control from Foxglove is refused with a hardware actuator: give '
            '--foxglove-control hardware to allow it explicitly'
        )


# -- launcher hook ------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``--foxglove [PORT]``, ``--foxglove-host``, ``--foxglove-max-rate``,
    ``--foxglove-nice``, ``--foxglove-process`` and ``--foxglove-control [sim|hardware]``."""
    parser.add_argument(
        '--foxglove',
        metavar='PORT',
        type=int,
        nargs='?',
        const=DEFAULT_PORT,
        help=f'serve the run to the Foxglove app on ws://localhost:PORT (default {DEFAULT_PORT}; '
        '0 = a free port, printed)',
    )
    parser.add_argument(
        '--foxglove-host',
        default='127.0.0.1',
        help='address the live view binds to (default 127.0.0.1: this machine only)',
    )
    parser.add_argument(
        '--foxglove-max-rate',
        metavar='HZ',
        type=float,
        help='the live view forwards the newest message of each topic HZ times per second '
        '(default: its max_rate, 100, config/live_view.yaml; 0 = every message)',
    )
    parser.add_argument(
        '--foxglove-nice',
        metavar='N',
        type=int,
        help="niceness of the live view's threads, 0-19 (default: its nice, 19: the lowest "
        'CPU priority)',
    )
    parser.add_argument(
        '--foxglove-process',
        action='store_true',
        help='serve the live view from a process of its own, with a DDS reader per subscribed '
        "topic, also when the recorder runs (default: the recorder's process serves it from "
        'what it records; without a recorder it always has its own process)',
    )
    parser.add_argument(
        '--foxglove-control',
        nargs='?',
        const='sim',
        default='',
        choices=CONTROL_CHOICES,
        help="let Foxglove clients send /ehs/setpoint and set the loop nodes' run-time "
        "parameters (off by default; 'sim' refuses a hardware actuator, 'hardware' allows it)",
    )


def live_view_command(
    parameters: Mapping[str, str | int | float], namespace: str = contract.NAMESPACE
) -> list[str]:
    """``python -m ehs_bringup.live_view_node --ros-args ...`` with these node parameters."""
    argv = [sys.executable, '-m', 'ehs_bringup.live_view_node', '--ros-args']
    argv += ['-r', f'__ns:={namespace}']
    for assignment in _assignments(parameters):
        argv += ['-p', assignment]
    return argv


def _assignments(parameters: Mapping[str, str | int | float]) -> list[str]:
    """``name:=value`` of each parameter (a float keeps its point: ``1.0``, not ``1``)."""
    return [
        f'{name}:={value!r}' if isinstance(value, float) else f'{name}:={value}'
        for name, value in parameters.items()
    ]


def launch_parameters(
    args: argparse.Namespace, plant_module: str
) -> dict[str, str | int | float] | None:
    """The live view's node parameters for ``ehs_launch`` (``None`` without ``--foxglove``).

    ``plant_module``: the module the launcher starts as the plant; its actuator kind decides
    whether ``--foxglove-control`` needs ``hardware``. Raises :class:`ParameterError` for a
    refused combination, before any process is started.
    """
    control = args.foxglove_control or ''
    if args.foxglove is None:
        if control:
            raise ParameterError('--foxglove-control needs --foxglove')
        if args.foxglove_process:
            raise ParameterError('--foxglove-process needs --foxglove')
        return None
    if not 0 <= args.foxglove <= 65535:
        raise ParameterError(f'--foxglove port must be in [0, 65535], got {args.foxglove}')
    actuator = actuator_kind(plant_module)
    check_control(control, actuator)
    parameters: dict[str, str | int | float] = {'port': args.foxglove}
    parameters.update(host=args.foxglove_host, control=control or 'none', actuator=actuator)
    rate = args.foxglove_max_rate
    if rate is not None:
        if not (math.isfinite(rate) and 0.0 <= rate <= MAX_RATE):
            raise ParameterError(f'--foxglove-max-rate must be in [0, {MAX_RATE:g}], got {rate}')
        parameters['max_rate'] = float(rate)
    if args.foxglove_nice is not None:
        if not 0 <= args.foxglove_nice <= 19:
            raise ParameterError(f'--foxglove-nice must be in [0, 19], got {args.foxglove_nice}')
        parameters['nice'] = args.foxglove_nice
    return parameters


def launch_command(args: argparse.Namespace, plant_module: str) -> list[str] | None:
    """The standalone live view's command for ``ehs_launch`` (``None`` without
    ``--foxglove``); see :func:`launch_parameters`."""
    parameters = launch_parameters(args, plant_module)
    return None if parameters is None else live_view_command(parameters)


def hosted_command(recorder: list[str], parameters: Mapping[str, str | int | float]) -> list[str]:
    """The recorder's command ``recorder`` with the live view hosted in its process.

    :data:`HOST_OPTION` and the live view's parameters as ``name=value`` words go before
    ``--ros-args`` (the recorder's own arguments: not ``name:=value``, which rcl would take
    for remapping rules there). :func:`hosted_parameters` reads them back.
    """
    at = recorder.index('--ros-args') if '--ros-args' in recorder else len(recorder)
    words = [a.replace(':=', '=', 1) for a in _assignments(parameters)]
    return [*recorder[:at], HOST_OPTION, *words, *recorder[at:]]


def hosted_parameters(argv: Sequence[str]) -> list[str] | None:
    """The live view's parameters as ``name:=value`` from a host's own arguments (the
    ``name=value`` words after :data:`HOST_OPTION`, before ``--ros-args``); ``None`` without
    the option."""
    own = list(argv[: argv.index('--ros-args')] if '--ros-args' in argv else argv)
    if HOST_OPTION not in own:
        return None
    words = own[own.index(HOST_OPTION) + 1 :]
    end = next((n for n, w in enumerate(words) if w.startswith('-') or '=' not in w), len(words))
    return [w.replace('=', ':=', 1) for w in words[:end]]


def layout_path() -> Path:
    """The shipped Foxglove layout (``config/foxglove/ehs_layout.json``)."""
    from ehs_runtime.config import config_path

    return config_path('ehs_bringup', 'foxglove/ehs_layout.json')
