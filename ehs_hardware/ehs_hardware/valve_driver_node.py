# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The hardware actuator as a ROS node: :class:`~ehs_hardware.actuator.Actuator`
(the contract of docs/topic_contract.md and the rig safety of docs/hardware.md §5) over
:class:`~ehs_hardware.board_backend.BoardBackend`.

Node ``valve_driver`` in ``/ehs``; disarmed at start, armed only by ``valve/arm``.
``safe_state()`` (every exit path of ``run_nodes``) stops the reader, sends a disarmed 0 V
command three times, publishes the ``valve/applied`` until a period ends with the board
reporting the amplifier disabled, releases the board and closes the link; the process then
waits for every
reader's acknowledgement (``run_nodes``; the node takes SIGINT/SIGTERM itself, so its
context is up); the board's
watchdog covers SIGKILL. ``dry_run: true``
prints the SI readings, link quality and calibration at 1 Hz and refuses to arm.

The driver claims the board with the rig key of ``key_file`` (protocol version 2,
docs/hardware.md §1.10); a board owned by another driver makes it exit 2 with one line
(``board … is owned by …``), at the start or whenever a later claim is refused so. The
board's refused claims and dropped unauthenticated datagrams are a diagnostics WARN naming
the intruder's address. ``insecure: true`` speaks the unauthenticated version 1 instead
(logged as a warning).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from rclpy.node import Node

from ehs_hardware.actuator import Actuator
from ehs_hardware.board.calibration import load_calibration
from ehs_hardware.board.keys import load_key
from ehs_hardware.board.link import BoardOwnedError
from ehs_hardware.board.settings import BoardSettings, load_board_settings, parse_board_address
from ehs_hardware.board_backend import BoardBackend
from ehs_hardware.direct_source import ActuatorSource
from ehs_hardware.safety import SafetyLimits
from ehs_runtime.config import config_path
from ehs_runtime.errors import ParameterError
from ehs_runtime.lifecycle import run_nodes
from ehs_runtime.node_help import HelpRow
from ehs_runtime.node_parameters import NodeParameters, Settings
from ehs_runtime.params import FieldError, Params, param, period_param
from ehs_runtime.spinner import steady_clock
from ehs_runtime.timebase import NS_PER_S

__all__ = ['ValveDriverNode', 'ValveDriverSettings', 'main']


@dataclass(frozen=True)
class ValveDriverSettings(Params):
    """What the valve driver needs besides the safety limits (docs/hardware.md §5)."""

    what: ClassVar[str] = 'valve driver'

    board: str = param(
        '', "board address 'udp://HOST:PORT'; '' = board.host and board.port of board_config"
    )
    board_config: str = param(
        '', "board.yaml (address, dac_update, calibration); '' = the installed one"
    )
    period: float = period_param("control period T (the board's sample period)")
    valve_limit: float = param(
        math.inf,
        'saturation of the valve command; mandatory and finite with hardware',
        unit='V',
        gt=0.0,
        le=math.inf,
    )
    dry_run: bool = param(
        False, 'connect, print SI readings, link quality and calibration at 1 Hz, never arm'
    )
    key_file: str = param(
        '', "the rig's key file (protocol version 2); mandatory unless insecure is true"
    )
    insecure: bool = param(
        False, 'speak the unauthenticated protocol version 1 (a board started with --insecure)'
    )

    def validate(self) -> None:
        if not math.isfinite(self.valve_limit):
            raise FieldError(
                'valve_limit',
                'must be set to a finite value in (0, inf) V with hardware '
                '(e.g. -p valve_limit:=1.0)',
                self.valve_limit,
            )


SETTINGS = Settings(ValveDriverSettings)
LIMITS = Settings(SafetyLimits)
#: How often the node checks whether the board refused a later claim for another owner [s].
_OWNER_CHECK_PERIOD = 0.05


def rig_key(s: ValveDriverSettings) -> bytes | None:
    """The key of ``key_file`` (None with ``insecure``); a one-line error otherwise."""
    if s.insecure:
        if s.key_file:
            raise ParameterError("parameter 'insecure': true excludes a key_file; give one")
        return None
    if not s.key_file:
        raise ParameterError(
            "parameter 'key_file' must name the rig's key file (docs/hardware.md section "
            '1.10), or insecure: true for an unauthenticated version-1 board'
        )
    return load_key(s.key_file)


