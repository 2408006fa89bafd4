"""tip_controller in-process with the suite (simulated drives): targets reached, refused, held."""

from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped, Vector3Stamped
import numpy as np
import pytest
from rcl_interfaces.msg import Log
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from cdsm_ros.actuation.config import ActuationConfig
from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.params.file import load_params
from cdsm_ros.ros.tip_controller import TipController
from cdsm_ros.tip_ik import solve_tip
from cdsm_ros.tip_motion import MotionLimits
from cdsm_ros.tip_status import parse_tip_status, TipControlState
from cdsm_ros.twin import TrueRobot

TARGET = (0.02, 0.0, 0.08)          # the README's example
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def suite(ros):
    return ros.suite('tip')


class Probe:
    """Publishes targets; keeps tip poses, errors, commands, statuses and warnings."""

    def __init__(self, ros, nodes):
        self.ros = ros
        self._controller = next(n for n in nodes if isinstance(n, TipController))
        node = ros.node('tip_probe')
        self.tips, self.errors, self.commands, self.statuses, self.logs = [], [], [], [], []
        self.lengths = []
        node.create_subscription(PoseStamped, 'tip_pose', self.tips.append, 100)
        node.create_subscription(Vector3Stamped, 'tip_target_error', self.errors.append, 100)
        node.create_subscription(Float64MultiArray, 'cable_length_commands',
                                 self.commands.append, 100)
        node.create_subscription(JointState, 'cable_lengths', self.lengths.append, 100)
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 100)
        node.create_subscription(Log, '/rosout', self.logs.append, 100)
        self.point = node.create_publisher(PointStamped, 'tip_target', 10)
        self.pose = node.create_publisher(PoseStamped, 'tip_pose_target', 10)
        self.node = node

    def _on_diag(self, msg):
        status = parse_tip_status(msg.status, '/tip_controller')
        if status is not None:
            self.statuses.append(status)

    def ready(self):
        """Wait until the controller accepts targets: subscribed, measured lengths, active."""
        self.ros.spin_until(lambda: self.point.get_subscription_count() > 0, 10, 'subscription')
        self.ros.spin_until(lambda: len(self.lengths) > 2, 10, 'cable lengths')
        controller = self.controller()
        self.ros.spin_until(lambda: controller._actuator_ready() == '', 10, 'the actuator active')

    def controller(self) -> TipController:
        return self._controller

    def send(self, xyz, frame='cdsm_base'):
        msg = PointStamped()
        msg.header.frame_id = frame
        msg.point.x, msg.point.y, msg.point.z = (float(v) for v in xyz)
        self.point.publish(msg)

    def tip(self):
        p = self.tips[-1].pose.position
        return np.array([p.x, p.y, p.z])

    def state(self):
        return self.statuses[-1].state if self.statuses else None


def test_a_target_is_reached_on_a_straight_path_within_the_limits(ros, suite):
    probe = Probe(ros, suite)
    probe.ready()
    controller = probe.controller()
    start = np.array(probe.lengths[-1].position)
    probe.send(TARGET)
    ros.spin_until(lambda: probe.state() is TipControlState.REACHED, 20, 'reached')
    ros.spin_until(lambda: probe.tips and np.linalg.norm(probe.tip() - TARGET) <= 1e-4, 10,
                   'tip_pose within 0.1 mm of the target')
    assert np.linalg.norm(probe.tip() - TARGET) <= 1e-4
    # The commands: a straight path in the model, no cable faster than its limit.
    model = RobotModel.from_params({})
    limits = MotionLimits.of(ActuationConfig.from_params({}).spool, 20.0,
                             controller.control_rate, controller.speed_limit)
    q = np.array([c.data for c in probe.commands])
    assert len(q) > 5
    steps = np.abs(np.diff(np.vstack([start, q]), axis=0))
    assert np.all(steps <= limits.max_step + 1e-12)
    tips = model.forward(q, backbone=False).tip[:, :3, 3]
    a = model.forward(start, backbone=False).tip[:3, 3]
    direction = (np.array(TARGET) - a) / np.linalg.norm(np.array(TARGET) - a)
    off_line = np.linalg.norm(np.cross(tips - a, direction), axis=1)
    assert off_line.max() < 1e-6
    speeds = np.linalg.norm(np.diff(tips, axis=0), axis=1) * controller.control_rate
    assert speeds.max() <= controller.speed_limit * (1 + 1e-6)
    # The error topic: the target minus the model tip, its norm within the tolerance at the end.
    assert probe.errors
    last = probe.errors[-1]
    assert last.header.frame_id == 'cdsm_base'
    assert np.linalg.norm([last.vector.x, last.vector.y, last.vector.z]) <= \
        controller.tolerance
    assert probe.statuses[-1].target == pytest.approx(TARGET)
    assert probe.statuses[-1].path == 'straight' and probe.statuses[-1].mode == 'model'


