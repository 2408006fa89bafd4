"""The workspace worker process, without ROS: same results, every failure answered, stopped."""

import os
from pathlib import Path
import subprocess
import sys
import threading

import numpy as np
from numpy.testing import assert_array_equal
import pytest
from waits import wait_until
import workspace_faults

from cdsm_ros.kinematics.workspace import CHUNK, even_subset
from cdsm_ros.workspace_box import compute_from_params
from cdsm_ros.workspace_worker import Outcome, Progress, QuartileProgress, WorkspaceWorker

PARAMS = {'workspace.samples': 20000, 'workspace.seed': 3}


class Events:
    """Collect a worker's events from its thread."""

    def __init__(self):
        self.items = []
        self.lock = threading.Lock()

    def __call__(self, event):
        with self.lock:
            self.items.append(event)

    def outcome(self, timeout=60.0):
        """Wait for the outcome and return it."""
        return wait_until(lambda: next((e for e in self.items if isinstance(e, Outcome)), None),
                          timeout, 'the outcome of the computation')

    @property
    def progress(self):
        return [e for e in self.items if isinstance(e, Progress)]


def pid_exists(pid):
    """Return True while ``pid`` is a living process (a zombie counts as gone)."""
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except OSError:
        return False
    return state != 'Z'


@pytest.fixture
def worker():
    w = WorkspaceWorker()
    yield w
    w.close()


def test_results_are_those_of_the_library_call(worker):
    events = Events()
    assert worker.start(PARAMS, events, cloud_max_points=5000, frame_id='base')
    outcome = events.outcome()
    assert outcome.ok, outcome.error
    assert outcome.pid != os.getpid() and outcome.peak_rss > 0
    direct = compute_from_params(PARAMS)
    got = dict(outcome.result.stats)
    want = dict(direct.stats)
    assert got.pop('elapsed_s') > 0 and want.pop('elapsed_s') > 0
    assert got == want                          # exactly, not approximately
    assert_array_equal(outcome.result.hull_triangles, direct.hull_triangles)
    assert_array_equal(outcome.result.points, even_subset(direct.points, 5000))
    assert outcome.result.points.shape == (5000, 3)
    assert not worker.busy and events.items[-1] is outcome
    # One worker at a time, and it can be used again.
    second = Events()
    assert worker.start(PARAMS, second)
    assert not worker.start(PARAMS, Events())      # busy
    assert second.outcome().ok


def test_progress_at_most_once_per_quarter():
    def reports(total):
        seen = []
        throttle = QuartileProgress(lambda done, t: seen.append(done))
        for begin in range(0, total, CHUNK):
            throttle(min(begin + CHUNK, total), total)
        return seen
    # The default sampling (200,000 + 386 boundary samples) used to log 99 % and 100 %.
    assert reports(200_386) == [200_000]
    assert reports(5_000_386) == [1_400_000, 2_600_000, 3_800_000]
    assert reports(150) == []


def test_the_default_sampling_reports_progress_once(worker):
    events = Events()
    worker.start({}, events)
    assert events.outcome().ok
    assert [(p.done, p.total) for p in events.progress] == [(200_000, 200_386)]


@pytest.mark.parametrize('compute, text', [
    (workspace_faults.raise_runtime_error,
     'the workspace computation failed: RuntimeError: boom in the worker'),
    (workspace_faults.raise_system_exit, 'the workspace computation failed: SystemExit: 5'),
    (workspace_faults.raise_memory_error,     # numpy's MemoryError subclass
     'MemoryError: Unable to allocate 1.00 EiB for an array with shape'),
    (workspace_faults.raise_unprintable, 'the workspace computation failed: Unprintable: no '
                                         'message'),
    (workspace_faults.unpicklable_result, 'the workspace result could not be sent back'),
    (workspace_faults.kill_itself, 'ended without a result: killed by SIGKILL (out of memory?)'),
    (workspace_faults.exit_at_once, 'ended without a result: exit status 3'),
])
def test_every_failure_gives_an_error(compute, text):
    worker = WorkspaceWorker(compute=compute)
    try:
        events = Events()
        assert worker.start(PARAMS, events)
        outcome = events.outcome()
        assert not outcome.ok and text in outcome.error, outcome.error
        assert not worker.busy
    finally:
        worker.close()


