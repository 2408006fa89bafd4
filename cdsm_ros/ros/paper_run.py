"""The main job: the paper's Table 1 played through the motors of the running suite.

For each of the paper's four cable sets: cable lengths -> ``cable_length_commands`` ->
actuator node (spool mapping -> motor angles -> CAN) -> drives (simulated or real) ->
measured encoder positions -> ``cable_lengths`` -> kinematics node -> ``tip_pose``. A set is
measured once the measured cable lengths have settled on the command; the tip pose reported
is the first one computed from a settled ``cable_lengths`` message, matched by stamp (the
kinematics node keeps the input's stamp), and it is reported with those very lengths.

:func:`run_suite` is ``cdsm run``'s ROS part: the whole suite in this process (as
``bringup``), the table played beside the executor, then serving until a signal, through
:class:`cdsm_ros.ros.runtime.Runtime`.
"""

from __future__ import annotations

import threading
import time
from typing import Callable, Dict, List, Optional

from geometry_msgs.msg import PoseStamped
import numpy as np
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.context import Context
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from cdsm_ros import topics
from cdsm_ros.kinematics.paper import PAPER_MEAN_ERROR_MM, PAPER_TABLE_1
from cdsm_ros.ros.bringup import create_nodes
from cdsm_ros.ros.runtime import NodeThreadsExecutor, Runtime, SHUTDOWN_TIMEOUT
from cdsm_ros.ros.runtime import STARTUP_ERRORS

SETTLE_TOLERANCE = 1e-6   # m: measured within 1 um of the command ...
SETTLE_SPEED = 1e-5       # m/s: ... and at rest
HISTORY = 500             # messages kept per topic (5 s of cable_lengths at 100 Hz)


class TableCancelled(Exception):
    """The table was stopped (:meth:`PaperTableRunner.cancel`) before it was complete."""


