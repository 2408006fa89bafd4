"""``cdsm run``: the main job - the suite on the simulated bus, the paper's Table 1 played.

Starts the whole suite in this process (as the ``bringup`` executable does), plays the
paper's four cable sets through the motors, prints the measured tip beside the paper's
figure, then keeps serving (topics and services for ``ros2`` tools, RViz, recording) until
Ctrl-C. ``--once`` exits after the table.
"""

from __future__ import annotations

import argparse
import sys

from cdsm_ros.cli.common import add_params_argument, read_params


def add_parser(sub) -> None:
    """Register ``run``."""
    p = sub.add_parser(
        'run', help='run the suite (simulated CAN bus by default) and play the paper table',
        description='Start actuator, simulator, kinematics and workspace nodes in this '
                    "process, play the paper's Table 1 cable sets through the motors and "
                    'print the measured tip poses, then serve until Ctrl-C.')
    add_params_argument(p)
    p.add_argument('--once', action='store_true', help='exit after the table')
    p.add_argument('--timeout', type=float, default=15.0, metavar='S',
                   help='seconds to wait for each cable set to settle (default 15)')
    p.set_defaults(run=run, orderly_stop=True)   # StopRequest: Ctrl-C stops it in order


def run(args: argparse.Namespace) -> int:
    """Start the suite, play the table, serve; 0 when stopped by Ctrl-C or SIGTERM.

    A signal at any moment (start-up, the table, serving) stops the table's thread, the
    executor threads, the nodes (the actuator first: drives idle) and the context, in that
    order; then ``cdsm run: stopped; drives idle`` on stderr, as after ``--once``.
    """
    read_params(args.params)            # a bad file is refused before ROS starts
    from cdsm_ros.ros.paper_run import run_suite    # rclpy loads here
    return run_suite(args.params, once=args.once, timeout=args.timeout,
                     out=lambda line: print(line, flush=True),
                     err=lambda text: print(f'cdsm run: error: {text}', file=sys.stderr,
                                            flush=True))
