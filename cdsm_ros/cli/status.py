"""``cdsm status``: one screen of the running suite (motors, bus, safety, tip), without ros2.

The actuator's statuses arrive typed (:mod:`cdsm_ros.actuator_status`), its lifecycle state
from its ``~/get_state`` service.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import List, Optional, TYPE_CHECKING

from cdsm_ros.cli.suite_common import add_namespace_argument, add_timeout_argument
from cdsm_ros.cli.suite_common import check_timeout, client, NO_ANSWER, START_HINT

if TYPE_CHECKING:      # imported where used: the types pull in the actuation library
    from cdsm_ros.actuator_status import LifecycleState


def add_parser(sub) -> None:
    """Register ``status``."""
    p = sub.add_parser(
        'status', help='the running suite on one screen: motors, bus, safety, tip',
        description="Read the actuator's lifecycle state (~/get_state) and /diagnostics "
                    "(each motor's state, error, heartbeat and encoder ages and position; the "
                    "CAN bus load and counters; the robot's safety state and reason) and "
                    'tip_pose, and print them on one screen. Needs a running suite (make run, '
                    'cdsm run); no ros2 needed.',
        epilog='exit status: 0 printed, 2 bad input, 3 no /diagnostics from the actuator '
               'within --timeout, 130 Ctrl-C. The tip is left out (and said so) when none '
               'arrives: no tip is computed while a drive is in doubt.')
    add_namespace_argument(p)
    add_timeout_argument(p, 5.0, 'longest wait for the diagnostics (published every '
                                 'actuation.diagnostics_period, 1 s by default)')
    p.set_defaults(run=run)


def _num(value: Optional[float], fmt: str, unit: str = '') -> str:
    if value is None:
        return '?'
    if math.isinf(value):
        return 'never'
    return f'{value:{fmt}}{unit}'


def _text(value) -> str:
    return '?' if value is None else str(value)


def _hex(value: Optional[int]) -> str:
    return '?' if value is None else f'0x{value:08X}'


def lifecycle_line(status, lifecycle: Optional[LifecycleState]) -> str:
    """Return the lifecycle line: the state ``~/get_state`` gave, else /diagnostics' one."""
    from cdsm_ros.actuator_status import LifecycleState
    diag = status.lifecycle
    state = lifecycle or (diag.state if diag is not None else None)
    if state is None:
        return 'lifecycle: ? (~/get_state did not answer, no lifecycle status)'
    if state is LifecycleState.ACTIVE:
        line = 'lifecycle: active'
    elif diag is not None and diag.state is state:
        line = f'lifecycle: {diag.message}'       # what the state means, and what to do
    else:
        line = f'lifecycle: {state}'
    return line + ('' if lifecycle else ' (from /diagnostics: ~/get_state did not answer)')


def format_status(status, tip, lifecycle: Optional[LifecycleState] = None) -> List[str]:
    """Return the lines of ``cdsm status`` for an ActuatorStatus and a TipPose (or None).

    ``lifecycle`` is the actuator's answer to ``~/get_state`` (None: none came).
    """
    lines = []
    safety, bus = status.safety, status.bus
    if safety is None:
        lines.append(f'actuator {status.actuator}: no safety status')
    else:
        state = '?' if safety.state is None else safety.state.value
        why = f': {safety.reason}' if safety.reason else ''
        lines.append(f'actuator {status.actuator}: safety {state.upper()}{why} '
                     f'[{_text(safety.level)}]')
    lines.append(lifecycle_line(status, lifecycle))
    header = ('motor', 'node', 'level', 'state', 'error', 'heartbeat', 'encoder',
              'position', 'message')
    rows = [header] + [(
        m.name, _text(m.node_id), _text(m.level), _text(m.axis_state), _hex(m.axis_error),
        _num(m.heartbeat_age_s, '.3f', ' s'), _num(m.encoder_age_s, '.3f', ' s'),
        _num(m.position_rad, '.6f', ' rad'), m.message) for m in status.motors]
    widths = [max(len(r[i]) for r in rows) for i in range(len(header) - 1)]
    for r in rows:
        lines.append('  '.join(c.ljust(w) for c, w in zip(r, widths)) + '  ' + r[-1])
    if bus is None:
        lines.append('can bus: no status')
    else:
        load = _num(None if bus.load_fraction is None else bus.load_fraction * 100, '.2f',
                    ' %')
        rate = f' of {bus.bitrate / 1000:g} kbit/s' if bus.bitrate else ''
        enabled = {True: 'enabled', False: 'disabled', None: '?'}[bus.enabled]
        lines.append(f'can bus {bus.hardware_id}: load {load}{rate}, '
                     f'{_text(bus.send_failures)} send failures, '
                     f'{_text(bus.refused_commands)} refused commands, drives {enabled} '
                     f'[{_text(bus.level)}: {bus.message}]')
    if safety is not None:
        p99 = safety.control_period_p99_s
        lines.append('control loop period p99: '
                     + _num(None if p99 is None else p99 * 1e3, '.2f', ' ms'))
    if tip is None:
        lines.append('tip: no tip_pose received (is the kinematics node running? no tip is '
                     'computed while a drive is in doubt)')
    else:
        x, y, z = tip.position
        lines.append(f'tip in {tip.frame_id}: x={x * 1e3:.2f} y={y * 1e3:.2f} '
                     f'z={z * 1e3:.2f} mm  (x={x:.6f} y={y:.6f} z={z:.6f} m)')
    return lines


def run(args: argparse.Namespace) -> int:
    """Print the suite's status; 0 printed, 3 no diagnostics from the actuator."""
    check_timeout(args.timeout)
    with client(args.namespace) as suite:
        snap = suite.snapshot(args.timeout)
        status, tip, others, lifecycle = snap.status, snap.tip, snap.others, snap.lifecycle
        if status is None:
            what = suite.no_diagnostics(args.timeout, others)
            if tip is not None:
                what += ' (tip_pose arrives: the kinematics node runs)'
            print(f'cdsm status: error: {what}: {START_HINT}', file=sys.stderr)
            return NO_ANSWER
    print('\n'.join(format_status(status, tip, lifecycle)))
    return 0