def _stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class PaperTableRunner(Node):
    """Command cable sets and collect the measured lengths and tip poses."""

    def __init__(self, cable_names: List[str], **kwargs) -> None:
        super().__init__('paper_table_runner', **kwargs)
        self._names = list(cable_names)
        self._cond = threading.Condition()
        self._cancelled = False
        self._lengths: Dict[int, JointState] = {}      # recent inputs by stamp [ns]
        self._tips: Dict[int, PoseStamped] = {}        # recent tip poses by stamp [ns]
        self._pub = self.create_publisher(Float64MultiArray, topics.CABLE_LENGTH_COMMANDS, 10)
        # Reentrant (the state is guarded by the condition): in one mutually exclusive group
        # the 100 Hz cable_lengths, created first, would always win and starve tip_pose.
        group = ReentrantCallbackGroup()
        self._inputs = [
            self.create_subscription(JointState, topics.CABLE_LENGTHS, self._on_lengths, 10,
                                     callback_group=group),
            self.create_subscription(PoseStamped, topics.TIP_POSE, self._on_tip, 10,
                                     callback_group=group)]

    def _store(self, table: Dict[int, object], msg) -> None:
        with self._cond:
            table[_stamp_ns(msg.header.stamp)] = msg
            if len(table) > HISTORY:
                table.pop(min(table))
            self._cond.notify_all()

    def _on_lengths(self, msg: JointState) -> None:
        self._store(self._lengths, msg)

    def _on_tip(self, msg: PoseStamped) -> None:
        self._store(self._tips, msg)

    def finish(self) -> None:
        """Drop the table's subscriptions once it is played.

        Kept while the suite serves, they made the kinematics node (which builds its outputs
        only while something subscribes) compute a tip pose for every ``cable_lengths``
        message, for nobody: ``cdsm run`` at rest took 24 % of a core on a 2-core machine.

        Called from the table's thread: the subscriptions are destroyed by the runner's
        executor, in its thread. Destroyed from here while it was adding their event
        handlers to its wait set, rclpy raised "cannot use Destroyable because destruction
        was requested" in that thread, and the suite stopped.
        """
        executor = self.executor
        if executor is None:
            self._drop_inputs()
        else:
            executor.create_task(self._drop_inputs)
        with self._cond:
            self._lengths.clear()
            self._tips.clear()

    def _drop_inputs(self) -> None:
        inputs, self._inputs = self._inputs, []
        for subscription in inputs:
            self.destroy_subscription(subscription)

    def cancel(self) -> None:
        """Stop the table: a :meth:`measure` waiting (or called later) raises TableCancelled.

        Called from another thread (the shutdown), so the table's thread ends within one
        condition wait and before the node is destroyed.
        """
        with self._cond:
            self._cancelled = True
            self._cond.notify_all()

    def _wait(self, predicate: Callable[[], object], deadline: float, what: str):
        with self._cond:
            while True:
                if self._cancelled:
                    raise TableCancelled(f'stopped while waiting for {what}')
                value = predicate()
                if value:
                    return value
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f'timed out waiting for {what}')
                self._cond.wait(min(left, 0.1))

    def measure(self, lengths_m: np.ndarray, timeout: float = 15.0) -> Dict[str, object]:
        """Command one cable set and return the settled measurement.

        Returns
        -------
        dict
            ``measured`` cable lengths [m], ``tip`` position [m], ``stamp_ns`` of the input.

        Raises
        ------
        TimeoutError
            No settled measurement within ``timeout`` s.
        TableCancelled
            :meth:`cancel` was called.
        """
        deadline = time.monotonic() + timeout
        self._wait(lambda: self._pub.get_subscription_count() > 0, deadline,
                   'the actuator node to subscribe to cable_length_commands')
        with self._cond:
            # Under the lock: cancel() then the shutdown cannot come in between the check and
            # the publish (a publish on a destroyed node fails).
            if self._cancelled:
                raise TableCancelled('stopped before a cable set was commanded')
            self._pub.publish(Float64MultiArray(data=[float(v) for v in lengths_m]))

        def is_settled(msg: JointState) -> bool:
            pos, vel = np.array(msg.position), np.array(msg.velocity)
            return list(msg.name) == self._names and pos.shape == lengths_m.shape and \
                np.max(np.abs(pos - lengths_m)) <= SETTLE_TOLERANCE and \
                (vel.size == 0 or np.max(np.abs(vel)) <= SETTLE_SPEED)

        def settled_since():
            latest = max(self._lengths, default=None)
            return latest if latest is not None and is_settled(self._lengths[latest]) else None
        since = self._wait(settled_since, deadline,
                           f'the measured cable lengths to settle on {lengths_m.tolist()} m')

        def settled_tip():
            for stamp in sorted(t for t in self._tips if t >= since):
                msg = self._lengths.get(stamp)
                if msg is not None and is_settled(msg):
                    return stamp
            return None
        stamp = self._wait(settled_tip, deadline,
                           'a tip pose computed from the settled cable lengths')
        p = self._tips[stamp].pose.position
        return {'measured': list(self._lengths[stamp].position), 'tip': [p.x, p.y, p.z],
                'stamp_ns': stamp}


