"""``cdsm calibrate BAG``: fit the robot's parameters to a recorded trial with a tracker."""

from __future__ import annotations

import argparse

from cdsm_ros.cli.common import add_params_argument, finite_float, print_json, read_params

#: Kept here so that ``--help`` imports no scipy (equal to cdsm_ros.calibration's; a test
#: compares them).
GROUPS = ('cable_offset', 'cable_rotation', 'cable_angles', 'rest_length', 'spool_radius',
          'zero_angle', 'base_to_tracker')
DEFAULT_FIT = 'cable_offset,rest_length,spool_radius,base_to_tracker'


def add_parser(sub) -> None:
    """Register ``calibrate``."""
    p = sub.add_parser(
        'calibrate', help='fit robot.*/actuation.* and the tracker mount to a recorded trial',
        description='Read a bag (cdsm trial --record or ros2 bag record) holding motor_states '
                    'and a tracked tip (geometry_msgs/PoseStamped), match them in time inside '
                    'the holds, fit the chosen parameters by bounded nonlinear least squares '
                    '(analytic Jacobians), print values with standard errors, the residuals '
                    'before and after and the correlations, and write a params file that '
                    '--params loads. A fit that does not improve the residual writes nothing '
                    '(exit 2).')
    p.add_argument('bag', metavar='BAG', help='bag directory (with metadata.yaml)')
    add_params_argument(p)
    p.add_argument('--tracker-topic', default='tip_measured', metavar='TOPIC',
                   help='topic of the tracked tip (default: %(default)s)')
    p.add_argument('--fit', default=DEFAULT_FIT, metavar='NAMES',
                   help=f'comma-separated parameters to fit, from {", ".join(GROUPS)}; '
                        'NAME[i] fits element i only (default: %(default)s). rest_length '
                        'and zero_angle of one motor cannot be fitted together')
    p.add_argument('--output', '-o', metavar='FILE',
                   help='params file to write (default: write none, print only)')
    p.add_argument('--plot', metavar='DIR',
                   help='write the plots (residual per hold, measured vs model tips) here')
    p.add_argument('--orientation-weight', type=finite_float, default=0.0, metavar='M_PER_RAD',
                   help='also fit the tracked orientation, weighted so many m per rad (only '
                        "for a tracker whose tip frame is the model's; default 0: positions)")
    p.add_argument('--settle', type=finite_float, default=0.2, metavar='S',
                   help='skip this long at the start of each hold (default: %(default)g s)')
    p.add_argument('--max-gap', type=finite_float, default=0.05, metavar='S',
                   help='longest interval between the two motor states a pose is '
                        'interpolated between (default: %(default)g s)')
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Fit, write and print the summary as JSON."""
    from cdsm_ros.calibration import calibrate_bag
    for option, value in (('--settle', args.settle), ('--max-gap', args.max_gap)):
        if value < 0 or (option == '--max-gap' and value == 0):
            raise ValueError(f'{option} {value:g} is not allowed: it must be '
                             f'{"> 0" if option == "--max-gap" else ">= 0"} s')
    summary = calibrate_bag(args.bag, read_params(args.params), args.fit, args.tracker_topic,
                            args.output, args.plot, args.orientation_weight,
                            settle=args.settle, max_gap=args.max_gap)
    print_json(summary)
    return 0
