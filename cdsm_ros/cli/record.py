"""``cdsm record``: record the suite's topics into a rosbag2 bag (no rosbag2 needed)."""

from __future__ import annotations

import argparse
import sys
import time

from cdsm_ros.cli.common import finite_float, print_json
from cdsm_ros.entry import release
from cdsm_ros.recording.bag_writer import STORAGES
from cdsm_ros.topics import SUITE_TOPICS


def add_parser(sub) -> None:
    """Register ``record``."""
    p = sub.add_parser(
        'record', help='record topics into a rosbag2 bag (mcap or sqlite3), like ros2 bag '
                       'record',
        description='Subscribe raw (CDR) to topics and write a rosbag2 bag (metadata version '
                    '9, the Jazzy format) with the offered QoS of each topic; readable by ros2 '
                    'bag, rosbags and mcap. Runs until Ctrl-C (the bag is closed cleanly) or '
                    '--duration. A killed recorder leaves a storage file: recover it with '
                    '--recover DIR (or "ros2 bag reindex DIR" on a ROS install).')
    p.add_argument('topics', nargs='*', metavar='TOPIC',
                   help='topics to record (default: everything the suite publishes: '
                        f'{", ".join(SUITE_TOPICS)})')
    p.add_argument('--output', '-o', metavar='DIR',
                   help='bag directory to create (default: cdsm_YYYY_MM_DD-HH_MM_SS)')
    p.add_argument('--storage', '-s', choices=sorted(STORAGES), default='mcap',
                   help='storage plugin (default: mcap, as Jazzy)')
    p.add_argument('--duration', type=finite_float, metavar='S',
                   help='stop S seconds after the first message received (discovery does '
                        'not count; default: until Ctrl-C)')
    p.add_argument('--recover', metavar='DIR',
                   help='instead of recording: copy what a crashed recording DIR left into '
                        'a complete bag DIR_recovered (or --output) and print the message '
                        'counts; exits with status 1 when no message could be recovered (a '
                        'warning on stderr says so)')
    p.set_defaults(run=run, orderly_stop=True)   # StopRequest: Ctrl-C stops it in order


def run(args: argparse.Namespace) -> int:
    """Record until Ctrl-C / --duration; print the counts as JSON."""
    if args.recover:
        release()                 # no ROS shutdown to run: Ctrl-C is KeyboardInterrupt
        from cdsm_ros.recording.recover import recover
        result = recover(args.recover, args.output)
        print_json({'recovered': str(result.path), 'messages': result.messages,
                    'counts': result.counts, 'source_cut': result.stopped,
                    'skipped_topics': result.skipped})
        if result.messages == 0:
            print(f'cdsm record: warning: no complete message found in {args.recover} (the '
                  'recorder died before its first flush, or the file is cut inside its first '
                  f'chunk); {result.path} has no messages', file=sys.stderr)
            return 1
        return 0
    if args.duration is not None and args.duration <= 0:
        raise ValueError(f'--duration {args.duration} is not allowed: it must be > 0 s')
    output = args.output or time.strftime('cdsm_%Y_%m_%d-%H_%M_%S')
    from cdsm_ros.ros.record_run import record     # rclpy loads here, not for --recover

    def started() -> None:
        print(f'recording to {output} ({args.storage}); Ctrl-C to stop', file=sys.stderr)
        if args.duration is not None:
            print(f'--duration {args.duration:g} s counts from the first message',
                  file=sys.stderr)
    # Ctrl-C and SIGTERM (kill, systemd) close the bag the same way, at any moment.
    done = record(output, args.topics or None, args.storage, args.duration, started)
    if done is not None:
        print_json({'bag': done.bag, 'storage': done.storage, 'counts': done.counts,
                    'not_seen': done.not_seen})
    return 0
