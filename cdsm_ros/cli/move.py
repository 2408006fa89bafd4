"""``cdsm move``: motor angles, cable lengths or a tip target, and wait until it is reached."""

from __future__ import annotations

import argparse
import math
import sys
from typing import List

from cdsm_ros.cli.common import finite_float, UNITS
from cdsm_ros.cli.suite_common import add_namespace_argument, add_timeout_argument
from cdsm_ros.cli.suite_common import check_timeout, client, EXIT_CODES, NO_ANSWER
from cdsm_ros.cli.suite_common import no_answer, refused

#: Default tolerances: rad for angles, m for lengths.
ANGLE_TOLERANCE = 1e-3
LENGTH_TOLERANCE = 1e-5
#: Default frame of ``--tip``: the default ``base_frame``.
TIP_FRAME = 'cdsm_base'


def add_parser(sub) -> None:
    """Register ``move``."""
    p = sub.add_parser(
        'move', help='command motor angles, cable lengths or a tip position once and wait '
                     'until reached',
        description='Publish one target on motor_commands (--angles, rad) or '
                    'cable_length_commands (--lengths, m or mm), then wait until motor_states '
                    '/ cable_lengths show every value within --tolerance and the actuator '
                    'shows the command accepted (its /diagnostics), or until it refuses it '
                    '(outside the limits, drives disabled, ...: the reason on stderr). Values '
                    "are in the actuator's motor order (actuation.node_ids). --tip X Y Z "
                    "publishes a tip target on tip_target (in --frame) for the suite's "
                    'tip_controller and waits until its status says reached (its tolerance '
                    'parameter, or --tolerance on tip_target_error) or until it refuses the '
                    'target (unreachable: the nearest reachable tip; the reason on stderr). '
                    'Needs a running suite, enabled (cdsm enable); no ros2 needed.',
        epilog=f'{EXIT_CODES}; 3 also when the target is not reached within --timeout.')
    group = p.add_mutually_exclusive_group(required=True)
    group.add_argument('--angles', nargs='+', metavar='A', help='motor angles [rad]')
    group.add_argument('--lengths', nargs='+', metavar='L',
                       help='cable lengths, in --units')
    group.add_argument('--tip', nargs=3, metavar=('X', 'Y', 'Z'),
                       help='tip position in --frame, in --units')
    p.add_argument('--units', choices=sorted(UNITS), default='m',
                   help='unit of --lengths / --tip and of their --tolerance (default: m); '
                        'angles are always radians')
    p.add_argument('--frame', default=TIP_FRAME,
                   help=f'frame id of --tip: the base frame (default: {TIP_FRAME})')
    p.add_argument('--tolerance', type=finite_float, metavar='X',
                   help=f'largest difference that counts as reached, per value (default: '
                        f'{ANGLE_TOLERANCE:g} rad, {LENGTH_TOLERANCE:g} m)')
    add_namespace_argument(p)
    add_timeout_argument(p, 10.0, 'longest wait for the actuator and for the target')
    p.set_defaults(run=run)


def _values(texts: List[str], symbol: str, what: str) -> List[float]:
    values = []
    for i, text in enumerate(texts):
        try:
            value = float(text)
        except ValueError:
            raise ValueError(f'{what} {symbol}{i + 1} = {text!r} is not a number') from None
        if not math.isfinite(value):
            raise ValueError(f'{what} {symbol}{i + 1} = {text!r} is not a finite number')
        values.append(value)
    return values


def run(args: argparse.Namespace) -> int:
    """Move; 0 reached, 1 refused, 3 no actuator or not reached in time."""
    check_timeout(args.timeout)
    if args.tip is not None:
        return _run_tip(args)
    if args.angles is not None:
        if args.units != 'm':
            raise ValueError(f'--units {args.units} applies to --lengths: angles are always '
                             'radians')
        kind, unit, scale = 'angles', 'rad', 1.0
        values = _values(args.angles, 'A', 'angle')
        tolerance = ANGLE_TOLERANCE if args.tolerance is None else args.tolerance
    else:
        kind, unit, scale = 'lengths', args.units, UNITS[args.units]
        values = _values(args.lengths, 'L', 'cable length')
        tolerance = LENGTH_TOLERANCE / scale if args.tolerance is None else args.tolerance
    if not tolerance > 0:
        raise ValueError(f'--tolerance {tolerance:g} is not allowed: it must be more than 0')
    with client(args.namespace) as suite:
        try:
            result = suite.move(kind, [v * scale for v in values], tolerance * scale,
                                args.timeout)
        except TimeoutError as exc:
            return no_answer(args.command, exc)
    measured = ' '.join(f'{n}={m / scale:.6g}' for n, m in zip(result.names, result.measured))
    if result.outcome == 'reached':
        print(f'reached in {result.elapsed:.2f} s: {measured} {unit} (tolerance '
              f'{tolerance:g} {unit})')
        return 0
    if result.outcome == 'refused':
        return refused(args.command, result.reason)
    target = ' '.join(f'{v:g}' for v in values)
    print(f'cdsm move: error: target not reached within {args.timeout:g} s: measured '
          f'{measured} {unit}, target {target} {unit}, tolerance {tolerance:g} {unit}',
          file=sys.stderr)
    return NO_ANSWER


def _run_tip(args: argparse.Namespace) -> int:
    """Move the tip; 0 reached, 1 refused, 3 no tip controller or not reached in time."""
    unit, scale = args.units, UNITS[args.units]
    values = _values(args.tip, 'X', 'tip coordinate')
    if args.tolerance is not None and not args.tolerance > 0:
        raise ValueError(f'--tolerance {args.tolerance:g} is not allowed: it must be more '
                         'than 0')
    tolerance = None if args.tolerance is None else args.tolerance * scale
    with client(args.namespace) as suite:
        try:
            result = suite.move_tip([v * scale for v in values], args.frame, args.timeout,
                                    tolerance)
        except TimeoutError as exc:
            return no_answer(args.command, exc)
    tip = ' '.join(f'{n}={m / scale:.6g}' for n, m in zip(result.names, result.measured))
    if result.outcome == 'reached':
        print(f'reached in {result.elapsed:.2f} s: tip {tip} {unit}')
        return 0
    if result.outcome == 'refused':
        return refused(args.command, result.reason)
    target = ' '.join(f'{v:g}' for v in values)
    print(f'cdsm move: error: tip target not reached within {args.timeout:g} s: tip {tip} '
          f'{unit}, target {target} {unit}', file=sys.stderr)
    return NO_ANSWER
