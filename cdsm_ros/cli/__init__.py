"""The ``cdsm`` command: the model, workspace and suite from a shell, JSON on stdout.

Each subcommand lives in its own module with ``add_parser(subparsers)`` and ``run(args)``;
``run`` returns the exit status. Bad input exits with status 2 and one line on stderr;
``ik`` exits with status 3 for a target the robot cannot reach (its JSON says why).
``run``, ``trial`` and ``record`` handle Ctrl-C and SIGTERM themselves: an orderly shutdown
(drives idle, bags closed) and status 0 (:class:`cdsm_ros.ros.runtime.StopRequest`);
the other commands end with status 130 on Ctrl-C.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import List, Optional

from cdsm_ros.cli import actuator, calibrate, move, status, watch
from cdsm_ros.cli import fk, ik, run, workspace
from cdsm_ros.cli import record, report, shapes, trial
from cdsm_ros.entry import release

SUBCOMMANDS = [fk, ik, workspace, run, trial, record, report, calibrate, shapes]
# The verbs for a running suite (no ros2 needed); watch ends with status 0 on Ctrl-C.
SUBCOMMANDS += [status, watch, move, actuator]


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``cdsm`` with every subcommand."""
    parser = argparse.ArgumentParser(
        prog='cdsm',
        description='Cable-driven soft continuum manipulator tools (cdsm_ros): the PCC model '
                    'of the paper, its workspace, and the ROS 2 suite on a simulated CAN bus.',
        epilog='Run "cdsm COMMAND --help" for the arguments of each command.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)
    for module in SUBCOMMANDS:
        module.add_parser(sub)
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point of ``cdsm``; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if not getattr(args, 'orderly_stop', False):
            # No StopRequest of its own: Ctrl-C is a KeyboardInterrupt again (exit 130).
            release()
        return int(args.run(args) or 0)
    except ValueError as exc:          # bad input (ParamsFileError too): one line, status 2
        print(f'cdsm {args.command}: error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:         # the commands without a ROS shutdown to run
        return 130
    except BrokenPipeError:
        # The reader went away (``cdsm fk ... | head``): stop quietly, like other tools.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == '__main__':
    sys.exit(main())
