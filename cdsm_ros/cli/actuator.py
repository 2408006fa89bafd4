"""``cdsm enable|disable|stop|zero|clear-errors``: the actuator's services, without ros2."""

from __future__ import annotations

import argparse

from cdsm_ros.cli.suite_common import add_namespace_argument, add_timeout_argument
from cdsm_ros.cli.suite_common import check_timeout, client, EXIT_CODES, no_answer, refused

#: verb -> (service, help, description).
VERBS = {
    'enable': ('enable', 'closed loop on every drive (~/enable true)',
               "Call the actuator's ~/enable with true: it checks every drive, arms them and "
               'answers once every drive reports closed loop.'),
    'disable': ('enable', 'every drive idle (~/enable false)',
                "Call the actuator's ~/enable with false: every drive idle (a latched safe "
                'state stays latched).'),
    'stop': ('stop', 'Estop every drive and latch the safe state (~/stop)',
             "Call the actuator's ~/stop: Estop to every drive; the safe state is latched "
             'until clear-errors, then enable.'),
    'zero': ('zero', 'the current positions become the zero angles (~/zero)',
             "Call the actuator's ~/zero: the current cable lengths become the rest lengths; "
             'the angle limits and the cable length range do not move.'),
    'clear-errors': ('clear_errors', "clear the drives' errors and the safe state "
                                     '(~/clear_errors)',
                     "Call the actuator's ~/clear_errors: the drives' errors and the latched "
                     'safe state are cleared; the drives stay idle until enable.'),
}


def add_parser(sub) -> None:
    """Register the actuator verbs."""
    for verb, (service, help_text, description) in VERBS.items():
        p = sub.add_parser(
            verb, help=help_text,
            description=f'{description} Prints the answer on stdout. Needs a running suite '
                        '(make run, cdsm run); no ros2 needed.',
            epilog=f'{EXIT_CODES}. Service: <namespace>/actuator_node/{service}.')
        add_namespace_argument(p)
        add_timeout_argument(p, 5.0, 'longest wait for the actuator to answer')
        p.set_defaults(run=run, verb=verb)


def run(args: argparse.Namespace) -> int:
    """Call the service; 0 success, 1 refused, 3 no answer."""
    check_timeout(args.timeout)
    with client(args.namespace) as suite:
        try:
            answer = suite.actuator_service(args.verb, args.timeout)
        except TimeoutError as exc:
            return no_answer(args.command, exc)
    if not answer.success:
        return refused(args.command, answer.message)
    print(answer.message)
    return 0