def _takes(probe, topic):
    """Return True if the tip controller has a subscription on ``topic`` (the ROS graph)."""
    return any(info.node_name == 'tip_controller'
               for info in probe.node.get_subscriptions_info_by_topic(topic))


def test_at_rest_the_controller_takes_neither_cable_lengths_nor_the_measured_tip(ros, suite):
    """Each would cost a 100 Hz wake for nothing: they are taken only while engaged."""
    probe = Probe(ros, suite)
    probe.ready()
    assert not _takes(probe, '/cable_lengths') and not _takes(probe, '/tip_measured')
    assert _takes(probe, '/tip_target')
    probe.send(TARGET)
    ros.spin_until(lambda: _takes(probe, '/cable_lengths') and _takes(probe, '/tip_measured'),
                   10, 'the inputs taken for the target')
    ros.spin_until(lambda: probe.state() is TipControlState.REACHED, 20, 'reached')
    # Reached in open loop (no tracker here): the actuator holds, the inputs are dropped.
    ros.spin_until(lambda: not _takes(probe, '/cable_lengths'), 10, 'the inputs dropped')
    assert not _takes(probe, '/tip_measured')
    # A second target subscribes again and is reached from the lengths that come then.
    probe.send((0.0, 0.02, 0.08))
    ros.spin_until(lambda: probe.state() is TipControlState.REACHED
                   and probe.statuses[-1].target == pytest.approx((0.0, 0.02, 0.08)), 20,
                   'the second target reached')
    assert probe.statuses[-1].targets == 2 and probe.statuses[-1].refused == 0


def test_a_target_without_cable_lengths_is_refused_after_the_wait(ros, suite):
    probe = Probe(ros, suite)
    probe.ready()
    controller = probe.controller()
    controller._on_lengths = lambda msg: None           # the lengths never reach it
    probe.send(TARGET)
    ros.spin_until(lambda: probe.state() is TipControlState.REFUSED, 10, 'refused')
    assert 'no measured cable_lengths within lengths_timeout = 0.5 s' in \
        probe.statuses[-1].reason
    assert not probe.commands
    ros.spin_until(lambda: not _takes(probe, '/cable_lengths'), 10, 'the inputs dropped')


def test_a_target_in_another_frame_is_refused_with_the_reason(ros, suite):
    probe = Probe(ros, suite)
    probe.ready()
    probe.send(TARGET, frame='world')
    ros.spin_until(lambda: probe.state() is TipControlState.REFUSED, 10, 'refused')
    assert "'world'" in probe.statuses[-1].reason and 'cdsm_base' in probe.statuses[-1].reason
    assert not probe.commands


def test_an_unreachable_target_is_refused_with_the_nearest_point_and_no_motion(ros, suite):
    probe = Probe(ros, suite)
    probe.ready()
    before = np.array(probe.lengths[-1].position)
    probe.send((0.2, 0.0, 0.08))
    ros.spin_until(lambda: probe.state() is TipControlState.REFUSED, 10, 'refused')
    reason = probe.statuses[-1].reason
    assert '(200.00, 0.00, 80.00) mm' in reason and 'nearest reachable tip' in reason
    ros.spin_until(lambda: any('nearest reachable tip' in m.msg and m.level == Log.WARN
                               for m in probe.logs), 10, 'the warning on /rosout')
    n = len(probe.lengths)
    ros.spin_until(lambda: len(probe.lengths) > n + 20, 10, 'more cable lengths')
    assert not probe.commands
    np.testing.assert_allclose(probe.lengths[-1].position, before, atol=1e-9)


def test_a_new_target_replaces_the_old_and_another_command_releases_it(ros, suite):
    probe = Probe(ros, suite)
    probe.ready()
    probe.send((0.0, 0.02, 0.08))
    ros.spin_until(lambda: probe.commands, 10, 'the first command')
    probe.send(TARGET)
    ros.spin_until(lambda: probe.state() is TipControlState.REACHED
                   and probe.statuses[-1].target == pytest.approx(TARGET), 20, 'reached')
    assert probe.statuses[-1].targets == 2
    # Another node's command releases the target (the controller does not fight it).
    pub = probe.node.create_publisher(Float64MultiArray, 'motor_commands', 10)
    ros.spin_until(lambda: pub.get_subscription_count() >= 2, 10, 'subscribers')
    pub.publish(Float64MultiArray(data=[0.0, 0.0, 0.0]))
    ros.spin_until(lambda: probe.state() is TipControlState.IDLE, 10, 'released')
    assert 'released' in probe.statuses[-1].reason


