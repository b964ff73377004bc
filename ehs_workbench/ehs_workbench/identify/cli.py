# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""``ehs_identify``: a rig's model from its recorded runs (docs/identification.md)."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence

from ehs_runtime.config import load_model
from ehs_runtime.errors import EhsError
from ehs_runtime.version import add_no_progress_argument, add_version_argument, pipe_safe
from ehs_workbench.bag.errors import BagError
from ehs_workbench.bag.reader import find_bags
from ehs_workbench.identify.run import DEFAULT_FREE, DEFAULT_SEGMENT, identify
from ehs_workbench.identify.simulate import FIT_NAMES, public_name

__all__ = ['main']

#: What ``--free`` may name (the spool's lag as its bandwidth [Hz], as a user gives it).
_FREEABLE = tuple(public_name(n) for n in FIT_NAMES)
#: What ``--fix`` may set: those and the datasheet's.
_FIXABLE = (*_FREEABLE, 'Dm', 'Ps', 'friction_gain')

EPILOG = (
    'exit status: 0 the model was written (a parameter the data does not determine is flagged '
    'not identifiable and keeps its nominal value); 2 bad input: an option, a bag that cannot '
    'be read, a bag without the encoder, both pressures and the applied valve input, without '
    'excitation, or too short for 4 segments'
)


def _log(message: str) -> None:
    print(f'[ehs_identify] {message}', file=sys.stderr, flush=True)


def _fix(items: Sequence[str]) -> dict[str, float]:
    out = {}
    for item in items:
        name, sep, raw = item.partition('=')
        if not sep or name not in _FIXABLE:
            raise EhsError(f'--fix takes NAME=VALUE with NAME one of {", ".join(_FIXABLE)}')
        try:
            value = float(raw)
        except ValueError:
            raise EhsError(f'--fix {name}: {raw!r} is not a number') from None
        if not math.isfinite(value):
            raise EhsError(f'--fix {name}: {raw!r} is not finite')
        out[name] = value
    return out


def _free(raw: str | None) -> tuple[str, ...]:
    if raw is None:
        return DEFAULT_FREE
    names = tuple(n.strip() for n in raw.split(',') if n.strip())
    unknown = [n for n in names if n not in _FREEABLE]
    if unknown or not names:
        raise EhsError(f'--free takes names among {", ".join(_FREEABLE)}, got {raw!r}')
    return names


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='ehs_identify',
        description="Identify the actuator's model (J, B, Af, beta_e, kt, Ct, the valve null "
        "offset and the spool's bandwidth; Dm, Ps, Vt from the datasheet) from bags of the "
        'identify experiment: a segmented output-error fit driven by the recorded applied '
        'valve input, with 95 % intervals and the parameters the data does not determine '
        'flagged.',
        epilog=EPILOG,
    )
    add_version_argument(parser, 'ehs_workbench')
    parser.add_argument('bags', nargs='+', metavar='BAG', help='bags (or folders of bags)')
    parser.add_argument('--out', required=True, metavar='MODEL.yaml', help='the model to write')
    parser.add_argument('--json', metavar='REPORT.json', help='write the report as JSON')
    parser.add_argument('--plots', metavar='DIR', help='draw the fit figures into this folder')
    parser.add_argument(
        '--fix',
        action='append',
        default=[],
        metavar='NAME=VALUE',
        help=f'hold a quantity at a value (repeatable; {", ".join(_FIXABLE)})',
    )
    parser.add_argument(
        '--free',
        metavar='NAMES',
        help='comma-separated quantities to fit (default: '
        f'{",".join(map(public_name, DEFAULT_FREE))})',
    )
    parser.add_argument(
        '--validate',
        nargs='+',
        default=[],
        metavar='BAG',
        help='bags to judge the identified and the nominal model on (not fitted)',
    )
    parser.add_argument(
        '--model',
        metavar='FILE',
        help='the nominal model to start from and to compare with (default: model.yaml)',
    )
    parser.add_argument(
        '--segment',
        type=float,
        default=DEFAULT_SEGMENT,
        metavar='S',
        help=f'segment length [s] (default {DEFAULT_SEGMENT:g})',
    )
    add_no_progress_argument(parser)
    return parser


@pipe_safe
def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if not (math.isfinite(args.segment) and args.segment > 0):
        parser.error(f'--segment must be a positive number of seconds, got {args.segment}')
    try:
        fix, free = _fix(args.fix), _free(args.free)
        nominal = load_model(args.model)
        bags = find_bags(args.bags)
        validate = find_bags(args.validate) if args.validate else []
        ident = identify(
            bags,
            nominal,
            fix=fix,
            free=free,
            validate=validate,
            segment=args.segment,
            log=None if args.no_progress else _log,
        )
    except (BagError, EhsError) as exc:
        print(f'ehs_identify: error: {exc}', file=sys.stderr)
        return 2
    from ehs_workbench.identify.report import format_table, write_model, write_report

    print(format_table(ident))
    write_model(ident, args.out)
    if not args.no_progress:
        _log(f'wrote {args.out} ({ident.wall_s:.1f} s)')
    if args.json:
        write_report(ident, args.json)
    if args.plots:
        from ehs_workbench.identify.plots import plot_identification

        files = plot_identification(ident, args.plots)
        if not args.no_progress:
            _log(f'drew {len(files)} figure files in {args.plots}')
    lost = [public_name(n) for n in ident.free if not ident.intervals[n].identifiable]
    if lost:
        print(
            f'ehs_identify: warning: not identifiable from these bags: {", ".join(lost)} '
            '(nominal values kept; docs/identification.md §4)',
            file=sys.stderr,
        )
    return 0


if __name__ == '__main__':
    sys.exit(main())
