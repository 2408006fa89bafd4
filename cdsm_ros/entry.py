"""Console-script entry points that handle Ctrl-C and SIGTERM from the first instant.

Importing a node module takes a few tenths of a second (rclpy, numpy, python-can) before
its ``main`` installs the orderly shutdown of :mod:`cdsm_ros.ros.runtime`. A signal in
that window used to give a KeyboardInterrupt traceback (SIGINT) or kill the process with
status 143 (SIGTERM). Here a signal during the imports only sets a flag (raising inside an
import leaves half-imported C extensions behind, with a confusing error); once the imports
are done a process that was asked to stop exits 0 without running, as nothing was opened
yet. The flag stays the handler until the command installs its own:
:class:`~cdsm_ros.ros.runtime.StopRequest` takes a signal noted meanwhile as its own
(:func:`pending`), and a command without an orderly stop calls :func:`release`. This module
imports nothing heavy. :func:`command_name` tells the command which executable it runs as
(for ``--help`` and for log lines written before a node has a name).
"""

import importlib
import signal
import sys
from typing import Callable, List, Optional

_received: List[int] = []
_installed: List[bool] = []
_command: List[str] = []


def _note(signum: int, frame: object) -> None:
    _received.append(signum)


def pending() -> Optional[int]:
    """Return the first signal noted since start (and forget them), or None."""
    signum = _received[0] if _received else None
    _received.clear()
    return signum


def command_name() -> Optional[str]:
    """Return the name of the console script running (``'recorder'``, ...), or None."""
    return _command[-1] if _command else None


def release() -> None:
    """Give SIGINT and SIGTERM back their default behaviour (KeyboardInterrupt, exit).

    Raises
    ------
    KeyboardInterrupt
        A signal arrived while the flag was the handler.
    """
    if _installed:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        _installed.clear()
    if pending() is not None:
        raise KeyboardInterrupt


def _run(target: str, name: str) -> Callable[[], int]:
    def main() -> int:
        # SIGINT too: a background job of a script inherits it ignored, and `kill -INT`
        # must still stop it (as the runtime's handlers do later).
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, _note)
        _installed.append(True)
        _command.append(name)
        module, _, func = target.partition(':')
        entry = getattr(importlib.import_module(module), func)
        if _received:
            print(f'{name}: stopped while starting ({signal.Signals(_received[0]).name}); no '
                  'drive was touched', file=sys.stderr, flush=True)
            return 0
        return entry()
    main.__doc__ = f'Run ``{target}`` (see the module docstring).'
    return main


cdsm = _run('cdsm_ros.cli:main', 'cdsm')
actuator_node = _run('cdsm_ros.ros.actuator_node:main', 'actuator_node')
motor_sim_node = _run('cdsm_ros.ros.motor_sim_node:main', 'motor_sim_node')
kinematics_node = _run('cdsm_ros.ros.kinematics_node:main', 'kinematics_node')
workspace_node = _run('cdsm_ros.ros.workspace_node:main', 'workspace_node')
bringup = _run('cdsm_ros.ros.bringup:main', 'bringup')
trial_runner = _run('cdsm_ros.ros.trial_runner:main', 'trial_runner')
recorder = _run('cdsm_ros.ros.recorder:main', 'recorder')
tracker_sim_node = _run('cdsm_ros.ros.tracker_sim_node:main', 'tracker_sim_node')
tip_controller = _run('cdsm_ros.ros.tip_controller:main', 'tip_controller')
