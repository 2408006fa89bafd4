"""Workspace computations that fail in the worker process, for the tests.

Module-level functions, so that ``WorkspaceWorker(compute=...)`` can send them to the worker
process by reference (the worker imports this module from the test directory, on the
``sys.path`` its owner sends).
"""

import os
import signal
import threading

import numpy as np
from waits import wait_until

from cdsm_ros.kinematics.workspace import WorkspaceResult
from cdsm_ros.workspace_box import compute_from_params

#: The FIFO that :func:`compute_when_released` waits on (set by the test).
RELEASE = 'CDSM_TEST_RELEASE'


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


def raise_memory_error(params, progress=None):
    """Fail as numpy does when an array does not fit in memory (a real allocation)."""
    np.empty(2 ** 57)                       # 1 EiB of float64


class Unprintable(Exception):
    """An exception whose message cannot be made."""

    def __str__(self):
        raise RuntimeError('no text for this one')


def raise_unprintable(params, progress=None):
    """Fail with an exception whose ``str()`` raises."""
    raise Unprintable()


def _refuse_unpickling():
    raise RuntimeError('not readable in the node process')


class ReadableOnlyThere:
    """Pickles in the worker; unpickling it (in the node process) raises."""

    def __reduce__(self):
        return _refuse_unpickling, ()


def unreadable_result(params, progress=None):
    """Return statistics that the worker sends but its owner cannot read back."""
    return WorkspaceResult(np.zeros((1, 3)), {'ellipsoid': {'center': [0, 0, 0],
                                                            'semi_axes': [1, 1, 1]},
                                              'odd': ReadableOnlyThere()}, np.zeros((0, 3, 3)))


def compute_when_released(params, progress=None):
    """Report a quarter done, wait until the FIFO ``$CDSM_TEST_RELEASE`` is opened, compute."""
    progress(1, 4)
    with open(os.environ[RELEASE], 'rb') as fifo:       # blocks until a writer opens it
        fifo.read()
    return compute_from_params(params)


def release(fifo):
    """Let a worker waiting in :func:`compute_when_released` on ``fifo`` go on."""
    def opened():
        try:
            return os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
        except OSError:     # ENXIO: the worker has not opened its end yet
            return None
    os.close(wait_until(opened, 60, 'the worker to wait for its release'))
