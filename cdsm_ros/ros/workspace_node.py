"""workspace_node: reach and volume statistics of the tip workspace, on request.

``~/compute`` (std_srvs/Trigger) samples the actuator space within the configured limits,
runs the model, and answers with ``success`` and a JSON ``message`` (see
:func:`cdsm_ros.kinematics.workspace.compute_workspace`; SI units). The computation runs on
a worker thread and the service callback awaits it, so the node keeps serving its other
callbacks (and a second request while one runs is answered at once with success false).
The sampled tip points go out on ``workspace/points`` (PointCloud2) and the ellipsoid and
hull on ``workspace/markers``, both transient-local so a late RViz still gets them.
"""

from __future__ import annotations

import json
import threading
from typing import Dict, Optional

from geometry_msgs.msg import Point, Pose, Quaternion, Vector3
import numpy as np
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import ColorRGBA, Header
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from cdsm_ros import topics
from cdsm_ros.kinematics.workspace import WorkspaceResult
from cdsm_ros.ros.conversions import point_cloud
from cdsm_ros.ros.node_support import declare, spin_node
from cdsm_ros.ros.parameters import declare_actuation_parameters, declare_robot_parameters
from cdsm_ros.workspace_setup import compute_from_params, SPOOL_PARAMS, WORKSPACE_SPEC

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)


def workspace_markers(result: WorkspaceResult, header: Header) -> MarkerArray:
    """Ellipsoid (SPHERE) and convex hull (TRIANGLE_LIST) markers of a workspace result."""
    e = result.stats['ellipsoid']
    sphere = Marker(header=header, ns='workspace/ellipsoid', id=0, type=Marker.SPHERE,
                    action=Marker.ADD,
                    pose=Pose(position=Point(x=e['center'][0], y=e['center'][1],
                                             z=e['center'][2]),
                              orientation=Quaternion(w=1.0)),
                    scale=Vector3(x=2 * e['semi_axes'][0], y=2 * e['semi_axes'][1],
                                  z=2 * e['semi_axes'][2]),
                    color=ColorRGBA(r=0.2, g=0.6, b=1.0, a=0.15))
    hull = Marker(header=header, ns='workspace/hull', id=1, type=Marker.TRIANGLE_LIST,
                  action=Marker.ADD, pose=Pose(orientation=Quaternion(w=1.0)),
                  scale=Vector3(x=1.0, y=1.0, z=1.0),
                  color=ColorRGBA(r=1.0, g=0.6, b=0.1, a=0.3))
    hull.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
                   for p in result.hull_triangles.reshape(-1, 3)]
    return MarkerArray(markers=[sphere, hull])


class WorkspaceNode(Node):
    """Serve ``~/compute`` and publish the latest workspace."""

    def __init__(self, **kwargs) -> None:
        super().__init__('workspace_node', **kwargs)
        self._params: Dict[str, object] = declare_robot_parameters(self)
        for name, (default, text, lo, hi) in WORKSPACE_SPEC.items():
            self._params[name] = declare(self, name, default, text, minimum=lo, maximum=hi)
        self._params.update(declare_actuation_parameters(self, SPOOL_PARAMS, read_only=False))
        self._params['base_frame'] = declare(self, 'base_frame', 'cdsm_base',
                                             'frame id of the manipulator base')
        self._pub_points = self.create_publisher(PointCloud2, topics.WORKSPACE_POINTS, LATCHED)
        self._pub_markers = self.create_publisher(MarkerArray, topics.WORKSPACE_MARKERS,
                                                  LATCHED)
        # Reentrant: an awaiting coroutine keeps a mutually exclusive group busy until it
        # returns, which would queue a second request behind the running computation.
        self.create_service(Trigger, '~/compute', self._on_compute,
                            callback_group=ReentrantCallbackGroup())
        self._busy = threading.Lock()
        self.last_result: Optional[WorkspaceResult] = None
        self._start_timer = None
        if self._params['workspace.compute_on_start']:
            self._start_timer = self.create_timer(0.0, self._compute_on_start)

    def _current_params(self) -> Dict[str, object]:
        # Parameters are re-read on every request: `ros2 param set` then `~/compute` works.
        return {name: self.get_parameter(name).value for name in self._params}

    def _compute_on_start(self) -> None:
        self._start_timer.cancel()
        self.destroy_timer(self._start_timer)
        self._launch(Future())

    def _launch(self, future: Future) -> bool:
        """Start a computation on a worker thread; False if one is already running."""
        if not self._busy.acquire(blocking=False):
            return False
        params = self._current_params()

        def work() -> None:
            try:
                result = compute_from_params(params, progress=self._progress)
                self._publish(result, params)
                future.set_result(result)
            except ValueError as exc:
                self.get_logger().error(f'workspace not computed: {exc}')
                future.set_result(exc)
            finally:
                self._busy.release()

        threading.Thread(target=work, name='workspace', daemon=True).start()
        return True

    def _progress(self, done: int, total: int) -> None:
        self.get_logger().info(f'workspace: {done}/{total} samples ({100 * done // total}%)')

    def _publish(self, result: WorkspaceResult, params: Dict[str, object]) -> None:
        header = Header(stamp=self.get_clock().now().to_msg(),
                        frame_id=str(params['base_frame']))
        points = result.points
        cap = int(params['workspace.cloud_max_points'])
        if points.shape[0] > cap:       # an even, deterministic subset for RViz
            points = points[np.linspace(0, points.shape[0] - 1, cap).astype(int)]
        self._pub_points.publish(point_cloud(points, header))
        self._pub_markers.publish(workspace_markers(result, header))
        self.last_result = result
        s = result.stats
        self.get_logger().info(
            f"workspace: reach {s['reach']:.5f} m, hull {s['convex_hull']['volume']:.4g} m^3, "
            f"ellipsoid {s['ellipsoid']['volume']:.4g} m^3 from {s['samples']['valid']} "
            f"samples in {s['elapsed_s']:.2f} s")

    async def _on_compute(self, request: Trigger.Request,
                          response: Trigger.Response) -> Trigger.Response:
        future = Future()
        if not self._launch(future):
            response.success = False
            response.message = json.dumps({'error': 'a workspace computation is already '
                                                    'running; try again when it ends'})
            return response
        outcome = await future      # the executor serves other callbacks meanwhile
        if isinstance(outcome, ValueError):
            response.success = False
            response.message = json.dumps({'error': str(outcome)})
        else:
            response.success = True
            response.message = json.dumps(outcome.stats)
        return response


def main(args=None) -> int:
    """Run workspace_node."""
    return spin_node(WorkspaceNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
