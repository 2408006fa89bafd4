"""Workspace computations in a worker process: the caller's process only receives results.

Why a process: the suite (``bringup``, ``cdsm run``) runs every node in one process, one
executor thread per node, and Python's GIL lets one thread at a time run Python code (and
most numpy calls). A workspace computation on a thread of that process stalled the
actuator's 100 Hz control loop (a 5.3 s gap in ``motor_states`` for 5 M samples, 70 Hz for
the default 200 k). A worker process has an interpreter of its own.

How it starts: a fresh interpreter, ``python -m cdsm_ros.workspace_worker`` (the 'spawn'
start method without multiprocessing), never a fork: the ROS process has DDS and executor
threads, and a forked child inherits their locks in whatever state they were. Not
multiprocessing's 'spawn' or 'forkserver' either: both re-run the parent's main module in
every worker, and this package's executables in ``lib/cdsm_ros`` have no ``__main__`` guard,
so each worker started a second workspace_node (seen here: the worker logged the node's own
start-up instead of computing); even with a guard the worker would import rclpy for nothing.
The worker imports numpy, python-can (through :mod:`cdsm_ros.actuation`) and scipy.spatial
(about 0.5 s before it computes, measured here) and reads its job from stdin. It runs with
one BLAS thread and at a lower priority (:data:`WORKER_ENV`, :data:`WORKER_NICE`), so that on
a small machine the suite keeps a core for its control loop.

One worker process per computation: its memory (0.7 GB for 5 M samples) goes back to the
system when it ends, and a crash (the OOM killer, a segfault) leaves nothing broken behind.
It runs in a session of its own, so Ctrl-C in a terminal reaches only the node, which stops
it (:meth:`WorkspaceWorker.close`); on Linux it also gets SIGKILL if the node dies first
(``PR_SET_PDEATHSIG``), so a killed node leaves no worker computing.

What comes back, pickled through the worker's stdout: :class:`Progress` at most once per
quarter of the samples, then one :class:`Outcome`, either the statistics (exactly those of
the in-process library call), the published subset of the tip points, the hull faces and
the markers as serialized CDR (:mod:`cdsm_ros.workspace_markers`), or an error text: for
any exception of the computation or of the worker's start (its type and message; a
ValueError's message alone), for an answer this process cannot read, or for a worker that
died without answering (with its exit code or signal).

No rclpy here: only :mod:`cdsm_ros.ros` imports it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import os
import pickle
import resource
import signal
import subprocess
import sys
import threading
from typing import Any, BinaryIO, Callable, Dict, List, Mapping, Optional, Union

import numpy as np

from cdsm_ros.kinematics.workspace import even_subset, WorkspaceResult
from cdsm_ros.workspace_box import compute_from_params
from cdsm_ros.workspace_markers import encode_marker_array, marker_specs

#: The command that starts a worker process.
WORKER_COMMAND = [sys.executable, '-m', 'cdsm_ros.workspace_worker']

#: Environment of the worker on top of the caller's: one BLAS thread. The computation is
#: sequential; OpenBLAS's own threads (one per core) made it slower here (4.9 s instead of
#: 4.0 s for 2 M samples) while taking the second core of this 2-core machine from the
#: suite's control loop.
WORKER_ENV = {'OPENBLAS_NUM_THREADS': '1', 'OMP_NUM_THREADS': '1', 'MKL_NUM_THREADS': '1'}

#: Niceness added to the worker process: when the cores are busy, the control loop of a
#: one-process suite comes first and the statistics wait.
WORKER_NICE = 10

#: Seconds to wait for a worker process to exit once it has answered (or was terminated).
EXIT_TIMEOUT = 10.0

#: Reason given when a computation is stopped by :meth:`WorkspaceWorker.close`.
STOPPED = 'the workspace computation was stopped: its worker is shutting down'


@dataclass(frozen=True)
class Progress:
    """``done`` of ``total`` samples are computed (a worker event)."""

    done: int
    total: int


@dataclass(frozen=True)
class Outcome:
    """The end of one computation (a worker event): a result or an error.

    Attributes
    ----------
    result : WorkspaceResult or None
        On success. ``stats`` and ``hull_triangles`` are those of the library call;
        ``points`` is the published subset of the tip points [m], shape
        (min(n_valid, cloud_max_points), 3) (:func:`~cdsm_ros.kinematics.workspace.even_subset`).
    markers : bytes or None
        The visualization_msgs/MarkerArray of the result, serialized, stamps zero.
    marker_stamps : list of int
        Byte offsets of the marker stamps
        (:func:`cdsm_ros.workspace_markers.stamp_marker_array`).
    error : str or None
        On failure: what went wrong, in one line.
    pid : int or None
        The worker process.
    peak_rss : int or None
        Peak resident set size of the worker process [bytes], when it reported one.
    """

    result: Optional[WorkspaceResult] = None
    markers: Optional[bytes] = None
    marker_stamps: List[int] = field(default_factory=list)
    error: Optional[str] = None
    pid: Optional[int] = None
    peak_rss: Optional[int] = None

    @property
    def ok(self) -> bool:
        """True for a result, False for an error."""
        return self.error is None and self.result is not None


Event = Union[Progress, Outcome]


class QuartileProgress:
    """Forward ``progress(done, total)`` at most once per quarter of the work.

    A line per chunk was too many (25 for 5 M samples), and the default 200,386 samples gave
    two lines 1-5 ms apart (99 % and 100 %). The end is not forwarded: the result says it.

    Parameters
    ----------
    sink : callable
        Called as ``sink(done, total)`` when ``done / total`` enters a new quarter.
    """

    def __init__(self, sink: Callable[[int, int], None]) -> None:
        self._sink = sink
        self._quarter = 0

    def __call__(self, done: int, total: int) -> None:
        """Take one progress report of the computation."""
        quarter = 4 * done // total
        if quarter > self._quarter and done < total:
            self._quarter = quarter
            self._sink(done, total)


def _message(exc: BaseException) -> str:
    try:
        return str(exc)
    except BaseException:   # noqa: B902 - its __str__ raised: the failure is answered anyway
        return ''


def name_exception(exc: BaseException) -> str:
    """``'Type: message'`` of any exception (``'no message'`` when it has none); never raises."""
    return f'{type(exc).__name__}: {_message(exc) or "no message"}'


def describe(exc: BaseException) -> str:
    """One line for any exception: ValueError texts as they are, others with their type."""
    if isinstance(exc, ValueError) and _message(exc):
        return _message(exc)
    return f'the workspace computation failed: {name_exception(exc)}'


def _peak_rss() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024    # Linux: KiB


def _die_with_parent() -> None:
    """Linux: have the kernel SIGKILL this process when the process that started it dies."""
    if not sys.platform.startswith('linux'):
        return
    import ctypes
    pr_set_pdeathsig = 1
    try:
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, int(signal.SIGKILL))
    except (OSError, AttributeError):
        return


def _work(job, send: Callable[[tuple], None]) -> tuple:
    compute, params, cloud_max_points, frame_id = job
    progress = QuartileProgress(lambda done, total: send(('progress', done, total)))
    result = compute(params, progress=progress)
    cloud = np.ascontiguousarray(even_subset(result.points, int(cloud_max_points)))
    markers, stamps = encode_marker_array(marker_specs(result.stats, result.hull_triangles),
                                          frame_id)
    return ('result', result.stats, cloud, result.hull_triangles, markers, stamps)


def serve(jobs: BinaryIO, replies: BinaryIO) -> None:
    """Run one job in this (worker) process: read it from ``jobs``, answer on ``replies``.

    ``jobs`` holds two pickles: the parent's ``sys.path`` (so that the job's functions
    import here as there), then ``(compute, params, cloud_max_points, frame_id)``.
    ``replies`` gets ``('progress', done, total)`` tuples, then one
    ``('result', stats, cloud, hull_triangles, markers, stamps, peak_rss)`` or
    ``('error', text, peak_rss)``.
    """
    def send(message: tuple) -> None:
        pickle.dump(message, replies, protocol=pickle.HIGHEST_PROTOCOL)
        replies.flush()

    try:
        import scipy.spatial  # noqa: F401 - imported before the clock of the computation starts
        for entry in pickle.load(jobs):
            if entry not in sys.path:
                sys.path.append(entry)
        reply = _work(pickle.load(jobs), send)
    except BaseException as exc:    # noqa: B902 - every failure must be answered
        reply = ('error', describe(exc))
    try:
        send(reply + (_peak_rss(),))
    except BaseException as exc:    # noqa: B902 - e.g. a result that cannot be pickled
        send(('error', f'the workspace result could not be sent back: {name_exception(exc)}',
              _peak_rss()))


def main() -> int:
    """Entry of ``python -m cdsm_ros.workspace_worker``: one job from stdin, replies on stdout.

    Lowers its priority by :data:`WORKER_NICE` first. Stray output of the computation (a
    library's print) goes to stderr, not into the replies.
    """
    _die_with_parent()
    os.nice(WORKER_NICE)
    replies = os.fdopen(os.dup(1), 'wb')
    os.dup2(2, 1)
    try:
        serve(sys.stdin.buffer, replies)
    except BrokenPipeError:
        return 1                    # the node is gone: nobody to answer
    finally:
        try:
            replies.close()
        except BrokenPipeError:
            pass
    return 0


def _exit_text(exitcode: Optional[int]) -> str:
    if exitcode is None:
        return 'still running'
    if exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f'signal {-exitcode}'
        hint = ' (out of memory?)' if -exitcode == signal.SIGKILL else ''
        return f'killed by {name}{hint}'
    return f'exit status {exitcode}'


class WorkspaceWorker:
    """Run workspace computations one at a time, each in a new worker process.

    Constructing one starts nothing; :meth:`start` starts a computation (a supervising
    thread and the worker process), :meth:`close` stops everything.

    Parameters
    ----------
    compute : callable
        ``compute(params, progress=...) -> WorkspaceResult``, run in the worker process; it
        must be picklable by reference (a module-level function). Default
        :func:`cdsm_ros.workspace_box.compute_from_params`.
    """

    def __init__(self, compute: Callable[..., WorkspaceResult] = compute_from_params) -> None:
        self.compute = compute
        self._lock = threading.Lock()
        self._thread: Optional[threading.Thread] = None
        self._process: Optional[subprocess.Popen] = None
        self._running = False
        self._closed = False

    @property
    def busy(self) -> bool:
        """True while a computation runs (until its :class:`Outcome` is delivered)."""
        return self._running

    @property
    def pid(self) -> Optional[int]:
        """The running worker process, if any."""
        process = self._process
        return None if process is None else process.pid

    def start(self, params: Mapping[str, Any], on_event: Callable[[Event], None], *,
              cloud_max_points: int = 50_000, frame_id: str = '') -> bool:
        """Start one computation of ``params`` in a worker process.

        Parameters
        ----------
        params : mapping
            Flat parameters for ``compute`` (a copy is sent).
        on_event : callable
            Called with each :class:`Progress`, then exactly once with the :class:`Outcome`,
            from the supervising thread (not the caller's): it must only hand the event over.
        cloud_max_points : int
            Most tip points sent back (the published cloud).
        frame_id : str
            ``header.frame_id`` of the serialized markers.

        Returns
        -------
        bool
            False (and no event) if a computation is running or the worker is closed.
        """
        with self._lock:
            if self._closed or self._running:
                return False
            previous = self._thread
            if previous is not None:
                previous.join()     # it has delivered its outcome: it is ending
            self._running = True
            self._thread = threading.Thread(
                target=self._supervise, name='workspace-worker', daemon=True,
                args=(dict(params), int(cloud_max_points), str(frame_id), on_event))
            self._thread.start()
        return True

    def close(self, timeout: float = EXIT_TIMEOUT) -> None:
        """Stop a running computation (SIGTERM, then SIGKILL) and wait for it; idempotent.

        After it returns no event is delivered any more, unless the worker ignored SIGKILL
        for ``2 * timeout`` seconds.
        """
        with self._lock:
            self._closed = True
            process, thread = self._process, self._thread
        if process is not None:
            process.terminate()         # no-op once the process has been waited for
        if thread is None or thread is threading.current_thread():
            return
        thread.join(timeout)
        if thread.is_alive() and process is not None:
            process.kill()
            thread.join(timeout)

    def _supervise(self, params: Dict[str, Any], cloud_max_points: int, frame_id: str,
                   on_event: Callable[[Event], None]) -> None:
        try:
            outcome = self._run(params, cloud_max_points, frame_id, on_event)
        except BaseException as exc:    # noqa: B902 - the caller waits for an answer
            outcome = Outcome(error=f'the workspace worker process could not run: '
                                    f'{name_exception(exc)}')
        with self._lock:
            self._running = False
            self._process = None
        on_event(outcome)

    def _run(self, params: Dict[str, Any], cloud_max_points: int, frame_id: str,
             on_event: Callable[[Event], None]) -> Outcome:
        job = pickle.dumps((self.compute, params, cloud_max_points, frame_id),
                           protocol=pickle.HIGHEST_PROTOCOL)    # refused here, not there
        with self._lock:        # close() waits for the start, then stops the process
            if self._closed:
                return Outcome(error=STOPPED)
            process = subprocess.Popen(WORKER_COMMAND, stdin=subprocess.PIPE,
                                       stdout=subprocess.PIPE, start_new_session=True,
                                       env={**os.environ, **WORKER_ENV})
            self._process = process
        jobs, replies = process.stdin, process.stdout
        if jobs is None or replies is None:     # never with stdin=PIPE, stdout=PIPE
            process.kill()
            raise OSError('the worker process has no pipes')
        try:
            pickle.dump(list(sys.path), jobs)
            jobs.write(job)
            jobs.close()
        except OSError:
            pass                # it died already: told below by its exit status
        reply = None
        unreadable = None       # why a reply could not be read, if one could not
        with replies:
            while reply is None:
                try:
                    message = pickle.load(replies)
                except (EOFError, pickle.UnpicklingError):
                    break       # ended (or was killed) without a complete answer
                except Exception as exc:    # noqa: B902 - e.g. a class unknown in this process
                    unreadable = name_exception(exc)
                    process.kill()          # nothing more it sends can be read
                    break
                if message[0] == 'progress':
                    on_event(Progress(message[1], message[2]))
                else:
                    reply = message
        try:
            process.wait(EXIT_TIMEOUT)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        pid = process.pid
        if unreadable is not None:
            return Outcome(error=f'the answer of the workspace worker process (pid {pid}) '
                                 f'could not be read: {unreadable}', pid=pid)
        if reply is None:
            if self._closed:
                return Outcome(error=STOPPED, pid=pid)
            return Outcome(error=f'the workspace worker process (pid {pid}) ended without a '
                                 f'result: {_exit_text(process.returncode)}', pid=pid)
        if reply[0] == 'error':
            return Outcome(error=reply[1], pid=pid, peak_rss=reply[2])
        _, stats, cloud, triangles, markers, stamps, peak = reply
        return Outcome(result=WorkspaceResult(cloud, stats, triangles), markers=markers,
                       marker_stamps=list(stamps), pid=pid, peak_rss=peak)


if __name__ == '__main__':
    sys.exit(main())