def test_an_answer_that_cannot_be_read_is_an_error_and_the_worker_is_reaped():
    worker = WorkspaceWorker(compute=workspace_faults.unreadable_result)
    try:
        events = Events()
        worker.start(PARAMS, events)
        outcome = events.outcome()
        assert not outcome.ok
        assert outcome.error == (f'the answer of the workspace worker process (pid '
                                 f'{outcome.pid}) could not be read: RuntimeError: not '
                                 'readable in the node process')
        assert not pid_exists(outcome.pid) and not worker.busy
    finally:
        worker.close()


def test_a_worker_that_cannot_start_names_why(tmp_path, monkeypatch):
    # A broken scipy on the worker's path: its import fails before any job is read.
    (tmp_path / 'scipy').mkdir()
    (tmp_path / 'scipy' / '__init__.py').write_text("raise ImportError('scipy is broken here')\n")
    monkeypatch.setenv('PYTHONPATH', os.pathsep.join(
        [str(tmp_path), os.environ.get('PYTHONPATH', '')]))
    worker = WorkspaceWorker()
    try:
        events = Events()
        worker.start(PARAMS, events)
        outcome = events.outcome()
        assert not outcome.ok
        assert outcome.error == 'the workspace computation failed: ImportError: scipy is ' \
                                'broken here'
    finally:
        worker.close()


def test_value_errors_keep_their_text(worker):
    events = Events()
    worker.start({'workspace.length_source': 'nowhere'}, events)
    outcome = events.outcome()
    assert outcome.error.startswith("workspace.length_source = 'nowhere' is not allowed")


def test_close_stops_a_running_computation():
    worker = WorkspaceWorker(compute=workspace_faults.block_forever)
    events = Events()
    worker.start(PARAMS, events)
    wait_until(lambda: events.progress, 30, 'the worker to report')
    pid = worker.pid
    assert pid is not None and pid_exists(pid)
    worker.close()                      # returns: no hang
    assert not pid_exists(pid)          # no orphan left running
    outcome = events.outcome(timeout=0)
    assert not outcome.ok and 'stopped' in outcome.error
    assert not worker.start(PARAMS, Events())      # closed for good
    worker.close()                      # idempotent


def test_a_killed_owner_leaves_no_worker_behind(tmp_path):
    # The owner dies without close() (SIGKILL): the kernel kills its worker (Linux).
    script = tmp_path / 'owner.py'
    script.write_text(
        'import sys, threading, time\n'
        'import workspace_faults\n'
        'from cdsm_ros.workspace_worker import WorkspaceWorker\n'
        'w = WorkspaceWorker(compute=workspace_faults.block_forever)\n'
        'got = threading.Event()\n'
        'w.start({}, lambda e: got.set())\n'
        'got.wait(60)\n'
        'print(w.pid, flush=True)\n'
        'threading.Event().wait()\n')
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(Path(__file__).parent), os.environ.get('PYTHONPATH', '')]))
    owner = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True,
                             env=env)
    try:
        pid = int(owner.stdout.readline())
        assert pid_exists(pid) and os.getsid(pid) == pid      # a session of its own
        owner.kill()
        owner.wait(30)
        wait_until(lambda: not pid_exists(pid), 30, 'the orphaned worker to die')
    finally:
        owner.kill()
        owner.wait(30)


def test_a_job_that_cannot_be_sent_is_answered():
    worker = WorkspaceWorker(compute=lambda params, progress=None: None)    # not picklable
    try:
        events = Events()
        worker.start(PARAMS, events)
        outcome = events.outcome()
        assert not outcome.ok and "could not run: AttributeError: Can't pickle" in outcome.error
    finally:
        worker.close()


def test_the_worker_modules_do_not_import_rclpy():
    code = ('import sys, cdsm_ros.workspace_worker, cdsm_ros.workspace_markers; '
            "sys.exit('rclpy' in sys.modules)")
    assert subprocess.run([sys.executable, '-c', code], timeout=60).returncode == 0


def test_points_are_float64_rows():
    # The published subset keeps rows whole and in order.
    pts = np.arange(30.0).reshape(10, 3)
    assert_array_equal(even_subset(pts, 4), pts[[0, 3, 6, 9]])
    assert even_subset(pts, 10) is pts
