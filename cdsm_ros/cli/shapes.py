"""``cdsm shapes L...``: backbone shapes of cable-length sets into a PNG (paper figs. 7/8)."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from cdsm_ros.cli.common import add_params_argument, print_json, read_params, UNITS
from cdsm_ros.cli.fk import _parse_lengths
from cdsm_ros.kinematics.model import RobotModel


def add_parser(sub) -> None:
    """Register ``shapes``."""
    p = sub.add_parser(
        'shapes', help='draw backbone shapes of cable-length sets into a PNG',
        description='Draw the PCC backbone of each cable-length set in 3D and in the XZ '
                    "plane, like the paper's figures 7 and 8. Give the sets one after the "
                    'other: with 3 cables, "cdsm shapes --units mm 90 70 85 80 85 90" draws '
                    'two shapes. Prints the file and each tip as JSON.')
    add_params_argument(p)
    p.add_argument('--units', choices=sorted(UNITS), default='m',
                   help='unit of the lengths given (default: m)')
    p.add_argument('--output', '-o', metavar='PNG', default='shapes.png',
                   help='image to write (default: shapes.png)')
    p.add_argument('lengths', nargs='+', metavar='L',
                   help='cable lengths, one full set (n_cables values) after the other')
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Draw the shapes."""
    from cdsm_ros.report import shapes_figure
    params = read_params(args.params)
    model = RobotModel.from_params(params)
    n = model.geometry.n_cables
    values = _parse_lengths(args.lengths)
    if values.size % n:
        raise ValueError(f'got {values.size} cable length(s): give whole sets of {n} (the '
                         f'robot has {n} cables)')
    sets = values.reshape(-1, n) * UNITS[args.units]
    if not args.output.lower().endswith('.png'):
        raise ValueError(f'--output {args.output!r} is not allowed: it must end in .png')
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)   # -o out/fig7.png
    path = shapes_figure(args.output, sets, params)
    tips = [model.forward(q, backbone=False).tip[:3, 3] / UNITS[args.units] for q in sets]
    print_json({'output': str(path), 'units': args.units,
                'tips': [np.round(t, 9).tolist() for t in tips]})
    return 0
