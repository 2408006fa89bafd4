"""``cdsm fk``: forward kinematics of one set of cable lengths, as JSON."""

from __future__ import annotations

import argparse
import sys
from typing import Any, Dict, List, Mapping, Optional, Tuple

import numpy as np

from cdsm_ros.cli.common import add_params_argument, parse_numbers, print_json, read_params
from cdsm_ros.cli.common import UNITS
from cdsm_ros.kinematics.length_scale import check_length_scale, range_for
from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.kinematics.pcc import Configuration
from cdsm_ros.kinematics.rotations import matrix_to_quaternion


def add_parser(sub) -> None:
    """Register ``fk``."""
    p = sub.add_parser(
        'fk', help='cable lengths -> sections, tip pose and backbone (JSON)',
        description='Forward kinematics of the PCC model: cable lengths -> per-section arc '
                    'length, curvature, bending-plane angle and bend angle, the tip pose and '
                    'the sampled backbone, as one JSON object on stdout.')
    add_params_argument(p)
    p.add_argument('--units', choices=sorted(UNITS), default='m',
                   help='unit of the lengths given and printed (curvature in 1/unit); '
                        'angles are always radians (default: m)')
    p.add_argument('lengths', nargs='+', metavar='L', type=str,
                   help='cable lengths, section-major (L1 L2 L3 for section 1, then L4 L5 L6 '
                        "for section 2, ...), each from the base to the cable's end on its "
                        'own section')
    p.set_defaults(run=run)


def _parse_lengths(texts) -> np.ndarray:
    # Not finite here: the model's check names a NaN or inf length with its unit.
    return np.array(parse_numbers(texts, [f'cable length L{i + 1}' for i in range(len(texts))],
                                  finite=False))


def actuation_length_range(params: Mapping[str, Any]) -> Optional[Tuple[np.ndarray, ...]]:
    """Cable length range of the actuation of ``params`` (defaults filled in), or None.

    Parameters
    ----------
    params : mapping
        Flat parameters (``actuation.*`` are used).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray) or None
        Shortest and longest cable length [m], each shape (n_motors,), of the spool mapping
        (:meth:`~cdsm_ros.actuation.spool.SpoolMapping.length_range`); None when the
        ``actuation.*`` values are not a valid configuration (``cdsm fk`` does not need them).
    """
    from cdsm_ros.actuation.config import ActuationConfig
    from cdsm_ros.actuation.errors import ConfigError
    try:
        config = ActuationConfig.from_params(
            {k: v for k, v in params.items() if k.startswith('actuation.')})
    except (ConfigError, ValueError, TypeError):
        return None
    return config.spool.length_range()


def _warn_units(given: np.ndarray, units: str, model: RobotModel, length_range,
                bend_angle=None) -> None:
    mistake = check_length_scale(given, model.geometry.cable_offset,
                                 range_for(given, length_range), bend_angle, units)
    if mistake is not None:
        print(f'warning: {mistake.message(lambda u: f"--units {u}")}', file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    """Print the forward kinematics of the given cable lengths."""
    params = read_params(args.params)
    model = RobotModel.from_params(params)
    scale = UNITS[args.units]
    given = _parse_lengths(args.lengths)
    if given.size != model.geometry.n_cables:
        raise ValueError(f'got {given.size} cable length(s), the robot has '
                         f'{model.geometry.n_cables} ({model.geometry.n_sections} section(s) '
                         'of 3 cables)')
    length_range = actuation_length_range(params)
    try:
        result = model.forward(given * scale)
    except ValueError as exc:
        _warn_units(given, args.units, model, length_range)
        if args.units == 'm':
            raise
        raise ValueError(f'{exc} (lengths given: {given.tolist()} {args.units})') from None
    _warn_units(given, args.units, model, length_range, result.config.bend_angle)
    print_json({
        'units': args.units,
        'sections': sections_json(result.config, scale),
        'tip': tip_json(result.tip, scale),
        'backbone': (result.backbone[:, :3, 3] / scale).tolist(),
    })
    return 0


def sections_json(config: Configuration, scale: float) -> List[Dict[str, float]]:
    """Return the sections of a configuration as ``cdsm fk`` prints them.

    Parameters
    ----------
    config : Configuration
        One configuration, fields of shape (n_sections,).
    scale : float
        Size of the printed length unit [m] (1 for m, 1e-3 for mm).

    Returns
    -------
    list of dict
        Per section: ``arc_length`` [unit], ``curvature`` [1/unit], ``bending_plane`` and
        ``bend_angle`` [rad].
    """
    return [{
        'arc_length': float(config.arc_length[k] / scale),
        'curvature': float(config.curvature[k] * scale),
        'bending_plane': float(config.bending_plane[k]),
        'bend_angle': float(config.bend_angle[k]),
    } for k in range(config.n_sections)]


def tip_json(tip: np.ndarray, scale: float) -> Dict[str, List[float]]:
    """Return a tip transform (4, 4) [m] as ``cdsm fk`` prints it.

    ``position`` in the unit of size ``scale`` [m], ``orientation`` a quaternion (x, y, z, w).
    """
    return {'position': (tip[:3, 3] / scale).tolist(),
            'orientation': matrix_to_quaternion(tip[:3, :3]).tolist()}
