"""Benchmark the idle cost of the suite: CPU of each process at rest, against an empty node.

The suite is started as a new user starts it, with the default params file
(``config/cdsm.yaml``: simulated drives in the actuator process, 100 Hz control rate):

- ``separate``: ``actuator_node``, ``kinematics_node``, ``workspace_node`` and
  ``tip_controller``, one process each, as ``launch/cdsm.launch.py`` starts them (the
  installed executables in ``lib/cdsm_ros``, ``--ros-args --params-file config/cdsm.yaml``);
- ``bringup``: the whole suite in one process;
- ``run``: ``cdsm run --params config/cdsm.yaml`` (``make run``: the suite in one process
  and the paper's table played through it) serving at rest after the table;
- ``baseline``: a process that only spins an empty rclpy node on a SingleThreadedExecutor.

Each layout runs alone, in a private ``ROS_DOMAIN_ID`` with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a namespace of its own. Once it is up (a
probe node got a ``tip_pose`` and the workspace's start-up cloud, or saw the empty node and
the tip controller, and
no process has a child left: the start-up computation's worker) the probe leaves, the suite is
left alone for ``--settle`` s, then the CPU time of each process (utime + stime of all its
threads and of its children, from ``/proc/<pid>/stat``) is taken over ``--seconds`` s of
wall time. Nothing commands the suite: it is at rest, drives enabled and holding.

Reported per process: % of one core and the ratio to the empty node; per layout the total,
its ratio and ``goal_met`` (total under ``GOAL`` % of one core, the issue's goal), and
``reference_loop_ms``, the CPU time of a fixed Python loop run during the window: on a
shared virtual machine the same work costs up to 1.7x more CPU from one minute to the next,
and the idle % with it. ``--repeats N`` runs every layout N times, interleaved, and reports
the medians (``total_runs``: each run's total).
``--executors`` also runs the layouts on a chosen executor (``single_threaded``: rclpy's
SingleThreadedExecutor; ``events``: rclpy's EventsExecutor), through this file's ``--run``
mode, which runs the node classes through :func:`cdsm_ros.ros.runtime.run` as the
executables' ``main`` do: in ``separate``, every node process on it (a node that cannot run
on it is reported under ``failed``, with its last output line); in ``bringup``, one thread
per node, each on it unless the node's class names its own executor
(:func:`cdsm_ros.ros.runtime.node_executor`). ``default`` is the executables as installed.

Run: ``.venv/bin/python bench/bench_idle.py [--seconds S] [--repeats N] [--layouts separate
bringup run] [--executors default events single_threaded]``. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Optional, Sequence

HERE = Path(__file__).resolve().parent
PARAMS = HERE.parent / 'config' / 'cdsm.yaml'
#: Where ``ros2 run cdsm_ros <executable>`` finds the executables (``make setup``'s venv).
EXECUTABLES = Path(sys.prefix) / 'lib' / 'cdsm_ros'

#: The issue's goal: the idle suite under this % of one core.
GOAL = 10.0

#: The processes of each layout (executable names).
LAYOUTS: Dict[str, Sequence[str]] = {
    'baseline': ('empty_node',),
    'separate': ('actuator_node', 'kinematics_node', 'workspace_node', 'tip_controller'),
    'bringup': ('bringup',),
    'run': ('cdsm_run',),
}

#: Executor choices of ``--executors`` ('default': the executables as installed).
EXECUTOR_CHOICES = ('default', 'single_threaded', 'events')

#: Longest wait for a layout to come up, and for a process to exit after SIGINT [s].
UP_TIMEOUT = 90.0
EXIT_TIMEOUT = 20.0

_CLOCK_TICKS = os.sysconf('SC_CLK_TCK')

#: Seconds between two runs of :func:`reference_loop` during a window.
REFERENCE_EVERY = 5.0


def reference_loop() -> float:
    """CPU time [s] of a fixed pure-Python loop: how fast the machine is right now.

    On a shared virtual machine the same work takes up to 1.7x the CPU time from one minute
    to the next (seen here); a layout's idle % moves with it, so each window reports this.
    """
    start = time.process_time()
    sum(i * i for i in range(200_000))
    return time.process_time() - start


# --- the processes (``--run`` mode: a node process on a chosen executor) ------------------

def _executor_factory(name: str):
    """Return the executor class (called with ``context=``) for a choice of ``--executors``."""
    if name == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor


def _empty_node(executor: str) -> int:
    """Spin an empty node until SIGINT: the baseline (what any rclpy process costs at rest)."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.node import Node
    rclpy.init()
    node = Node('empty_node')
    spinner = _executor_factory(executor)()
    spinner.add_node(node)
    try:
        spinner.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        spinner.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def run_node(name: str, executor: str, args: List[str]) -> int:
    """Run one process of a layout (``name``) on ``executor``, as its executable would."""
    if name == 'empty_node':
        return _empty_node(executor)
    from cdsm_ros.ros import runtime
    factory = _executor_factory(executor)
    if name == 'bringup':
        from cdsm_ros.ros.bringup import create_nodes
        return runtime.run([create_nodes], args, name='bringup', executor_factory=lambda
                           context=None: runtime.NodeThreadsExecutor(context, factory))
    from cdsm_ros.ros.actuator_node import ActuatorNode
    from cdsm_ros.ros.kinematics_node import KinematicsNode
    from cdsm_ros.ros.tip_controller import TipController
    from cdsm_ros.ros.workspace_node import WorkspaceNode
    node = {'actuator_node': ActuatorNode, 'kinematics_node': KinematicsNode,
            'workspace_node': WorkspaceNode, 'tip_controller': TipController}[name]
    return runtime.run([node], args, command=name, executor_factory=factory)


