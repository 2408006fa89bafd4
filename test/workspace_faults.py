"""Workspace computations that fail in the worker process, for the tests.

Module-level functions, so that ``WorkspaceWorker(compute=...)`` can send them to the worker
process by reference (the fork server imports this module from the test directory).
"""

import os
import signal
import threading

import numpy as np

from cdsm_ros.kinematics.workspace import WorkspaceResult


def raise_runtime_error(params, progress=None):
    """Fail with an exception that is not a ValueError."""
    raise RuntimeError('boom in the worker')


def raise_system_exit(params, progress=None):
    """Fail with a BaseException that is not an Exception."""
    raise SystemExit(5)


def kill_itself(params, progress=None):
    """Die as under the OOM killer: SIGKILL, no answer."""
    os.kill(os.getpid(), signal.SIGKILL)


def exit_at_once(params, progress=None):
    """Leave without an answer and without Python's clean-up."""
    os._exit(3)


def unpicklable_result(params, progress=None):
    """Return statistics that cannot be sent back (a lambda)."""
    return WorkspaceResult(np.zeros((1, 3)), {'ellipsoid': {'center': [0, 0, 0],
                                                            'semi_axes': [1, 1, 1]},
                                              'bad': lambda: 0}, np.zeros((0, 3, 3)))


def block_forever(params, progress=None):
    """Report a quarter done, then never end (until the worker is stopped)."""
    progress(1, 4)
    threading.Event().wait()
