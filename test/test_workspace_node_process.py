"""workspace_node as its own process (the installed executable): answers, stops, refuses."""

import os
from pathlib import Path
import signal
import subprocess
import sys
import threading

from std_srvs.srv import Trigger
from test_workspace_worker import pid_exists
from waits import wait_until

from cdsm_ros.workspace_box import SAMPLES_MAX

#: As ``ros2 run cdsm_ros workspace_node`` starts it (rclpy's SingleThreadedExecutor).
EXE = Path(sys.prefix) / 'lib' / 'cdsm_ros' / 'workspace_node'


class NodeProcess:
    """The node executable in a session of its own, its output collected by a thread."""

    def __init__(self, *ros_args):
        self.proc = subprocess.Popen([str(EXE), '--ros-args', *ros_args],
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, start_new_session=True)
        self.lines = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line)

    @property
    def output(self):
        return ''.join(self.lines)

    def wait(self, timeout):
        """Wait for the exit; return the status and the whole output."""
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f'no exit in {timeout} s; output:\n{self.output}') from None
        self._reader.join(10)
        return self.proc.returncode, self.output

    def kill(self):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(10)


def descendants(pid):
    """Return the pids of every living descendant of ``pid`` (from /proc)."""
    parents = {}
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / 'stat').read_text().rsplit(')', 1)[1].split()
            except OSError:
                continue
            parents[int(entry.name)] = int(fields[1])
    found, frontier = set(), {pid}
    while frontier:
        frontier = {child for child, parent in parents.items() if parent in frontier}
        found |= frontier
    return {p for p in found if pid_exists(p)}


def call_compute(ros, timeout):
    client = ros.node('ws_client').create_client(Trigger, '/workspace_node/compute')
    ros.spin_until(client.service_is_ready, 30, 'the ~/compute service of the process')
    future = client.call_async(Trigger.Request())
    ros.spin_until(future.done, timeout, 'the answer of the node process')
    return future.result()


def test_compute_answers_then_sigint_exits_cleanly(ros):
    node = NodeProcess('-p', 'workspace.samples:=20000', '-p', 'workspace.compute_on_start:=false')
    try:
        response = call_compute(ros, 60)
        assert response.success, response.message
        assert '"reach": 0.105' in response.message
        node.proc.send_signal(signal.SIGINT)
        status, out = node.wait(30)
    finally:
        node.kill()
    assert status == 0, out
    assert 'Traceback' not in out and 'from 20386 samples' in out


def test_ctrl_c_during_a_computation_stops_the_worker(ros):
    # The largest allowed computation takes ~13 s; Ctrl-C (to the whole process group, as a
    # terminal sends it) must stop it rather than wait, and leave no process behind.
    node = NodeProcess('-p', f'workspace.samples:={SAMPLES_MAX}',
                       '-p', 'workspace.compute_on_start:=false')
    try:
        client = ros.node('ws_client').create_client(Trigger, '/workspace_node/compute')
        ros.spin_until(client.service_is_ready, 30, 'the ~/compute service of the process')
        client.call_async(Trigger.Request())
        ros.spin_until(lambda: descendants(node.proc.pid), 30, 'the worker process')
        children = descendants(node.proc.pid)
        os.killpg(node.proc.pid, signal.SIGINT)
        status, out = node.wait(30)
        wait_until(lambda: not any(pid_exists(p) for p in children), 30,
                   f'the worker processes {children} to end')
    finally:
        node.kill()
    assert status == 0, out
    assert 'Traceback' not in out and 'samples in' not in out      # stopped, not finished


def test_a_bad_params_file_stops_the_node_with_one_line(tmp_path):
    params = tmp_path / 'bad.yaml'
    params.write_text('workspace_node:\n  ros__parameters:\n    workspace:\n'
                      '      boundary_grid: 1\n')
    node = NodeProcess('--params-file', str(params))
    try:
        status, out = node.wait(60)
    finally:
        node.kill()
    assert status == 1, out
    lines = [line for line in out.splitlines() if line.strip()]
    assert len(lines) == 1, out
    assert 'workspace.boundary_grid = 1 is not allowed: 0 (no boundary grid) or an integer ' \
           '>= 2' in lines[0]
