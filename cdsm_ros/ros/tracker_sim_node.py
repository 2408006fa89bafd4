"""tracker_sim_node: a twin's simulated tracker, watching a "true robot" driven by the motors.

A real robot is not its model; a tracker (motion capture, EM tracker, camera) measures where
its tip really is. This node is both for testing without hardware: its ``robot.*`` and
``actuation.*`` parameters are those of the TRUE robot (a params file of its own,
``config/twin.yaml``, whose values differ from the configured model's), and it publishes the
tip of that robot as a tracker would (:mod:`cdsm_ros.twin`).

Subscribes ``motor_states`` (sensor_msgs/JointState, the drives' measured angles [rad],
named by ``actuation.motor_names``; motor i drives cable i). At ``tracker.rate`` it
publishes on ``tracker.topic`` (default ``tip_measured``) a geometry_msgs/PoseStamped in
``tracker.frame_id``: the tip of the true robot for the motor angles measured at the time of
its stamp, seen through ``tracker.base_to_tracker`` (the pose of the robot base in the
tracker frame), with Gaussian noise (``tracker.position_noise`` [m],
``tracker.orientation_noise`` [rad], ``tracker.seed``), published ``tracker.latency`` s
after its stamp (node clock). Nothing is published before the first motor state (and
``latency`` after it). While the newest motor state is more than ``KNOWN_WITHIN`` older
than the stamp due (the states of that time may still be on their way: late motor states on
a loaded machine), each newer state's pose goes out once, stamped with that state's time,
so no pose carries a time it was not seen at; after ``STILL_AFTER`` without one, the robot
is taken to stand where it last was. A motor state it cannot use (other names, a partial
set while a drive is stale, angles the true model refuses) is skipped with a throttled
warning; the last usable one stays.
"""

from __future__ import annotations

from typing import List, Optional, Tuple

from geometry_msgs.msg import PoseStamped
import numpy as np
from rclpy.node import Node
from rclpy.time import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from cdsm_ros import topics
from cdsm_ros.params import ROBOT, TRACKER
from cdsm_ros.ros.conversions import joint_positions, pose_stamped, stamp_is_zero
from cdsm_ros.ros.node_support import actuation_parameter_docs, spec_parameter_docs
from cdsm_ros.ros.parameters import declare_actuation_parameters, declare_spec
from cdsm_ros.ros.runtime import run
from cdsm_ros.twin import LatencyQueue, matrix_to_pose, ROBOT_PARAMS, SPOOL_PARAMS
from cdsm_ros.twin import TrackerNoise, TrackerSettings, TrueRobot

WARN_PERIOD = 2.0       # s between repeated warnings about unusable motor states
#: A pose is stamped ``now - latency`` only while the newest motor state is at most this much
#: older [s], else with that state's own time (``cdsm calibrate --max-gap``'s default: the
#: states a sample is matched with are at most that far apart).
KNOWN_WITHIN = 0.05
#: After this long without a newer motor state [s], the last one is taken to hold on.
STILL_AFTER = 1.0

#: A usable motor state: the angles [rad] and the true tip in the tracker frame (4, 4).
State = Tuple[np.ndarray, np.ndarray]


class TrackerSimNode(Node):
    """The true robot of a twin, and a tracker that publishes its tip.

    Parameters
    ----------
    node_name : str
        ROS node name.
    **kwargs
        Passed to ``rclpy.node.Node`` (``cli_args`` with the twin's params file, ...).
    """

    def __init__(self, node_name: str = 'tracker_sim_node', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        try:
            params = declare_spec(self, ROBOT, ROBOT_PARAMS, read_only=True)
            params.update(declare_actuation_parameters(self, SPOOL_PARAMS))
            params.update(declare_spec(self, TRACKER))
            self.settings = TrackerSettings.from_params(params)
            self.twin = TrueRobot.from_params(params)
            self._noise = TrackerNoise.from_settings(self.settings)
            self._queue: LatencyQueue[State] = LatencyQueue(
                self.settings.latency, known_within=KNOWN_WITHIN, still_after=STILL_AFTER)
            try:
                self._pub = self.create_publisher(PoseStamped, self.settings.topic, 10)
            except Exception as exc:  # noqa: B902 - rclpy's name errors are no ValueError
                raise ValueError(f'tracker.topic = {self.settings.topic!r} is not a valid '
                                 f'topic name: {exc}') from None
        except Exception:
            self.destroy_node()
            raise
        self.create_subscription(JointState, topics.MOTOR_STATES, self._on_state, 10)
        self.create_timer(self.settings.period, self._tick)
        self.measurements = 0           # poses published
        self.refused = 0                # motor states skipped
        self.last_refusal = ''          # why the latest one was skipped
        #: The latest published measurement: stamp [ns], motor angles [rad], true tip (4, 4).
        self.last_measurement: Optional[Tuple[int, np.ndarray, np.ndarray]] = None
        s, g, spool = self.settings, self.twin.model.geometry, self.twin.spool
        self.get_logger().info(
            f'twin: a simulated tracker watching the TRUE robot of its own parameters, d = '
            f'{g.cable_offset.tolist()} m, rest lengths {spool.rest_length.tolist()} m, spool '
            f'radii {spool.radius.tolist()} m, zero angles {spool.zero_angle.tolist()} rad; '
            f'{self._pub.topic_name} in {s.frame_id} at {s.rate:g} Hz, latency {s.latency:g} '
            f's, noise {s.position_noise:g} m / {s.orientation_noise:g} rad (seed {s.seed}), '
            f'base in {s.frame_id} at {np.round(matrix_to_pose(s.base_to_tracker), 6).tolist()}')

    def _on_state(self, msg: JointState) -> None:
        try:
            angles = joint_positions(msg, self.twin.motor_names)
            tip = self.twin.tip_from_motor_angles(angles)
        except ValueError as exc:
            self.refused += 1
            self.last_refusal = str(exc)
            self.get_logger().warning(f'{topics.MOTOR_STATES} skipped: {exc}',
                                      throttle_duration_sec=WARN_PERIOD)
            return
        stamp = self.get_clock().now() if stamp_is_zero(msg.header.stamp) \
            else Time.from_msg(msg.header.stamp)
        self._queue.push(stamp.nanoseconds, (angles, tip))

    def _tick(self) -> None:
        clock = self.get_clock()
        due = self._queue.due(clock.now().nanoseconds)
        if due is None:
            return
        stamp_ns, (angles, tip) = due
        header = Header(frame_id=self.settings.frame_id,
                        stamp=Time(nanoseconds=stamp_ns, clock_type=clock.clock_type).to_msg())
        self._pub.publish(pose_stamped(self._noise.apply(tip), header))
        self.measurements += 1
        self.last_measurement = (stamp_ns, angles, tip)


#: The parameters as the node declares them, for ``tracker_sim_node --help``.
HELP_PARAMETERS = {'tracker_sim_node': [
    *spec_parameter_docs(ROBOT, ROBOT_PARAMS, read_only=True),
    *actuation_parameter_docs(SPOOL_PARAMS), *spec_parameter_docs(TRACKER)]}


def main(args: Optional[List[str]] = None) -> int:
    """Run the twin's tracker (``ros2 run cdsm_ros tracker_sim_node``; ``--help``)."""
    return run([TrackerSimNode], args, command='tracker_sim_node')


if __name__ == '__main__':
    raise SystemExit(main())