class ValveDriverNode(Node):
    """Drive the I/O board's valve from ``valve/command``; publish its sensors."""

    #: Every parameter ``__init__`` declares, in order (``--help`` lists the same).
    PARAMETERS = NodeParameters(SETTINGS, LIMITS)

    @classmethod
    def parameter_help(cls) -> list[HelpRow]:
        """What ``__init__`` declares, for ``--help`` (no node is created)."""
        return cls.PARAMETERS.help()

    def __init__(self, direct: bool = False) -> None:
        """``direct``: no reader thread; the composed process's loop reads the board through
        :attr:`direct_source` (:class:`~ehs_runtime.direct_loop.DirectLoop`)."""
        super().__init__('valve_driver')
        declared = self.PARAMETERS.declare(self)
        self.settings = s = declared[SETTINGS]
        self.limits = declared[LIMITS]
        cfg = Path(s.board_config) if s.board_config else config_path('ehs_hardware', 'board.yaml')
        board = load_board_settings(cfg)
        if s.board:
            host, port = parse_board_address(s.board)
            board = BoardSettings(
                host, port, board.dac_update, board.watchdog_ms, board.max_command_age
            )
        self.board_settings = board
        self.calibration = load_calibration(cfg)
        key = rig_key(s)
        self.backend = BoardBackend(
            board,
            self.calibration,
            valve_limit=s.valve_limit,
            period=s.period,
            key=key,
            silence_timeout=self.limits.max_sensor_age,  # link loss: no frame for this long
        )
        self.exit_code: int | None = None
        self.actuator = Actuator(
            self,
            self.backend,
            self.limits,
            task='valve driver',
            arm_blocker='dry run: never arms' if s.dry_run else '',
            health_prefix='board_',
            extra_values=lambda: {'dry_run': s.dry_run},
            driven=direct,
        )
        #: What a direct loop reads (None: the actuator's own reader thread reads).
        self.direct_source = ActuatorSource(self.actuator) if direct else None
        if s.dry_run:
            self._dry_timer = self.create_timer(1.0, self._print_dry_run, clock=steady_clock())
        if s.insecure:
            self.get_logger().warning(
                'insecure: true: protocol version 1, nothing authenticated: any host that '
                'reaches the board can send it commands'
            )
        self.actuator.start()  # claims the board: BoardOwnedError (exit 2) when another owns it
        self._owner_timer = self.create_timer(
            _OWNER_CHECK_PERIOD, self._check_owner, clock=steady_clock()
        )
        c = self.calibration
        self.get_logger().info(
            f'valve driver on udp {board.host}:{board.port} '
            f'(protocol {"v1, insecure" if key is None else "v2"}): T = {s.period} s, '
            f'dac_update {board.dac_update.value}, valve limit {s.valve_limit} V, watchdog '
            f'{self.limits.watchdog_timeout} s (board {board.watchdog_ms} ms), null offset '
            f'{c.valve.null_offset} V; {"DRY RUN (never arms)" if s.dry_run else "disarmed"}'
        )
        if s.dry_run:
            print(f'valve_driver: dry run, calibration {c}', flush=True)

    def safe_state(self) -> None:
        """0 V and amplifier disabled (every exit path): :meth:`Actuator.safe_state`."""
        self.actuator.safe_state()

    def _check_owner(self) -> None:
        """Exit 2 with one line once the board refused a claim for another owner."""
        message = self.backend.owned()
        if message is not None and self.exit_code is None:
            print(f'valve_driver: {message}', file=sys.stderr, flush=True)
            self.exit_code = 2

    def _print_dry_run(self) -> None:
        r = self.actuator.newest
        health = self.backend.health()
        link = ', '.join(
            f'{k} {health.values[k]}'
            for k in (
                'frames',
                'lost',
                'duplicates',
                'reordered',
                'rejected_crc',
                'rejected_mac',
                'reboots',
            )
            if k in health.values
        )
        if r is None:
            print(f'valve_driver: dry run: no sensor frame yet; link: {link}', flush=True)
            return
        a = r.applied
        print(
            f'valve_driver: dry run: seq {r.seq} t {r.time_ns / NS_PER_S:.6f} s '
            f'theta {r.theta:.6f} rad p_a {r.p_a:.1f} Pa p_b {r.p_b:.1f} Pa '
            f'u_applied {a.u:.4f} V amp {"on" if a.amplifier_enabled else "off"} '
            f'estop {"PRESSED" if r.estop else "clear"} faults {",".join(r.faults) or "none"}; '
            f'link: {link}, {health.message}; calibration: {self.calibration}',
            flush=True,
        )


def main(args: list[str] | None = None) -> int:
    """Entry point ``valve_driver_node``: drive the I/O board until stopped."""
    return run_nodes(
        [('valve_driver', ValveDriverNode)],
        args,
        label='valve_driver',
        own_signals=True,
        start_errors=(BoardOwnedError,),
    )


if __name__ == '__main__':
    raise SystemExit(main())
