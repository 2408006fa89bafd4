"""kinematics_node: cable lengths -> PCC tip pose, backbone, configuration and markers.

Subscribes ``cable_lengths`` (sensor_msgs/JointState, metres, named by ``robot.cable_names``)
and publishes, stamped with the stamp of the input (the node clock's time when the input
carries none): ``tip_pose`` (PoseStamped), ``backbone`` (Path), ``configuration``
(JointState with ``section_<k>/<field>`` entries) and ``markers`` (MarkerArray), all in
``base_frame``. Input the model refuses publishes nothing and logs a throttled warning.
The ``robot.*`` geometry and the frames can be changed at run time; a new set is validated
as a whole and refused with the reason if the model would not accept it.
"""

from __future__ import annotations

from typing import Dict, List

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from cdsm_ros import topics
from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.ros.conversions import configuration_msg, joint_positions, path_msg
from cdsm_ros.ros.conversions import pose_stamped, robot_markers, stamp_is_zero
from cdsm_ros.ros.node_support import declare, spin_node
from cdsm_ros.ros.parameters import declare_robot_parameters

WARN_PERIOD = 2.0   # s between repeated warnings about refused input


class KinematicsNode(Node):
    """Run the forward model on every ``cable_lengths`` message."""

    def __init__(self, **kwargs) -> None:
        super().__init__('kinematics_node', **kwargs)
        params = declare_robot_parameters(self)
        params['base_frame'] = declare(self, 'base_frame', 'cdsm_base',
                                       'frame id of the manipulator base (all outputs)')
        params['tip_frame'] = declare(self, 'tip_frame', 'cdsm_tip',
                                      'frame id of the tip (label of the tip marker)')
        self._params = params
        self._model = RobotModel.from_params(params)      # bad start-up values raise here
        self._pub_tip = self.create_publisher(PoseStamped, topics.TIP_POSE, 10)
        self._pub_path = self.create_publisher(Path, topics.BACKBONE, 10)
        self._pub_config = self.create_publisher(JointState, topics.CONFIGURATION, 10)
        self._pub_markers = self.create_publisher(MarkerArray, topics.MARKERS, 10)
        self.create_subscription(JointState, topics.CABLE_LENGTHS, self._on_lengths, 10)
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)
        self.refused = 0        # count of refused inputs
        self.last_refusal = ''  # reason of the latest refusal
        self.get_logger().info(
            f'{self._model.geometry.n_sections} section(s), cables {self._model.cable_names}, '
            f'd = {self._model.geometry.cable_offset.tolist()} m')

    @property
    def model(self) -> RobotModel:
        """The model in use."""
        return self._model

    def _on_lengths(self, msg: JointState) -> None:
        try:
            lengths = joint_positions(msg, self._model.cable_names)
            result = self._model.forward(lengths)
        except ValueError as exc:
            self.refused += 1
            self.last_refusal = str(exc)
            self.get_logger().warning(f'cable_lengths refused, nothing published: {exc}',
                                      throttle_duration_sec=WARN_PERIOD)
            return
        stamp = self.get_clock().now().to_msg() if stamp_is_zero(msg.header.stamp) \
            else msg.header.stamp
        header = Header(stamp=stamp, frame_id=self._params['base_frame'])
        self._pub_tip.publish(pose_stamped(result.tip, header))
        self._pub_path.publish(path_msg(result.backbone, header))
        self._pub_config.publish(configuration_msg(result.config, header))
        if self._pub_markers.get_subscription_count() > 0:     # markers are the costly part
            g = self._model.geometry
            self._pub_markers.publish(robot_markers(
                result.backbone, result.section_ends, g.cable_offset, g.cable_angles,
                self._model.backbone_samples, header))

    def _candidate(self, changes: List[Parameter]) -> Dict[str, object]:
        params = dict(self._params)
        params.update({p.name: p.value for p in changes})
        return params

    def _validate(self, changes: List[Parameter]) -> SetParametersResult:
        params = self._candidate(changes)
        for frame in ('base_frame', 'tip_frame'):
            if not isinstance(params[frame], str) or not params[frame].strip():
                return SetParametersResult(successful=False,
                                           reason=f'{frame} must be a non-empty string')
        try:
            RobotModel.from_params(params)
        except (ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=f'refused as a whole: {exc}')
        return SetParametersResult(successful=True)

    def _apply(self, changes: List[Parameter]) -> None:
        self._params = self._candidate(changes)
        self._model = RobotModel.from_params(self._params)
        self.get_logger().info(f'parameters changed: {[p.name for p in changes]}')


def main(args=None) -> int:
    """Run kinematics_node."""
    return spin_node(KinematicsNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
