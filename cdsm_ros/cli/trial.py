"""``cdsm trial FILE``: play a trial on the running suite (and optionally record it)."""

from __future__ import annotations

import argparse
import sys
from typing import Optional, TextIO

from cdsm_ros.cli.common import add_params_argument, finite_float, read_params
from cdsm_ros.params import RECORDER, TRIAL_RUNNER
from cdsm_ros.recording.bag_writer import STORAGES
from cdsm_ros.trials import load_trial, Schedule, TrialLimits

#: The trial runner's parameters that --rate, --timeout and --actuator set.
RATE, TIMEOUT = TRIAL_RUNNER['publish_rate'], TRIAL_RUNNER['start_timeout']
ACTUATOR = TRIAL_RUNNER['actuator_name']
#: The range of --rate [Hz] (the parameter's), and the upper end of --timeout's (0, max] [s].
MIN_RATE, MAX_RATE = RATE.minimum, RATE.maximum
MAX_TIMEOUT = TIMEOUT.maximum


def add_parser(sub) -> None:
    """Register ``trial``."""
    p = sub.add_parser(
        'trial', help='play a trial file on the running suite (optionally record it)',
        description='Play a trial (config/trials/*.yaml) through motor_commands / '
                    'cable_length_commands: wait for the actuator, ramp and hold each step, '
                    'show one progress line on stderr, exit 0 when done. Every step is '
                    'checked against the limits and the model first; a refused trial moves '
                    'nothing and exits 2.')
    p.add_argument('file', metavar='FILE', help='trial YAML')
    add_params_argument(p)
    p.add_argument('--record', metavar='DIR',
                   help="record the suite's topics while playing into this new bag")
    storage = RECORDER['storage'].default
    p.add_argument('--storage', choices=sorted(STORAGES), default=storage,
                   help=f'bag storage with --record (default: {storage})')
    p.add_argument('--rate', type=finite_float, default=RATE.default, metavar='HZ',
                   help=f'setpoint publish rate, in [{MIN_RATE:g}, {MAX_RATE:g}] (default: '
                        f'{RATE.default:g})')
    p.add_argument('--timeout', type=finite_float, default=TIMEOUT.default, metavar='S',
                   help='longest wait for the actuator to subscribe, in (0, '
                        f'{MAX_TIMEOUT:g}] (default: {TIMEOUT.default:g})')
    p.add_argument('--actuator', default=ACTUATOR.default, metavar='NAME',
                   help='node name of the actuator whose /diagnostics say whether it accepts '
                        f'commands (default: {ACTUATOR.default})')
    p.add_argument('--check', action='store_true',
                   help='only validate the trial and print its steps; start nothing')
    p.set_defaults(run=run, orderly_stop=True)   # StopRequest: Ctrl-C stops it in order


class ProgressLine:
    """One progress line, rewritten in place (carriage return), ended with a newline once.

    Parameters
    ----------
    stream : file-like, optional
        Where to write (default: ``sys.stderr`` at the time of each write).
    """

    def __init__(self, stream: Optional[TextIO] = None):
        self._stream = stream
        self.open = False

    @property
    def stream(self) -> TextIO:
        """The stream written to."""
        return self._stream if self._stream is not None else sys.stderr

    def __call__(self, sp) -> None:
        """Show the setpoint's progress; the last one (``'done'``) ends the line."""
        self.stream.write(f'\r{sp.progress():<48}')
        self.open = True
        if sp.phase == 'done':
            self.end()
        else:
            self.stream.flush()

    def end(self) -> None:
        """End the line (if one is open), so whatever prints next starts on a new one."""
        if self.open:
            self.stream.write('\n')
            self.open = False
        self.stream.flush()


def run(args: argparse.Namespace) -> int:
    """Validate, then play the trial; 0 played, 1 no actuator / failed, 2 refused."""
    params = read_params(args.params)
    if not MIN_RATE <= args.rate <= MAX_RATE:
        raise ValueError(f'--rate {args.rate:g} is not allowed: it must be in '
                         f'[{MIN_RATE:g}, {MAX_RATE:g}] Hz (trial_runner publish_rate)')
    if not 0 < args.timeout <= MAX_TIMEOUT:
        raise ValueError(f'--timeout {args.timeout:g} is not allowed: it must be in '
                         f'(0, {MAX_TIMEOUT:g}] s')
    limits = TrialLimits.from_params(params)
    trial = load_trial(args.file, limits)            # TrialError (ValueError) -> exit 2
    Schedule(trial, limits)
    if args.check:
        for s in trial.steps:
            print(f'{s.label}: {s.kind} {[round(float(v), 6) for v in s.values]} '
                  f'ramp {s.ramp_time:g} s hold {s.hold_time:g} s')
        print(f'{len(trial.steps)} steps, {trial.duration:g} s')
        return 0
    return _play(args, params, trial)


def _play(args, params, trial) -> int:
    """Play (and record); Ctrl-C or SIGTERM stops it at once, closes the bag and exits 0."""
    from cdsm_ros.ros.trial_run import play     # rclpy loads here, not for --check

    progress = ProgressLine()
    outcome = play(trial, params, record=args.record, storage=args.storage, rate=args.rate,
                   timeout=args.timeout, actuator=args.actuator, on_progress=progress,
                   before_log=progress.end)
    if outcome.stopped:
        print(f'cdsm trial: stopped ({outcome.stopped}) {outcome.where}; the actuator holds '
              'the last setpoint', file=sys.stderr)
    elif not outcome.ok:
        print(f'cdsm trial: {outcome.error}', file=sys.stderr)
        return 1
    if outcome.bag is not None:
        print(f'recorded {outcome.messages} messages to {outcome.bag}', file=sys.stderr)
    return 0
