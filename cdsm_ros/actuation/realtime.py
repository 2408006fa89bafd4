"""Real-time (``SCHED_FIFO``) scheduling of the actuation threads (Linux; no ROS).

``actuation.thread_priority`` > 0 runs the threads that make the setpoints and judge the
drives (the control loop, the CAN receive thread, the simulated drives, and the thread that
spins the actuator node, whose command callbacks send at once) under ``SCHED_FIFO`` at that
priority, as ros2_control's ``thread_priority`` does for its control thread. In Python it
has to be all of them: a late control tick waits for the GIL, and a thread of normal
priority that holds it can be preempted by any other process. 0 leaves the scheduling as it
is (normal, or whatever ``chrt`` gave the process).

Linux threads inherit their creator's policy, so :func:`fifo_inherited` raises the calling
thread only while the stack starts its threads, then restores it. Without the privilege
(``CAP_SYS_NICE``, or an ``rtprio`` limit in ``/etc/security/limits.conf``) nothing changes
but a warning: the threads run at normal scheduling.

Whatever the scheduling, a thread that wakes (a control tick due) runs only once it has the
GIL, and CPython makes the thread that holds it hand it over only after its switch interval
(5 ms by default): a late tick waited for that. ``actuation.switch_interval`` shortens it
while a stack runs (:func:`shorter_switch_interval`); it needs no privilege.
"""

from __future__ import annotations

from contextlib import contextmanager
import logging
import os
import sys
import threading
from typing import Callable, Iterator, List, Optional, Tuple

_log = logging.getLogger(__name__)

#: The highest SCHED_FIFO priority on Linux (the parameter's range is 0..PRIORITY_MAX).
PRIORITY_MAX = 99

#: How to grant the privilege (in every refusal message).
GRANT_HINT = ('run as root, give the process CAP_SYS_NICE, or allow the user "rtprio" in '
              '/etc/security/limits.conf')


def thread_policy(tid: int = 0) -> Tuple[int, int]:
    """Return the ``(policy, priority)`` of a thread of this process by its native id.

    ``tid`` 0 is the calling thread (:func:`threading.get_native_id` gives the others').
    """
    return os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority


def set_fifo(priority: int, tid: int = 0) -> Optional[str]:
    """Run a thread (``tid`` 0: the calling one) under SCHED_FIFO at ``priority`` (1..99).

    Returns
    -------
    str or None
        None once done, else why not (the thread's scheduling is then unchanged).
    """
    if not hasattr(os, 'sched_setscheduler'):
        return f'SCHED_FIFO priority {priority} not set: this platform has no sched_setscheduler'
    try:
        # A thread id, not a process id: Linux schedules each thread on its own.
        os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(int(priority)))
    except OSError as exc:
        return (f'SCHED_FIFO priority {priority} not set ({exc.strerror}): {GRANT_HINT}; '
                'the actuation threads run at normal scheduling')
    return None


def restore(saved: Tuple[int, int], tid: int = 0) -> None:
    """Put a thread back to a ``(policy, priority)`` of :func:`thread_policy`."""
    try:
        os.sched_setscheduler(tid, saved[0], os.sched_param(saved[1]))
    except ProcessLookupError:      # the thread has ended
        pass
    except OSError as exc:     # lowering a priority is always allowed: log, never raise
        _log.warning('could not restore the scheduling policy %s of thread %d: %s', saved,
                     tid, exc)


@contextmanager
def fifo_inherited(priority: int) -> Iterator[Optional[str]]:
    """Threads started in this block run under SCHED_FIFO at ``priority`` (0: unchanged).

    The calling thread is raised for the block only. Yields None, or why the priority could
    not be set (also logged as a warning; the threads then start at normal scheduling).
    """
    if priority <= 0:
        yield None
        return
    saved = thread_policy() if hasattr(os, 'sched_getscheduler') else None
    problem = set_fifo(priority)
    if problem:
        _log.warning(problem)
    try:
        yield problem
    finally:
        if problem is None and saved is not None:
            restore(saved)


_switch_lock = threading.Lock()
_switch_asked: List[float] = []        # the intervals of the stacks running, in order
_switch_saved = 0.0                    # the interpreter's interval before the first of them


def shorter_switch_interval(interval: float) -> Callable[[], None]:
    """Make the GIL switch interval at most ``interval`` [s] until the returned call.

    ``sys.setswitchinterval`` is the process's: while several stacks run (one process, two
    robots) the shortest asked holds, and the last call puts the interpreter's back. 0
    changes nothing. The returned function may be called more than once.
    """
    global _switch_saved
    if interval <= 0.0:
        return lambda: None
    with _switch_lock:
        if not _switch_asked:
            _switch_saved = sys.getswitchinterval()
        _switch_asked.append(interval)
        sys.setswitchinterval(min([_switch_saved, *_switch_asked]))
    released = False

    def release() -> None:
        nonlocal released
        with _switch_lock:
            if released:
                return
            released = True
            _switch_asked.remove(interval)
            sys.setswitchinterval(min([_switch_saved, *_switch_asked]))
    return release