def test_a_pose_target_with_a_bad_quaternion_is_refused(ros, suite):
    probe = Probe(ros, suite)
    probe.ready()
    msg = PoseStamped()
    msg.header.frame_id = 'cdsm_base'
    msg.pose.position.z = 0.08
    msg.pose.orientation.w = 0.5
    probe.pose.publish(msg)
    ros.spin_until(lambda: probe.state() is TipControlState.REFUSED, 10, 'refused')
    assert 'norm 0.5' in probe.statuses[-1].reason


def test_no_target_is_accepted_without_an_actuator(ros):
    controller = ros.add(TipController(context=ros.context))
    probe = Probe(ros, [controller])
    ros.spin_until(lambda: probe.point.get_subscription_count() > 0, 10, 'subscription')
    probe.send(TARGET)
    ros.spin_until(lambda: probe.state() is TipControlState.REFUSED, 10, 'refused')
    assert 'no /diagnostics from the actuator' in probe.statuses[-1].reason
    assert controller.refused == 1 and not probe.commands


class Tracker:
    """A test tracker: the tip of a robot 5 % off the model (cable offset), from cable_lengths."""

    def __init__(self, ros, frame='cdsm_base', base_in_frame=np.eye(4)):
        self.true = RobotModel.from_params({'robot.cable_offset': [0.021]})
        self.on = True
        self.last = None
        node = ros.node('tracker')
        self.pub = node.create_publisher(PoseStamped, 'tip_measured', 10)
        self.frame, self.base_in_frame = frame, base_in_frame
        node.create_subscription(JointState, 'cable_lengths', self._on_lengths, 10)

    def _on_lengths(self, msg):
        if not self.on:
            return
        tip = self.true.forward(np.array(msg.position), backbone=False).tip
        self.last = tip[:3, 3]
        p = (self.base_in_frame @ np.append(self.last, 1.0))[:3]
        out = PoseStamped()
        out.header.stamp, out.header.frame_id = msg.header.stamp, self.frame
        out.pose.position.x, out.pose.position.y, out.pose.position.z = (float(v) for v in p)
        out.pose.orientation.w = 1.0
        self.pub.publish(out)


@pytest.fixture
def closed_suite(ros):
    # The tracker's frame: the base 0.6 m away, upside down (180 deg about x).
    return ros.suite('tip', {'measured_frame': 'tracker',
                             'base_in_measured_frame': [0.1, -0.05, 0.6, 1.0, 0.0, 0.0, 0.0]})


def test_the_closed_loop_corrects_a_model_mismatch_and_falls_back_when_stale(
        ros, closed_suite):
    base_in_tracker = np.eye(4)
    base_in_tracker[:3, :3] = np.diag([1.0, -1.0, -1.0])
    base_in_tracker[:3, 3] = [0.1, -0.05, 0.6]
    tracker = Tracker(ros, 'tracker', base_in_tracker)
    probe = Probe(ros, closed_suite)
    probe.ready()
    controller = probe.controller()
    ros.spin_until(lambda: tracker.last is not None, 10, 'the tracker')
    probe.send(TARGET)
    ros.spin_until(lambda: probe.state() is TipControlState.REACHED, 20, 'reached')
    assert probe.statuses[-1].mode == 'closed loop'
    # The true tip is there; the model's is not (the mismatch, corrected in cable space).
    ros.spin_until(lambda: np.linalg.norm(tracker.last - TARGET) <= controller.tolerance, 10,
                   'the true tip at the target')
    assert np.linalg.norm(probe.tip() - TARGET) > 2e-4        # tip_pose: the model's
    assert np.any(np.abs(controller.correction.offset) > 1e-5)
    # The tracker stops: the model alone commands, said on /rosout and in the status.
    tracker.on = False
    ros.spin_until(lambda: probe.statuses[-1].mode == 'model', 10, 'the fallback')
    ros.spin_until(lambda: any('tip_measured stale' in m.msg and m.level == Log.WARN
                               for m in probe.logs), 10, 'the fallback warning')
    held = controller.correction.offset.copy()
    n = len(probe.lengths)
    ros.spin_until(lambda: len(probe.lengths) > n + 20, 10, 'more cable lengths')
    np.testing.assert_array_equal(controller.correction.offset, held)   # kept, no jump
    assert np.linalg.norm(tracker.true.forward(np.array(probe.lengths[-1].position),
                                               backbone=False).tip[:3, 3] - TARGET) <= 1e-4
    # A measurement in another frame is not used.
    tracker.on, tracker.frame = True, 'cdsm_base'
    ros.spin_until(lambda: any("frame 'cdsm_base', expected 'tracker'" in m.msg
                               for m in probe.logs), 10, 'the frame warning')
    assert probe.statuses[-1].mode == 'model'