def command(name: str, executor: str, namespace: str) -> List[str]:
    """Return the command line of one process of a layout, its nodes in ``namespace``.

    ``cdsm run`` takes no ROS arguments but its params file: its nodes are in ``/`` and it
    runs as installed whatever ``executor`` says.
    """
    if name == 'cdsm_run':
        return [str(Path(sys.prefix) / 'bin' / 'cdsm'), 'run', '--params', str(PARAMS)]
    if executor == 'default' and name != 'empty_node':
        head = [str(EXECUTABLES / name)]
    else:
        chosen = 'single_threaded' if executor == 'default' else executor
        head = [sys.executable, str(Path(__file__).resolve()), '--run', name,
                '--executor', chosen]
    return [*head, '--ros-args', '--params-file', str(PARAMS), '-r', f'__ns:={namespace}']


def cpu_seconds(pid: int) -> float:
    """CPU time of a process [s]: user + system, all threads, with its waited-for children."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    # fields[0] is the state (field 3 of proc(5)): utime, stime, cutime, cstime are 14-17.
    return sum(int(f) for f in fields[11:15]) / _CLOCK_TICKS


def _descendants(pid: int) -> List[int]:
    """Return the living descendants of ``pid`` (a workspace worker, if any)."""
    parents = {}
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                parents[int(entry.name)] = int(
                    (entry / 'stat').read_text().rsplit(')', 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
    found: List[int] = []
    frontier = {pid}
    while frontier:
        frontier = {child for child, parent in parents.items() if parent in frontier}
        found.extend(frontier)
    return found


def _children_cpu(pid: int) -> float:
    """CPU time of the living descendants of ``pid`` [s]."""
    total = 0.0
    for child in _descendants(pid):
        try:
            total += cpu_seconds(child)
        except OSError:
            pass
    return total


#: What shows that a process is up, seen by the probe: a topic message (or the node's name).
#: A tip pose needs the actuator (the lengths) and the kinematics node.
UP_SIGNS = {'actuator_node': 'tip_pose', 'kinematics_node': 'tip_pose',
            'workspace_node': 'workspace/points', 'bringup': 'workspace/points',
            'cdsm_run': 'workspace/points', 'empty_node': 'empty_node',
            'tip_controller': 'tip_controller'}
#: Processes that are up once their node is in the graph (they publish nothing at rest).
UP_BY_NAME = ('empty_node', 'tip_controller')
#: Processes that are up once their output says so too (``cdsm run``: the table is played).
UP_BY_OUTPUT = {'cdsm_run': 'serving:'}


def _wait_up(procs: Dict[str, subprocess.Popen], domain: int, namespace: str,
             timeout: float, logs: Path) -> None:
    """Wait until every process is up (:data:`UP_SIGNS`) or has exited (it failed).

    Up also means that no process has a child left (the workspace worker of
    ``compute_on_start`` has exited), and for :data:`UP_BY_OUTPUT` that its log (in
    ``logs``) has the line.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import PointCloud2

    context = Context()
    rclpy.init(context=context, domain_id=domain)
    probe = Node('idle_bench_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    seen = set()
    probe.create_subscription(PoseStamped, f'{namespace}/tip_pose',
                              lambda m: seen.add('tip_pose'), 1)
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         reliability=ReliabilityPolicy.RELIABLE)
    probe.create_subscription(PointCloud2, f'{namespace}/workspace/points',
                              lambda m: seen.add('workspace/points'), latched)

    def up() -> bool:
        names = probe.get_node_names_and_namespaces()
        seen.update(n for n in UP_BY_NAME if (n, namespace) in names)
        alive = {n for n, p in procs.items() if p.poll() is None}
        if alive != set(procs):
            # A process failed: wait only for what the others can show.
            pose = {'actuator_node', 'kinematics_node'}
            if not pose <= alive:
                alive -= pose
        if any(_descendants(procs[n].pid) for n in alive):
            return False
        if any(text not in (logs / f'{n}.log').read_text()
               for n, text in UP_BY_OUTPUT.items() if n in alive):
            return False
        return {UP_SIGNS[n] for n in alive} <= seen
    deadline = time.monotonic() + timeout
    try:
        while not up():
            if time.monotonic() > deadline:
                raise RuntimeError(f'not up after {timeout:g} s (seen {sorted(seen)})')
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown()
        probe.destroy_node()
        rclpy.try_shutdown(context=context)


