"""Helpers of the ``cdsm`` verbs that talk to a running suite (no rclpy here).

Exit statuses shared by those verbs: 0 done, 1 the suite refused (its reason on stderr), 2 bad
input, 3 nothing answered within ``--timeout`` (the name tried and how to start the suite on
stderr), 130 Ctrl-C (``cdsm watch``: 0).
"""

from __future__ import annotations

import argparse
import sys

from cdsm_ros.cli.common import finite_float

#: Exit status when the suite refuses a request.
REFUSED = 1
#: Exit status when nothing answers within the timeout.
NO_ANSWER = 3
#: Longest --timeout accepted [s].
MAX_TIMEOUT = 3600.0

#: How to start the suite, appended to every "nothing answered" error.
START_HINT = ('is the suite running, in the same ROS_DOMAIN_ID and namespace? Start it with '
              '"make run" or ".venv/bin/cdsm run"')

EXIT_CODES = ('exit status: 0 done, 1 refused by the suite (its reason on stderr), 2 bad '
              'input, 3 no answer within --timeout, 130 Ctrl-C')


def add_namespace_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--namespace NS`` (the suite's ROS namespace; default: the root)."""
    parser.add_argument('--namespace', default='', metavar='NS',
                        help='ROS namespace the suite runs in, e.g. /arm1 (default: none, '
                             'the root)')


def add_timeout_argument(parser: argparse.ArgumentParser, default: float, what: str) -> None:
    """Add ``--timeout S`` (a finite number, checked by :func:`check_timeout`)."""
    parser.add_argument('--timeout', type=finite_float, default=default, metavar='S',
                        help=f'{what}, in (0, {MAX_TIMEOUT:g}] s (default: {default:g})')


def check_timeout(value: float, option: str = '--timeout') -> float:
    """Return ``value`` if it is in (0, MAX_TIMEOUT], else raise ValueError naming it."""
    if not 0 < value <= MAX_TIMEOUT:
        raise ValueError(f'{option} {value:g} is not allowed: it must be in '
                         f'(0, {MAX_TIMEOUT:g}] s')
    return value


def client(namespace: str):
    """Open a :class:`~cdsm_ros.ros.suite_client.SuiteClient` (rclpy is imported now)."""
    from cdsm_ros.ros.suite_client import SuiteClient
    return SuiteClient(namespace)


def no_answer(command: str, exc: BaseException) -> int:
    """Report that nothing answered (``exc`` names what was tried); return the status."""
    print(f'cdsm {command}: error: {exc}: {START_HINT}', file=sys.stderr)
    return NO_ANSWER


def refused(command: str, reason: str) -> int:
    """Report a refusal by the suite on stderr; return the status."""
    print(f'cdsm {command}: refused: {reason}', file=sys.stderr)
    return REFUSED
