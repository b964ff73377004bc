# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""``ehs_board_emulator``: the I/O board as a separate process, over real UDP.

The command line of :class:`~ehs_plant.emulator.board.EmulatedBoard`: it builds the board
from the board YAML, a scenario (period, plant, disturbance, true model), the nominal model and
the flags, binds the UDP socket and runs the board. On SIGINT/SIGTERM or after ``--duration``
it writes the per-sample record (``--record``: ``.npz`` or ``.csv``; sensor→command latency of
every sample, applied DAC, status) and exits 0. Bad arguments: one line on stderr, exit 2.

The board speaks protocol version 2 under the rig key of ``--key-file`` (a missing file, or
one that group or others may access, is exit 2; ``--key-file PATH --new-key`` writes a fresh
key and exits); ``--insecure`` speaks the unauthenticated version 1 instead, with a warning.

Usage::

    ehs_board_emulator --key-file rig.key --new-key
    ehs_board_emulator --port 0 --key-file rig.key --scenario case1 --record run.npz
"""

from __future__ import annotations

import argparse
import math
import signal
import socket
import sys
from collections.abc import Sequence
from dataclasses import fields, replace
from pathlib import Path
from typing import Any, NoReturn

from ehs_hardware.board.calibration import load_calibration
from ehs_hardware.board.keys import load_key, write_new_key
from ehs_hardware.board.settings import BoardSettings, DacUpdate, load_board_settings
from ehs_plant.defaults import load_plant_defaults
from ehs_plant.emulator.board import EmulatedBoard, Plant
from ehs_plant.emulator.faults import FaultPlan, load_fault_plan
from ehs_plant.simulator import (
    Disturbance,
    PlantConfig,
    PlantSimulator,
    ValveTruth,
    split_true_model,
)
from ehs_runtime.config import config_dir, load_model, load_yaml, section
from ehs_runtime.errors import ConfigError, EhsError
from ehs_runtime.params import field_specs
from ehs_runtime.timebase import period_ns
from ehs_runtime.version import package_version, pipe_safe

__all__ = ['main']

_NAME = 'ehs_board_emulator'


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        print(f'{_NAME}: error: {message}', file=sys.stderr)
        raise SystemExit(2)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog=_NAME,
        description=__doc__.split('\n\n')[0],
        epilog='exit status: 0 stopped (SIGINT, SIGTERM, --duration) with the record written, '
        'or the --new-key written; 2 bad input (an option, the board YAML, the scenario, a '
        'missing or group-readable key file)',
    )
    version = f'%(prog)s {package_version("ehs_plant")}'
    p.add_argument('--version', action='version', version=version)
    p.add_argument('--host', help='address to bind (default: board.host of the config)')
    p.add_argument('--port', type=int, help='UDP port (0: a free one, printed on stdout)')
    p.add_argument('--config', help='board YAML (default: the installed board.yaml)')
    p.add_argument(
        '--key-file',
        metavar='PATH',
        help="the rig's key file: protocol version 2, every frame authenticated "
        '(docs/hardware.md section 1.10)',
    )
    p.add_argument(
        '--new-key',
        action='store_true',
        help='write a fresh random key to --key-file (mode 0600; never over an existing '
        'file) and exit',
    )
    p.add_argument(
        '--insecure',
        action='store_true',
        help='speak the unauthenticated protocol version 1 instead: any host that reaches '
        'the port can command the board',
    )
    p.add_argument('--scenario', help='scenario name or YAML: period, plant, disturbance')
    p.add_argument('--model', help='nominal model YAML (default: the installed model.yaml)')
    p.add_argument(
        '--true',
        action='append',
        default=[],
        metavar='NAME=VALUE',
        help='true-plant deviation of a model parameter (repeatable)',
    )
    p.add_argument('--period', type=float, help='sample period T [s] (overrides the scenario)')
    p.add_argument(
        '--dac-update',
        choices=[m.value for m in DacUpdate],
        help='immediate: the DAC is written when a command arrives; next_tick: at the next '
        'sample (default: board.dac_update of the config)',
    )
    p.add_argument('--watchdog-ms', type=float, help='board watchdog [ms]')
    p.add_argument(
        '--max-command-age', type=int, help='a command must answer one of the last N+1 samples'
    )
    p.add_argument(
        '--null-offset',
        type=float,
        help="true valve null offset [V] at the DAC (default: the calibration's plus the "
        "scenario's true_model.valve_null_offset)",
    )
    p.add_argument('--no-disturbance', action='store_true', help='switch eq-60 off')
    p.add_argument(
        '--load-at-engage',
        action='store_true',
        help='hold the eq-60 disturbance off until the board is armed with a command other '
        'than 0 V (the engagement), and run its clock from 0 there',
    )
    p.add_argument('--theta0', type=float, default=0.0, help='initial angle, at rest [rad]')
    p.add_argument('--duration', type=float, default=0.0, help='run length [s]; 0 = forever')
    p.add_argument('--record', help='write the per-sample record here on exit (.npz|.csv)')
    p.add_argument(
        '--spin-us',
        type=float,
        default=0.0,
        help='poll, awake, for this long [µs] before each tick instead of sleeping up to it (a '
        "board's timer is on time; a process woken from sleep is late by tens of µs on a "
        'busy or virtual machine); costs that much CPU per period (default 0)',
    )
    p.add_argument('--faults', help='fault YAML (flags below override it)')
    for name, kind, spec in field_specs(FaultPlan):
        unit = f' [{spec.unit}]'.replace('%', '%%') if spec.unit else ''  # argparse %-formats
        p.add_argument(
            f'--{name.replace("_", "-")}',
            type=kind,
            dest=f'fault_{name}',
            help=f'fault injection: {spec.description}{unit} (docs/hardware.md section 2)',
        )
    return p


def _scenario_sections(name: str) -> dict[str, Any]:
    path = Path(name)
    if path.suffix not in ('.yaml', '.yml'):
        path = config_dir('ehs_workbench') / 'scenarios' / f'{name}.yaml'
    if not path.is_file():
        raise ConfigError(f'scenario {name!r} not found')
    return section(load_yaml(path), 'scenario', path)


def _rig_key(args: argparse.Namespace) -> bytes | None:
    """The rig key of ``--key-file``, or None with ``--insecure``."""
    if args.insecure:
        if args.key_file:
            raise ConfigError('--insecure excludes --key-file: give one of them')
        return None
    if not args.key_file:
        raise ConfigError(
            'needs --key-file PATH, the rig key (--key-file PATH --new-key makes one), '
            'or --insecure for the unauthenticated protocol version 1'
        )
    return load_key(args.key_file)


def _build(args: argparse.Namespace) -> tuple[EmulatedBoard, float]:
    base = load_board_settings(args.config)
    values: dict[str, Any] = {f.name: getattr(base, f.name) for f in fields(base)}
    values['dac_update'] = base.dac_update.value
    for key in ('host', 'port', 'dac_update', 'watchdog_ms', 'max_command_age'):
        if getattr(args, key) is not None:
            values[key] = getattr(args, key)
    settings = BoardSettings.from_mapping(values, 'arguments')
    calibration = load_calibration(args.config)
    defaults = load_plant_defaults('realtime')
    plant_cfg, dist_cfg = defaults['plant'], defaults['disturbance']
    period_s = float(defaults['node']['period'])
    true_model: dict[str, Any] = {}
    if args.scenario:
        scen = _scenario_sections(args.scenario)
        plant_cfg.update(section(scen, 'plant'))
        dist_cfg = section(scen, 'disturbance')  # as a scenario: absent = off
        period_s = float(scen.get('period', period_s))
        true_model = section(scen, 'true_model')
    for item in args.true:
        name, sep, value = item.partition('=')
        try:
            true_model[name] = float(value)
        except ValueError:
            sep = ''
        if not sep:
            raise ConfigError(f'--true expects NAME=VALUE, got {item!r}')
    if args.period is not None:
        period_s = args.period
    if args.no_disturbance:
        dist_cfg = {**dist_cfg, 'enabled': False}
    try:
        period = period_ns(period_s)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if period % 1000:
        raise ConfigError(f'period {period_s} s is not a whole number of microseconds')
    true_model, valve_values = split_true_model(true_model)
    valve = ValveTruth.from_mapping(valve_values)
    params = load_model(args.model).with_overrides(true_model)
    sim = PlantSimulator(
        params,
        Disturbance.from_mapping(dist_cfg),
        PlantConfig.from_mapping(plant_cfg),
        replace(valve, null_offset=0.0),  # the spool; the board applies the null below
    )
    sim.reset((args.theta0, 0.0, 0.0))
    # the scenario's null offset is the spool's centre in the controller's volts, as on the
    # simulated plant: the driver adds the calibration's null offset before the DAC
    null = calibration.valve.null_offset + valve.null_offset
    if args.null_offset is not None:
        null = args.null_offset
    if not math.isfinite(null):
        raise ConfigError(f'--null-offset must be finite, got {null}')
    fault_flags = {
        name: getattr(args, f'fault_{name}')
        for name, _kind, _spec in field_specs(FaultPlan)
        if getattr(args, f'fault_{name}') is not None
    }
    faults = (
        load_fault_plan(args.faults, fault_flags)
        if args.faults
        else FaultPlan.from_mapping(fault_flags)
    )
    if not (math.isfinite(args.duration) and args.duration >= 0.0):
        raise ConfigError(f'--duration must be >= 0, got {args.duration}')
    if not (math.isfinite(args.spin_us) and 0.0 <= args.spin_us * 1e3 < period):
        raise ConfigError(f'--spin-us must be >= 0 and below the period, got {args.spin_us:g}')
    rig_key = _rig_key(args)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((settings.host, settings.port))
    except OSError as exc:
        sock.close()
        raise ConfigError(f'cannot bind udp {settings.host}:{settings.port}: {exc}') from None
    sock.setblocking(False)
    board = EmulatedBoard(
        sock,
        settings,
        calibration,
        Plant(sim, null),
        period,
        faults,
        args.load_at_engage,
        rig_key,
        spin_ns=round(args.spin_us * 1e3),
    )
    board.record.keep = bool(args.record)  # no --record: keep no per-sample rows
    return board, args.duration


def _new_key(args: argparse.Namespace) -> int:
    """``--new-key``: a fresh key in the new file ``--key-file``."""
    if not args.key_file:
        raise ConfigError('--new-key needs --key-file PATH (the file to write)')
    path = write_new_key(args.key_file)
    print(f'{_NAME}: wrote a new rig key to {path} (mode 0600)', flush=True)
    return 0


@pipe_safe
def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.new_key:
            return _new_key(args)
        board, duration = _build(args)
    except (EhsError, ValueError, TypeError) as exc:
        print(f'{_NAME}: error: {exc}', file=sys.stderr)
        return 2

    def _stop(_signum: int, _frame: object) -> None:
        board.stop = True

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    host, port = board.sock.getsockname()
    s = board.settings
    insecure = board.owners.rig is None
    if insecure:
        print(
            f'{_NAME}: warning: --insecure: protocol version 1, nothing authenticated: any '
            f'host that reaches udp {host}:{port} can command the board',
            file=sys.stderr,
            flush=True,
        )
    print(
        f'{_NAME}: listening on udp {host}:{port} period_s={board.period / 1e9} '
        f'dac_update={s.dac_update.value} watchdog_ms={s.watchdog_ms} '
        f'protocol={"1-insecure" if insecure else "2"}',
        flush=True,
    )
    try:
        board.run(duration)
    finally:
        board.sock.close()
        summary = board.summary()
        if args.record:
            board.record.write(Path(args.record), summary)
        print(
            f'{_NAME}: stopped: '
            + ' '.join(f'{k}={v:g}' for k, v in summary.items() if v == v and v),
            file=sys.stderr,
            flush=True,
        )
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
