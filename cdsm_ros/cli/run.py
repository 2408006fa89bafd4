"""``cdsm run``: the main job - the suite on the simulated bus, the paper's Table 1 played.

Starts the whole suite in this process (as the ``bringup`` executable does), plays the
paper's four cable sets through the motors, prints the measured tip beside the paper's
figure, then keeps serving (topics and services for ``ros2`` tools, RViz, recording) until
Ctrl-C. ``--once`` exits after the table.
"""

from __future__ import annotations

import argparse
import sys
import threading

from cdsm_ros.cli.common import add_params_argument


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
    from rclpy.executors import ExternalShutdownException
    from rclpy.task import Future

    from cdsm_ros.params.file import load_params
    from cdsm_ros.ros.bringup import create_nodes
    from cdsm_ros.ros.node_support import init, NodeThreadsExecutor, report_drives
    from cdsm_ros.ros.node_support import shutdown, SHUTDOWN_TIMEOUT, spin_until
    from cdsm_ros.ros.node_support import STARTUP_ERRORS, StopRequest
    from cdsm_ros.ros.paper_run import PaperTableRunner, play_table, TableCancelled

    ros_args = ['--ros-args', '--params-file', args.params] if args.params else []
    nodes = []
    executor = None
    runner = None
    table = None
    table_done = Future()
    status = 0
    with StopRequest() as stop:
        if args.params:
            load_params(args.params, 'cdsm')        # a bad file is refused before ROS starts
        init(['cdsm'] + ros_args)
        try:
            nodes.extend(create_nodes())
            kinematics = next(n for n in nodes if n.get_name() == 'kinematics_node')
            runner = PaperTableRunner(kinematics.model.cable_names)
            nodes.append(runner)
            executor = NodeThreadsExecutor()
            for node in nodes:
                executor.add_node(node)

            def job() -> None:
                # Waits on messages, so it runs beside the executor rather than in a callback.
                try:
                    play_table(runner, lambda line: print(line, flush=True), args.timeout)
                    table_done.set_result(0)
                except TimeoutError as exc:
                    print(f'cdsm run: error: {exc}', file=sys.stderr, flush=True)
                    table_done.set_result(1)
                except TableCancelled:
                    pass                           # the shutdown stopped it

            table = threading.Thread(target=job, name='paper-table', daemon=True)
            table.start()
            spin_until(executor, lambda: stop.requested or table_done.done())
            if not stop.requested:
                status = table_done.result()
                if status == 0 and not args.once:
                    print('serving: topics and services are up; Ctrl-C to stop', flush=True)
                    spin_until(executor, lambda: stop.requested)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except STARTUP_ERRORS as exc:
            if isinstance(exc, ValueError):
                raise                      # bad input: exit 2 with one line (cli.main)
            print(f'cdsm run: error: {exc}', file=sys.stderr)
            status = 1
        finally:
            # In order: the table's thread (it publishes), then executor, nodes, context.
            if runner is not None:
                runner.cancel()
            if table is not None:
                table.join(SHUTDOWN_TIMEOUT)
            shutdown(nodes, executor, name='cdsm')
            report_drives('cdsm run', nodes)
    return status
