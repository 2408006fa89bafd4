"""``cdsm run``: the main job - the suite on the simulated bus, the paper's Table 1 played.

Starts the whole suite in this process (as the ``bringup`` executable does), plays the
paper's four cable sets through the motors, prints the measured tip beside the paper's
figure, then keeps serving (topics and services for ``ros2`` tools, RViz, recording) until
Ctrl-C. ``--once`` exits after the table. ``--twin FILE`` adds the twin: tracker_sim_node,
a true robot with the file's parameters and a simulated tracker of its tip
(:mod:`cdsm_ros.twin`).
"""

from __future__ import annotations

import argparse
import sys

from typing import Any, Dict

from cdsm_ros.cli.common import add_params_argument, read_params
from cdsm_ros.params import TRACKER
from cdsm_ros.params.file import load_params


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
    p.add_argument('--twin', metavar='FILE',
                   help='also start tracker_sim_node with this params file (e.g. '
                        'config/twin.yaml): a true robot whose parameters differ from the '
                        "model's, and a simulated tracker that publishes its tip on "
                        'tip_measured')
    p.set_defaults(run=run, orderly_stop=True)   # StopRequest: Ctrl-C stops it in order


def run(args: argparse.Namespace) -> int:
    """Start the suite, play the table, serve; 0 when stopped by Ctrl-C or SIGTERM.

    A signal at any moment (start-up, the table, serving) stops the table's thread, the
    executor threads, the nodes (the actuator first: drives idle) and the context, in that
    order; then ``cdsm run: stopped; drives idle`` on stderr, as after ``--once``.
    """
    configured = read_params(args.params)  # a bad file is refused before ROS starts
    if args.twin:
        print(twin_line(args.twin, configured), flush=True)
    from cdsm_ros.ros.paper_run import run_suite    # rclpy loads here
    return run_suite(args.params, once=args.once, timeout=args.timeout,
                     out=lambda line: print(line, flush=True),
                     err=lambda text: print(f'cdsm run: error: {text}', file=sys.stderr,
                                            flush=True),
                     twin=args.twin)


def twin_line(path: str, configured: Dict[str, Any]) -> str:
    """Check a twin's params file as tracker_sim_node reads it; return a line about it.

    The node gets the suite's params file, then the twin's on top (``/**/tracker_sim_node``
    entries or ``/**``). Raises ValueError (exit status 2) for a file or a value the node
    would refuse, and for an unknown ``tracker.*`` name (a typo would run the default).
    """
    from cdsm_ros.twin import differences, TrackerSettings, TrueRobot   # numpy, python-can
    own = load_params(path, node_name='tracker_sim_node')
    unknown = sorted(k for k in own if k.startswith(TRACKER.prefix) and k not in TRACKER)
    if unknown:
        raise ValueError(f'{path}: unknown parameter(s) {unknown}; known: {sorted(TRACKER)}')
    params = {**configured, **own}
    settings = TrackerSettings.from_params(params)
    TrueRobot.from_params(params)
    off = differences(params, configured)
    said = ', '.join(f'{name} {values}' for name, values in off.items()) or 'none'
    return (f'twin: tracker_sim_node publishes {settings.topic} in frame {settings.frame_id} '
            f'({path}); the true robot differs from the model by {said}')
