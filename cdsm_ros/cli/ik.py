"""``cdsm ik``: a tip target -> cable lengths and motor angles inside the limits, as JSON.

The solve is :func:`cdsm_ros.tip_ik.solve_tip` (the robot as built: the spool mapping's
cable length range is the box); ``sections`` and ``tip`` are the forward model of the cable
lengths found, exactly as ``cdsm fk`` prints them. Exit status: 0 reached, 3 unreachable
(the JSON then says how near the robot gets and what binds), 2 bad input.
"""

from __future__ import annotations

import argparse
import math
from typing import Any, Dict, List, Optional

import numpy as np

from cdsm_ros.cli.common import add_params_argument, parse_numbers, print_json, read_params
from cdsm_ros.cli.common import UNITS
from cdsm_ros.cli.fk import sections_json, tip_json
from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.tip_ik import solve_tip

#: Exit status of a target the robot cannot reach (the JSON is printed all the same).
UNREACHABLE = 3
#: Solver budget of one ``cdsm ik``: the restarts bind before the time does, so the answer
#: does not depend on the machine's speed (a miss takes about 0.1 s here).
SOLVER_OPTIONS = {'max_restarts': 10, 'time_limit': 10.0, 'seed': 0}


def add_parser(sub) -> None:
    """Register ``ik``."""
    p = sub.add_parser(
        'ik', help='tip target -> cable lengths and motor angles (JSON; exit 3 if unreachable)',
        description='Inverse kinematics of the robot as built: the cable lengths (inside the '
                    "spool mapping's range, i.e. the motor angle limits) whose tip reaches "
                    'the target position X Y Z (and orientation, if given), their motor '
                    'angles, sections and tip as "cdsm fk" prints them, and the residual, as '
                    'one JSON object on stdout. Exit 0: reached; 3: unreachable (the JSON '
                    'gives the nearest tip found and the limit that binds); 2: bad input.')
    add_params_argument(p)
    p.add_argument('--units', default='m', metavar='{' + ','.join(sorted(UNITS)) + '}',
                   help='unit of the lengths given and printed (curvature in 1/unit); '
                        'angles are always radians (default: m)')
    p.add_argument('target', nargs='+', metavar='X Y Z', type=str,
                   help='target tip position in the base frame (z along the straight '
                        'backbone)')
    p.add_argument('--orientation', nargs='+', metavar='Q', type=str,
                   help='target tip orientation as a quaternion QX QY QZ QW (normalised); '
                        'default: position only')
    p.add_argument('--start', nargs='+', metavar='L', type=str,
                   help='cable lengths to start the solve from (e.g. the current ones, for '
                        'the solution nearest to them), section-major, in --units; '
                        'default: a straight robot')
    p.set_defaults(run=run)


def _numbers(texts: List[str], what: str, names: str, count: int) -> np.ndarray:
    """Parse ``count`` finite numbers; the error names the bad one (``names`` gives labels)."""
    if len(texts) != count:
        raise ValueError(f'{what} takes {count} values ({names}), got {len(texts)}: '
                         f'{" ".join(texts)}')
    return np.array(parse_numbers(texts, [f'{what} {label}' for label in names.split()]))


def _quaternion(texts: Optional[List[str]]) -> Optional[np.ndarray]:
    if texts is None:
        return None
    q = _numbers(texts, '--orientation', 'QX QY QZ QW', 4)
    norm = float(np.linalg.norm(q))
    if not norm > 1e-9:
        raise ValueError(f'--orientation {q.tolist()} is not allowed: a quaternion (x, y, z, '
                         'w) of zero norm is no rotation')
    return q / norm


def _start(texts: Optional[List[str]], scale: float, units: str, spool,
           n_cables: int) -> Optional[np.ndarray]:
    """Parse ``--start`` (in ``units``) into metres, inside the spool's cable length range."""
    if texts is None:
        return None
    names = ' '.join(f'L{i + 1}' for i in range(n_cables))
    start = _numbers(texts, '--start', names, n_cables)
    lower, upper = spool.length_range()
    for i, value in enumerate(start):
        if not lower[i] <= value * scale <= upper[i]:
            raise ValueError(f'--start L{i + 1} = {value:g} {units} is not allowed: the cable '
                             f'length range of {spool.names[i]} is [{lower[i] / scale:.6g}, '
                             f'{upper[i] / scale:.6g}] {units} (the spool mapping and '
                             'actuation.angle_min/max)')
    return start * scale


def _actuation(params: Dict[str, Any]):
    from cdsm_ros.actuation.config import ActuationConfig
    return ActuationConfig.from_params(
        {k: v for k, v in params.items() if k.startswith('actuation.')})


def run(args: argparse.Namespace) -> int:
    """Print the solution of the tip target; 0 reached, 3 unreachable."""
    if args.units not in UNITS:
        raise ValueError(f'--units {args.units!r} is not allowed: one of {sorted(UNITS)}')
    scale = UNITS[args.units]
    target = _numbers(args.target, 'target', 'X Y Z', 3)
    orientation = _quaternion(args.orientation)
    params = read_params(args.params)
    model = RobotModel.from_params(params)
    config = _actuation(params)
    start = _start(args.start, scale, args.units, config.spool, model.geometry.n_cables)
    solution = solve_tip(model, config.spool, target * scale, orientation, start,
                         list(config.motor_names), **SOLVER_OPTIONS)
    result = solution.result
    lengths = (solution.cable_lengths / scale).tolist()
    # The model at the printed lengths, read back as cdsm fk reads them: the same numbers.
    forward = model.forward(np.array(lengths) * scale)
    tip = tip_json(forward.tip, scale)
    orientation_residual = result.orientation_residual
    doc: Dict[str, Any] = {
        'units': args.units,
        'reachable': solution.reachable,
        'cable_lengths': lengths,
        'motor_angles': solution.motor_angles.tolist(),
        'sections': sections_json(forward.config, scale),
        'tip': tip,
        'residual': {'position': float(result.position_residual) / scale,
                     'orientation': None if math.isnan(orientation_residual)
                     else float(orientation_residual)},
        'iterations': int(result.iterations),
    }
    if not solution.reachable:
        doc['nearest'] = {'tip': tip, 'cable_lengths': lengths,
                          'distance': float(result.distance) / scale}
        doc['limit'] = solution.limit
    print_json(doc)
    return 0 if solution.reachable else UNREACHABLE