def measure_layout(layout: str, executor: str, seconds: float, settle: float) -> dict:
    """Start a layout in a private domain, measure its idle CPU, stop it; return the numbers.

    A process that exits before the window (it cannot run on ``executor``) is reported under
    ``failed`` with the last line of its output; the others are measured.
    """
    names = LAYOUTS[layout]
    domain = random.randint(30, 101)        # 0..101: ports clear of the ephemeral range
    # A namespace of its own too: a test run that happens to share the domain cannot feed
    # this suite, nor be mistaken for it (cdsm run takes none: see command()).
    namespace = '' if layout == 'run' else f'/idle_bench_{random.getrandbits(32):08x}'
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain),
           'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'AMENT_PREFIX_PATH': sys.prefix,
           'RCUTILS_COLORIZED_OUTPUT': '0', 'PYTHONDONTWRITEBYTECODE': '1'}
    logs = tempfile.TemporaryDirectory(prefix='bench_idle_')
    procs: Dict[str, subprocess.Popen] = {}
    try:
        for name in names:
            with open(Path(logs.name) / f'{name}.log', 'w') as log:
                procs[name] = subprocess.Popen(
                    command(name, executor, namespace), env=env, stdout=log,
                    stderr=subprocess.STDOUT, start_new_session=True, cwd=HERE.parent)
        try:
            _wait_up(procs, domain, namespace, UP_TIMEOUT, Path(logs.name))
        except RuntimeError as exc:
            raise RuntimeError(f'{layout} ({executor}): {exc}; logs:\n' + _logs(logs.name))
        time.sleep(settle)
        failed = {n: _last_line(Path(logs.name) / f'{n}.log') for n, p in procs.items()
                  if p.poll() is not None}
        running = {n: p for n, p in procs.items() if n not in failed}
        start = {n: cpu_seconds(p.pid) + _children_cpu(p.pid) for n, p in running.items()}
        t0 = time.monotonic()
        reference = []
        while time.monotonic() - t0 < seconds:
            time.sleep(max(0.0, min(REFERENCE_EVERY, seconds - (time.monotonic() - t0))))
            reference.append(reference_loop())
        wall = time.monotonic() - t0
        used = {n: cpu_seconds(p.pid) + _children_cpu(p.pid) - start[n]
                for n, p in running.items()}
    finally:
        status = _stop(procs)
        logs.cleanup()
    pct = {n: round(100.0 * used[n] / wall, 2) for n in running}
    got = {'executor': executor, 'processes': pct, 'total': round(sum(pct.values()), 2),
           'exit_status': status, 'wall_s': round(wall, 2),
           'reference_loop_ms': round(1e3 * statistics.median(reference), 1)}
    if failed:
        got['failed'] = failed
    return got


