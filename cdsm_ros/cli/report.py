"""``cdsm report BAG``: CSV per topic, summary.json and PNG plots of a recorded trial."""

from __future__ import annotations

import argparse

from cdsm_ros.cli.common import add_params_argument, finite_float, print_json, read_params

#: Default of ``--min-hold`` [s]; equal to :data:`cdsm_ros.report.summary.DEFAULT_MIN_HOLD`
#: (kept here so ``--help`` does not import matplotlib; a test compares them).
DEFAULT_MIN_HOLD = 0.2


def add_parser(sub) -> None:
    """Register ``report``."""
    p = sub.add_parser(
        'report', help='bag -> per-topic CSV, summary.json and PNG plots',
        description='Turn a rosbag2 bag (from cdsm record or ros2 bag record) into a CSV per '
                    'topic, summary.json (duration, counts, rates, gaps, motor tracking '
                    'error, tip path length, reach) and PNG plots (tip trajectory and its '
                    'projections, cable lengths and motor angles commanded vs measured, '
                    'tracking error, backbone shapes at each hold). Prints the summary.')
    p.add_argument('bag', metavar='BAG', help='bag directory (with metadata.yaml)')
    p.add_argument('--output', '-o', metavar='DIR',
                   help='report directory (default: BAG_report beside the bag)')
    add_params_argument(p)
    p.add_argument('--min-hold', type=finite_float, default=DEFAULT_MIN_HOLD, metavar='S',
                   help='without a trial schedule in the bag (trial/schedule, recorded by '
                        'cdsm trial --record, which gives every hold): shortest constant '
                        'command counted as a hold (default: %(default)g s, below the '
                        'shortest hold_time of the shipped trials, 0.25 s, with margin: a '
                        'hold of exactly a hold_time of the trial is sampled a little shorter or '
                        'longer)')
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Write the report and print its summary as JSON."""
    from cdsm_ros.report import make_report
    if args.min_hold <= 0:
        raise ValueError(f'--min-hold {args.min_hold} is not allowed: it must be > 0 s')
    report = make_report(args.bag, args.output, read_params(args.params), args.min_hold)
    print_json(dict(report.summary, output=str(report.output)))
    return 0
