"""``cdsm watch TOPIC``: one compact line per message of a suite topic, without ros2."""

from __future__ import annotations

import argparse
import collections
import sys
from typing import Optional

from cdsm_ros.cli.common import finite_float
from cdsm_ros.cli.suite_common import add_namespace_argument, check_timeout, client
from cdsm_ros.cli.suite_common import no_answer

#: The topics ``watch`` knows (the names of :data:`cdsm_ros.ros.suite_client.WATCH_TOPICS`).
TOPICS = ('tip_pose', 'cable_lengths', 'motor_states', 'configuration', 'diagnostics',
          'backbone', 'tip_measured')
#: Messages the rate is averaged over.
RATE_WINDOW = 20


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a whole number') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'{text!r} is not allowed: it must be 1 or more')
    return value


def add_parser(sub) -> None:
    """Register ``watch``."""
    p = sub.add_parser(
        'watch', help='one line per message of a suite topic (tip_pose, motor_states, ...)',
        description='Print one compact line per message of a topic of the running suite, '
                    'with the rate: tip_pose and backbone in mm, JointState topics as '
                    'name=value pairs (SI), diagnostics as name, level and message per '
                    'status. Runs until Ctrl-C or --count messages. No ros2 needed.',
        epilog='exit status: 0 after --count messages or Ctrl-C, 2 bad input, 3 no message '
               'for --timeout s.')
    p.add_argument('topic', choices=TOPICS, metavar='TOPIC',
                   help=f'one of: {", ".join(TOPICS)}')
    add_namespace_argument(p)
    p.add_argument('--count', type=_count, metavar='N',
                   help='stop after N messages (default: until Ctrl-C)')
    p.add_argument('--timeout', type=finite_float, metavar='S',
                   help='give up (exit 3) when S seconds pass without a message (default: '
                        'wait for ever)')
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Print the messages; 0 after --count or Ctrl-C, 3 after --timeout s of silence."""
    if args.timeout is not None:
        check_timeout(args.timeout)
    times: collections.deque = collections.deque(maxlen=RATE_WINDOW)
    label = args.topic

    def show(summary: str, stamp: Optional[float], received: float) -> None:
        # The publisher's stamps where they run forward (a subscription's first messages
        # can arrive in a burst); the receive times otherwise.
        use = stamp if stamp is not None and (not times or stamp > times[-1]) else None
        if use is None:
            times.clear()
            use = received
        times.append(use)
        span = times[-1] - times[0]
        rate = f'{(len(times) - 1) / span:.1f} Hz' if len(times) > 1 and span > 0 else '-- Hz'
        print(f'{label}  {summary}  ({rate})', flush=True)
    try:
        with client(args.namespace) as suite:
            try:
                suite.watch(args.topic, show, args.count, args.timeout)
            except TimeoutError as exc:
                return no_answer(args.command, exc)
    except KeyboardInterrupt:        # Ctrl-C is how a watch ends
        sys.stdout.flush()
        return 0
    return 0