def _last_line(path: Path) -> str:
    lines = [line for line in path.read_text().splitlines() if line.strip()]
    return lines[-1] if lines else ''


def _logs(folder: str) -> str:
    return '\n'.join(f'--- {p.name}\n{p.read_text()[-3000:]}' for p in Path(folder).iterdir())


def _stop(procs: Dict[str, subprocess.Popen]) -> Dict[str, Optional[int]]:
    """SIGINT every process (as Ctrl-C in ``ros2 launch``), then wait; SIGKILL a stuck one."""
    for proc in procs.values():
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    status: Dict[str, Optional[int]] = {}
    for name, proc in procs.items():
        try:
            status[name] = proc.wait(EXIT_TIMEOUT)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(EXIT_TIMEOUT)
            status[name] = None         # did not stop on SIGINT
    return status


def _summary(runs: List[dict], baseline: float) -> dict:
    """One layout's result: the last run's details, the medians over ``runs``."""
    got = dict(runs[-1])
    got['processes'] = {n: round(statistics.median(r['processes'][n] for r in runs
                                                   if n in r['processes']), 2)
                        for n in got['processes']}
    totals = [r['total'] for r in runs]
    got['total'] = round(statistics.median(totals), 2)
    if len(runs) > 1:
        got['total_runs'] = totals
        got['reference_loop_ms'] = [r['reference_loop_ms'] for r in runs]
    got['ratio_to_baseline'] = {n: round(v / baseline, 1) for n, v in got['processes'].items()}
    got['total_ratio_to_baseline'] = round(got['total'] / baseline, 1)
    got['goal_met'] = got['total'] < GOAL and not any('failed' in r for r in runs)
    return got


def main(argv=None) -> dict:
    """Run the benchmark and print the JSON result."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=30.0,
                        help='measurement window per layout [s] (default 30)')
    parser.add_argument('--settle', type=float, default=3.0,
                        help='rest between the layout being up and the window [s]')
    parser.add_argument('--layouts', nargs='+', default=['separate', 'bringup', 'run'],
                        choices=[k for k in LAYOUTS if k != 'baseline'],
                        help='suite layouts to measure (the baseline always runs)')
    parser.add_argument('--executors', nargs='+', default=['default'],
                        choices=EXECUTOR_CHOICES, help='executor of the node processes')
    parser.add_argument('--repeats', type=int, default=1,
                        help='runs of each layout, interleaved; the median is reported')
    parser.add_argument('--run', help=argparse.SUPPRESS)           # one process (internal)
    parser.add_argument('--executor', default='default', help=argparse.SUPPRESS)
    argv = list(sys.argv[1:] if argv is None else argv)
    split = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    args = parser.parse_args(argv[:split])
    if args.run:
        raise SystemExit(run_node(args.run, args.executor, argv[split:]))

    base = measure_layout('baseline', 'single_threaded', args.seconds, args.settle)
    baseline = max(base['total'], 100.0 / _CLOCK_TICKS / args.seconds)   # >= one tick
    runs: Dict[str, List[dict]] = {}
    for _ in range(max(1, args.repeats)):
        for executor in args.executors:
            for layout in args.layouts:
                if layout == 'run' and executor != 'default':
                    continue                    # cdsm run takes no executor choice
                key = layout if executor == 'default' else f'{layout}/{executor}'
                runs.setdefault(key, []).append(
                    measure_layout(layout, executor, args.seconds, args.settle))
    layouts = {key: _summary(got, baseline) for key, got in runs.items()}
    result = {
        'seconds': args.seconds, 'cpus': os.cpu_count(),
        'unit': '% of one core', 'goal_pct': GOAL,
        'baseline_empty_node_pct': base['total'],
        'layouts': layouts,
        'goal_met': all(v['goal_met'] for v in layouts.values()),
    }
    print(json.dumps(result, indent=2))
    return result


if __name__ == '__main__':
    main()