def play_table(runner: PaperTableRunner, emit: Callable[[str], None],
               timeout: float = 15.0) -> List[Dict[str, object]]:
    """Play the four cable sets, emitting one formatted line per set; return the rows."""
    emit('Paper Table 1 through the motors: cable lengths -> motor angles -> CAN -> drives '
         '-> measured lengths -> PCC model')
    emit(f'{"set":>3}  {"commanded [mm]":>20}  {"measured [mm]":>20}  '
         f'{"tip x, y, z [mm]":>26}  {"dist [mm]":>9}  {"paper [mm]":>10}')
    rows = []
    for i, (cables_mm, paper_error) in enumerate(PAPER_TABLE_1):
        got = runner.measure(np.array(cables_mm) * 1e-3, timeout)
        measured = np.array(got['measured'])
        tip = np.array(got['tip'])
        # Straight-backbone point (0, 0, l) with l the mean of the measured lengths (eq. 4).
        distance = float(np.linalg.norm(tip - [0.0, 0.0, measured.mean()]))
        row = {'cables_mm': list(cables_mm), 'measured_mm': (measured * 1e3).tolist(),
               'tip_mm': (tip * 1e3).tolist(), 'distance_mm': distance * 1e3,
               'paper_error_mm': paper_error}
        rows.append(row)
        emit(f'{i + 1:>3}  {" ".join(f"{v:6.2f}" for v in cables_mm):>20}  '
             f'{" ".join(f"{v:6.2f}" for v in row["measured_mm"]):>20}  '
             f'{", ".join(f"{v:7.2f}" for v in row["tip_mm"]):>26}  '
             f'{row["distance_mm"]:9.2f}  {paper_error:10.2f}')
    mean = float(np.mean([r['distance_mm'] for r in rows]))
    emit(f'mean distance from the straight pose: {mean:.2f} mm (paper: '
         f'{PAPER_MEAN_ERROR_MM:.2f} mm "average error")')
    return rows


def run_suite(params: Optional[str] = None, *, once: bool = False, timeout: float = 15.0,
              out: Callable[[str], None] = print, err: Callable[[str], None] = print,
              name: str = 'cdsm run', twin: Optional[str] = None) -> int:
    """Start the suite, play the paper's table through the motors, then serve until a signal.

    A signal at any moment (start-up, the table, serving) stops the table's thread, the
    executor threads, the nodes (the actuator first: drives idle) and the context, in that
    order; then ``'<name>: stopped; drives idle'`` on stderr, as after ``once``.

    Parameters
    ----------
    params : str, optional
        ROS 2 params file for every node (default: the built-in defaults).
    once : bool
        End after the table instead of serving.
    timeout : float
        Longest wait for each cable set to settle [s].
    out : callable
        Takes each line for the user (the table, the serving notice).
    err : callable
        Takes the reason of a failure (a set that did not settle, a suite that cannot start).
    name : str
        The command's name in the drives line.
    twin : str, optional
        Params file of a twin: the suite gets a ``tracker_sim_node`` with it
        (:func:`~cdsm_ros.ros.bringup.create_nodes`).

    Returns
    -------
    int
        0 when played (or stopped by a signal), 1 after ``err`` was told why not.

    Raises
    ------
    ValueError
        A node refused a parameter (after the shutdown): bad input.
    """
    ros_args = ['--ros-args', '--params-file', params] if params else []
    context = Context()
    table_done = Future()
    status = 0
    with Runtime(name, ['cdsm'] + ros_args, context=context,
                 executor_factory=NodeThreadsExecutor, logger_name='cdsm') as rt:
        try:
            suite = rt.add(lambda: create_nodes(context=context, twin=twin))
            kinematics = next(n for n in suite if n.get_name() == 'kinematics_node')
            runner = rt.add(lambda: PaperTableRunner(kinematics.model.cable_names,
                                                     context=context))

            def job() -> None:
                # Waits on messages, so it runs beside the executor rather than in a callback.
                try:
                    play_table(runner, out, timeout)
                    runner.finish()
                    table_done.set_result(0)
                except TimeoutError as exc:
                    err(f'{exc}')
                    table_done.set_result(1)
                except TableCancelled:
                    pass                           # the shutdown stopped it

            def stop_table() -> None:
                # First at the end: the table's thread publishes through the runner node.
                runner.cancel()
                table.join(SHUTDOWN_TIMEOUT)

            table = threading.Thread(target=job, name='paper-table', daemon=True)
            table.start()
            rt.before_shutdown(stop_table)
            if rt.spin(table_done) and not rt.stop.requested:
                status = table_done.result()
                if status == 0 and not once:
                    out('serving: topics and services are up; Ctrl-C to stop')
                    rt.spin()
        except STARTUP_ERRORS as exc:
            if isinstance(exc, ValueError):
                raise                      # bad input: the caller's usage error
            err(f'{exc}')
            status = 1
    return status