def test_on_the_twin_the_closed_loop_brings_the_true_tip_within_half_a_millimetre(ros):
    # The twin of config/twin.yaml (offset, rest lengths, radii 5 % off, zero angles a few
    # degrees, tracker noise 0.2 mm, an overhead tracker): open loop, the model's solution
    # puts the true tip millimetres away; the closed loop on tip_measured brings it within
    # 0.5 mm (how fast: bench/bench_tip_control.py), the motors within their velocity limit.
    twin = REPO / 'config' / 'twin.yaml'
    true = TrueRobot.from_params({**load_params(REPO / 'config' / 'cdsm.yaml',
                                                'tracker_sim_node'),
                                  **load_params(twin, 'tracker_sim_node')})
    model, config = RobotModel.from_params({}), ActuationConfig.from_params({})
    open_loop = solve_tip(model, config.spool, TARGET)
    open_error = np.linalg.norm(true.tip_in_base(
        config.spool.lengths_to_angles(open_loop.cable_lengths))[:3, 3] - TARGET)
    assert open_error > 2e-3
    nodes = ros.suite('tip', twin=str(twin))
    probe = Probe(ros, nodes)
    states, errors = [], []

    def on_state(msg: JointState) -> None:
        # The true error once per state: the wait below checks after every callback, and
        # 50 forward solves there starved the suite's executor (this process, one thread).
        states.append(msg)
        errors.append(true_error_of(true, msg))
    probe.node.create_subscription(JointState, 'motor_states', on_state, 100)
    probe.ready()
    ros.spin_until(lambda: states, 10, 'motor states')
    probe.send(TARGET)
    start = len(states)

    def held() -> bool:         # 50 motor states (0.5 s) in a row within 0.5 mm
        last = errors[max(start, len(errors) - 50):]
        return len(last) == 50 and max(last) < 5e-4
    ros.spin_until(lambda: probe.statuses and probe.statuses[-1].mode == 'closed loop'
                   and held(), 30, 'the true tip within 0.5 mm for 0.5 s')
    # Reached, though each measured error is about 0.3 mm (the tracker's noise): the
    # mean over reached_window is within the 50 um tolerance (it never was, one by one).
    ros.spin_until(lambda: probe.state() is TipControlState.REACHED, 10,
                   'reached in closed loop')
    assert probe.statuses[-1].error_m <= 2 * probe.controller().tolerance
    speeds = np.abs([v for s in states for v in s.velocity])
    assert speeds.max() <= config.velocity_limit * (1 + 1e-6)


def true_error_of(true, state) -> float:
    """Return the distance [m] of the twin's true tip for a motor state from TARGET."""
    return float(np.linalg.norm(true.tip_in_base(np.array(state.position))[:3, 3] - TARGET))


def test_the_spool_mapping_follows_the_actuators_zero(ros, suite):
    """After ~/zero the cable length range moves: the controller plans inside the new one."""
    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger
    probe = Probe(ros, suite)
    probe.ready()
    controller = probe.controller()
    actuator = next(n for n in suite if n.get_name() == 'actuator_node')
    before = controller.spool.length_range()
    pub = probe.node.create_publisher(Float64MultiArray, 'motor_commands', 10)
    ros.spin_until(lambda: pub.get_subscription_count() >= 2, 10, 'subscribers')
    pub.publish(Float64MultiArray(data=[1.0, -0.5, 0.25]))
    ros.spin_until(lambda: np.allclose(probe.lengths[-1].position, [0.075, 0.090, 0.0825],
                                       atol=1e-5), 10, 'the motors there')
    zero = probe.node.create_client(Trigger, '/actuator_node/zero')
    assert ros.call(zero, Trigger.Request(), timeout=10).success
    stored = list(actuator.get_parameter('actuation.zero_angle').value)
    assert np.allclose(stored, [1.0, -0.5, 0.25], atol=1e-6)
    ros.spin_until(lambda: np.allclose(
        controller.get_parameter('actuation.zero_angle').value, stored), 10,
        "the tip controller's actuation.zero_angle to follow ~/zero")
    np.testing.assert_allclose(controller.spool.zero_angle, stored)
    after = controller.spool.length_range()
    assert not np.allclose(after[0], before[0])
    # A target is now planned from the new range (the rest length is at the new zero).
    probe.send(TARGET)
    ros.spin_until(lambda: probe.state() in (TipControlState.REACHED, TipControlState.REFUSED),
                   20, 'a verdict')
    q = np.array([c.data for c in probe.commands])
    assert np.all(q >= after[0] - 1e-12) and np.all(q <= after[1] + 1e-12)
    # Set from anywhere else, it is refused with the reason.
    result = controller.set_parameters([Parameter('actuation.zero_angle',
                                                  value=[0.0, 0.0, 0.0])])[0]
    assert not result.successful and 'follows the actuator (/actuator_node)' in result.reason
