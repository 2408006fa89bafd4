"""workspace_node: reach and volume statistics of the tip workspace, on request.

``~/compute`` (std_srvs/Trigger) samples the actuator space within the configured limits,
runs the model, and answers with ``success`` and a JSON ``message``: the statistics (see
:func:`cdsm_ros.kinematics.workspace.compute_workspace`; SI units), or ``{"error": ...}``
with ``success`` false for any failure. The computation runs in a worker process
(:mod:`cdsm_ros.workspace_worker`), so in a one-process suite it cannot take the GIL from
the other nodes (the actuator's control loop); this process only receives the statistics,
the published points and the serialized markers. A guard condition, triggered when the
worker reports, hands the result to the executor, which completes the request: that wakes
any executor (a future completed from another thread alone does not wake a
SingleThreadedExecutor). A request that arrives while a computation runs (one of another
client, or the one ``workspace.compute_on_start`` starts) waits for it and gets its answer:
the statistics of the parameters that computation started with. Progress is logged at most
once per quarter of the samples.

Parameters are checked when set (``ros2 param set``, ``ros2 param load``) and at start-up,
by building what ``~/compute`` builds (:func:`cdsm_ros.workspace_box.prepare`): a bad value
is refused with the parameter, the value and what is allowed, and a bad params file stops
the node at start with one line.

The sampled tip points go out on ``workspace/points`` (PointCloud2, at most
``workspace.cloud_max_points``) and the ellipsoid and hull on ``workspace/markers``, both
transient-local so a late RViz still gets them, in ``frame_prefix + base_frame``
(``arm1/`` -> ``arm1/cdsm_base``, as the kinematics node names it).

The spool parameters (``actuation.spool_radius``, ``winding_sign``, ``rest_length``,
``zero_angle``, ``angle_min``, ``angle_max``) follow the actuator: the node listens to
``/parameter_events`` and, when the node ``actuator_name`` (resolved in this node's
namespace, like a topic name) declares or changes one of them (``~/zero`` stores the new
zero in the actuator's ``actuation.zero_angle``), takes the new values (checked as any
change is) and logs one line. Set from anywhere else they are refused: the actuator and the
params file are where they come from, so the two nodes cannot disagree.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
import json
import threading
from typing import Deque, Dict, List, Optional

from geometry_msgs.msg import Point, Pose, Quaternion, Vector3
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from rclpy.qos import ReliabilityPolicy
from rclpy.task import Future
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import ColorRGBA, Header
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from cdsm_ros import topics
from cdsm_ros.kinematics.workspace import WorkspaceResult
from cdsm_ros.params import FRAMES, WORKSPACE, WORKSPACE_NODE
from cdsm_ros.ros.actuator_follow import ActuatorFollower, SPOOL_FOLLOWED
from cdsm_ros.ros.conversions import point_cloud
from cdsm_ros.ros.node_support import actuation_parameter_docs, robot_parameter_docs
from cdsm_ros.ros.node_support import spec_parameter_docs
from cdsm_ros.ros.parameters import declare_actuation_parameters, declare_robot_parameters
from cdsm_ros.ros.parameters import declare_spec
from cdsm_ros.ros.runtime import run
from cdsm_ros.ros.tf import frame_problem
from cdsm_ros.workspace_box import prepare, SPOOL_PARAMS
from cdsm_ros.workspace_markers import marker_specs, stamp_marker_array
from cdsm_ros.workspace_worker import Event, Outcome, Progress, WorkspaceWorker

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)

#: The frame parameters the node declares (of :data:`cdsm_ros.params.FRAMES`).
FRAME_PARAMS = ('base_frame', 'frame_prefix')


def workspace_markers(result: WorkspaceResult, header: Header) -> MarkerArray:
    """Ellipsoid (SPHERE), convex hull (TRIANGLE_LIST) and MVEE (SPHERE) markers of a result.

    The message the node publishes, built from rclpy objects (the node itself publishes the
    same message serialized by its worker, :mod:`cdsm_ros.workspace_markers`).
    """
    markers = []
    for spec in marker_specs(result.stats, result.hull_triangles):
        x, y, z = spec.position
        qx, qy, qz, qw = spec.orientation
        sx, sy, sz = spec.scale
        r, g, b, a = spec.color
        marker = Marker(header=header, ns=spec.ns, id=spec.marker_id, type=spec.marker_type,
                        action=Marker.ADD,
                        pose=Pose(position=Point(x=x, y=y, z=z),
                                  orientation=Quaternion(x=qx, y=qy, z=qz, w=qw)),
                        scale=Vector3(x=sx, y=sy, z=sz), color=ColorRGBA(r=r, g=g, b=b, a=a))
        marker.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
                         for p in spec.points]
        markers.append(marker)
    return MarkerArray(markers=markers)


@dataclass
class _Job:
    """A running computation: its parameters and the futures its requesters await."""

    params: Dict[str, object]
    waiting: List[Future] = field(default_factory=list)


class WorkspaceNode(Node):
    """Serve ``~/compute`` and publish the latest workspace.

    Attributes
    ----------
    worker : WorkspaceWorker
        Runs the computations (stopped by :meth:`destroy_node`).
    last_result : WorkspaceResult or None
        The last published result (``points``: the published cloud, at most
        ``workspace.cloud_max_points`` of the tip points).
    """

    #: Its executor (:func:`~cdsm_ros.ros.runtime.node_executor`): ``~/compute`` awaits a
    #: future and the worker wakes the node through a guard condition, neither of which the
    #: pinned rclpy's EventsExecutor has ('Guard conditions not supported'). At rest the
    #: node has nothing to wake for (no timer; ``/parameter_events`` only on a change).
    EXECUTOR = SingleThreadedExecutor

    def __init__(self, **kwargs) -> None:
        super().__init__('workspace_node', **kwargs)
        self._params: Dict[str, object] = declare_robot_parameters(self)
        self._params.update(declare_spec(self, WORKSPACE))
        # Not read_only in the descriptor (that would refuse this node's own updates too):
        # _on_set_parameters refuses every set but the ones its ActuatorFollower makes.
        self._params.update(declare_actuation_parameters(self, SPOOL_PARAMS, read_only=False))
        self._params.update(declare_spec(self, FRAMES, FRAME_PARAMS))
        self._params.update(declare_spec(self, WORKSPACE_NODE))
        try:
            self._check(self._current_params())     # a bad params file: one line, no start
        except (TypeError, ValueError) as exc:
            raise ValueError(f'{self.get_name()}: {exc}') from None
        actuator = str(self._params.pop('actuator_name'))
        self._follower = ActuatorFollower(self, actuator, SPOOL_FOLLOWED)
        #: Fully qualified name of the node whose spool parameters this one follows.
        self.actuator_fqn = self._follower.actuator_fqn
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._pub_points = self.create_publisher(PointCloud2, topics.WORKSPACE_POINTS, LATCHED)
        self._pub_markers = self.create_publisher(MarkerArray, topics.WORKSPACE_MARKERS,
                                                  LATCHED)
        # Reentrant: an awaiting coroutine keeps a mutually exclusive group busy until it
        # returns, which would queue a second request behind the running computation.
        self.create_service(Trigger, '~/compute', self._on_compute,
                            callback_group=ReentrantCallbackGroup())
        self.worker = WorkspaceWorker()
        self._job_lock = threading.Lock()
        self._job: Optional[_Job] = None
        self._events: Deque[Event] = deque()
        # Triggered by the worker's thread; its callback runs in the executor and completes
        # the request's future there.
        self._wake = self.create_guard_condition(self._on_worker_events)
        self.last_result: Optional[WorkspaceResult] = None
        self._start_timer = None
        if self._params['workspace.compute_on_start']:
            self._start_timer = self.create_timer(0.0, self._compute_on_start)

    @property
    def busy(self) -> bool:
        """True from the start of a computation until its requests are completed."""
        return self._job is not None

    @property
    def requests_waiting(self) -> int:
        """How many ``~/compute`` requests wait for the running computation (0: none runs)."""
        job = self._job
        return len(job.waiting) if job is not None else 0

    def _current_params(self) -> Dict[str, object]:
        # Parameters are re-read on every request: `ros2 param set` then `~/compute` works.
        return {name: self.get_parameter(name).value for name in self._params}

    @staticmethod
    def _check(params: Dict[str, object]) -> None:
        """Raise ValueError (naming the parameter) unless ``~/compute`` can use ``params``."""
        prepare(params)
        for name in ('base_frame', 'frame_prefix', 'actuator_name'):
            if name not in params:
                continue
            problem = frame_problem(name, params[name]) if name != 'actuator_name' else \
                (None if isinstance(params[name], str) and params[name].strip('/') else
                 f'{name} = {params[name]!r} is not allowed: a node name')
            if problem:
                raise ValueError(problem)

    @property
    def frame_id(self) -> str:
        """The frame id of the outputs: ``frame_prefix + base_frame``."""
        return self._frame_id(self._current_params())

    @staticmethod
    def _frame_id(params: Dict[str, object]) -> str:
        return str(params['frame_prefix']) + str(params['base_frame'])

    def _on_set_parameters(self, parameters: List[Parameter]) -> SetParametersResult:
        # The would-be parameter set: the current values with all the proposed changes, so
        # that related values (cable_length_min and _max) can change together.
        refused = self._follower.refusal(parameters)
        if refused is not None:
            return refused
        values = self._current_params()
        for parameter in parameters:
            if parameter.name in values:
                values[parameter.name] = parameter.value
        try:
            self._check(values)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        except Exception as exc:    # noqa: B902 - refuse, never break the parameter service
            return SetParametersResult(successful=False,
                                       reason=f'{type(exc).__name__}: {exc}')
        return SetParametersResult(successful=True)

    def _compute_on_start(self) -> None:
        self._start_timer.cancel()
        self.destroy_timer(self._start_timer)
        self._start_worker(None)

    def _start_worker(self, future: Optional[Future]) -> None:
        """Complete ``future`` with the outcome of a computation: a new one, or the running one.

        ``None``: start a computation (if none runs) that no request waits for yet.
        """
        with self._job_lock:
            job = self._job
            if job is not None:
                if future is not None:
                    job.waiting.append(future)      # completed by the running computation
                return
            params = self._current_params()
            self._job = _Job(params, [future] if future is not None else [])
        started = self.worker.start(params, self._deliver,
                                    cloud_max_points=int(params['workspace.cloud_max_points']),
                                    frame_id=self._frame_id(params))
        if not started:
            self._finish(Outcome(error='the workspace worker is closed (the node is shutting '
                                       'down)'))

    def _deliver(self, event: Event) -> None:
        """Take a worker event (on the worker's thread) and wake the executor."""
        self._events.append(event)
        try:
            self._wake.trigger()
        except Exception:       # noqa: B902 - the node is being destroyed: nobody waits
            pass

    def _on_worker_events(self) -> None:
        while self._events:
            event = self._events.popleft()
            if isinstance(event, Progress):
                self.get_logger().info(f'workspace: {event.done}/{event.total} samples '
                                       f'({100 * event.done // event.total}%)')
            else:
                self._finish(event)

    def _finish(self, outcome: Outcome) -> None:
        """Publish a result (or log the error) and complete the waiting request."""
        job = self._job
        if outcome.ok:
            try:
                self._publish(outcome, job.params if job is not None else
                              self._current_params())
            except Exception as exc:   # noqa: B902 - the request must still be answered
                outcome = Outcome(error=f'the workspace was computed but not published: '
                                        f'{type(exc).__name__}: {exc}', pid=outcome.pid)
        if not outcome.ok:
            self.get_logger().error(f'workspace not computed: {outcome.error}')
        with self._job_lock:
            self._job = None
            waiting = job.waiting if job is not None else []
        for future in waiting:
            if not future.done():
                future.set_result(outcome)

    def _publish(self, outcome: Outcome, params: Dict[str, object]) -> None:
        result = outcome.result
        header = Header(stamp=self.get_clock().now().to_msg(), frame_id=self._frame_id(params))
        self._pub_points.publish(point_cloud(result.points, header))
        # Serialized by the worker: a big hull as Python messages costs ~90 ms of GIL here.
        self._pub_markers.publish(stamp_marker_array(
            outcome.markers, outcome.marker_stamps, header.stamp.sec, header.stamp.nanosec))
        self.last_result = result
        s = result.statistics
        rss = f', peak RSS {outcome.peak_rss / 1e6:.0f} MB' if outcome.peak_rss else ''
        self.get_logger().info(
            f'workspace: reach {s.reach:.5f} m, hull {s.convex_hull.volume:.4g} m^3, '
            f'ellipsoid {s.ellipsoid.volume:.4g} m^3 from {s.samples.valid} '
            f'samples in {s.elapsed_s:.2f} s (worker process {outcome.pid}{rss})')

    async def _on_compute(self, request: Trigger.Request,
                          response: Trigger.Response) -> Trigger.Response:
        future = Future()
        self._start_worker(future)
        outcome = await future      # the executor serves other callbacks meanwhile
        response.success = outcome.ok
        # The statistics' JSON form (WorkspaceStats.to_json), as the worker sent it.
        response.message = json.dumps(outcome.result.stats if outcome.ok
                                      else {'error': outcome.error})
        return response

    def destroy_node(self):
        """Stop a running computation (its worker process) and destroy the node."""
        self.worker.close()
        return super().destroy_node()


#: The parameters as the node declares them, for ``workspace_node --help``.
HELP_PARAMETERS = {'workspace_node': [
    *robot_parameter_docs(), *spec_parameter_docs(WORKSPACE),
    *actuation_parameter_docs(SPOOL_PARAMS, read_only=False),
    *spec_parameter_docs(FRAMES, FRAME_PARAMS), *spec_parameter_docs(WORKSPACE_NODE),
]}


def main(args=None) -> int:
    """Run workspace_node (``--help`` for the usage)."""
    return run([WorkspaceNode], args, command='workspace_node')     # on WorkspaceNode.EXECUTOR


if __name__ == '__main__':
    raise SystemExit(main())
