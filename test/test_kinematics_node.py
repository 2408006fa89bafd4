"""kinematics_node in-process: outputs equal the library, refusals publish nothing."""

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
import numpy as np
from numpy.testing import assert_allclose
import pytest
from rclpy.parameter import Parameter
from ros_harness import overrides
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.kinematics.rotations import quaternion_to_matrix
from cdsm_ros.ros.kinematics_node import KinematicsNode

NAMES = ['cable_1', 'cable_2', 'cable_3']


class Probe:
    """A probe node that publishes cable_lengths and records every output."""

    def __init__(self, ros):
        self.ros = ros
        self.node = ros.node('kin_probe')
        self.pub = self.node.create_publisher(JointState, 'cable_lengths', 10)
        self.got = {'tip_pose': [], 'backbone': [], 'configuration': [], 'markers': []}
        for topic, msg_type in (('tip_pose', PoseStamped), ('backbone', Path),
                                ('configuration', JointState), ('markers', MarkerArray)):
            self.node.create_subscription(msg_type, topic, self.got[topic].append, 10)

    def send(self, positions, names=NAMES, stamp=Time(sec=12, nanosec=345)):
        msg = JointState(name=list(names), position=[float(p) for p in positions])
        msg.header.stamp = stamp
        self.ros.spin_until(lambda: self.pub.get_subscription_count() > 0, 10,
                            'kinematics_node subscription')
        self.pub.publish(msg)

    def wait(self, count=1, topics=('tip_pose', 'backbone', 'configuration')):
        self.ros.spin_until(lambda: all(len(self.got[t]) >= count for t in topics), 10,
                            f'{count} message(s) on {topics}')


@pytest.fixture
def setup(ros):
    node = ros.add(KinematicsNode(context=ros.context))
    return node, Probe(ros)


def pose_matrix(pose):
    t = np.eye(4)
    t[:3, :3] = quaternion_to_matrix([pose.orientation.x, pose.orientation.y,
                                      pose.orientation.z, pose.orientation.w])
    t[:3, 3] = [pose.position.x, pose.position.y, pose.position.z]
    return t


def test_outputs_equal_the_library(setup):
    node, probe = setup
    lengths = [0.090, 0.070, 0.085]
    probe.send(lengths)
    probe.wait()
    expected = RobotModel.from_params({}).forward(lengths)
    tip = probe.got['tip_pose'][0]
    assert tip.header.frame_id == 'cdsm_base'
    assert (tip.header.stamp.sec, tip.header.stamp.nanosec) == (12, 345)
    assert_allclose(pose_matrix(tip.pose), expected.tip, atol=1e-12)
    path = probe.got['backbone'][0]
    assert len(path.poses) == 1 + 20 and path.header.stamp.sec == 12
    for pose, t in zip(path.poses, expected.backbone):
        assert_allclose(pose_matrix(pose.pose), t, atol=1e-12)
    config = probe.got['configuration'][0]
    assert config.name == ['section_1/arc_length', 'section_1/curvature',
                           'section_1/bending_plane', 'section_1/bend_angle']
    c = expected.config
    assert_allclose(config.position, [c.arc_length[0], c.curvature[0], c.bending_plane[0],
                                      c.bend_angle[0]], rtol=1e-12)
    # The paper's first row: 24.29 mm from the straight pose.
    p = pose_matrix(tip.pose)[:3, 3]
    assert_allclose(np.linalg.norm(p - [0, 0, config.position[0]]) * 1e3, 24.29, atol=0.005)


def test_names_in_any_order_and_markers(setup):
    node, probe = setup
    probe.send([0.085, 0.090, 0.070], names=['cable_3', 'cable_1', 'cable_2'])
    probe.wait(topics=('tip_pose', 'markers'))
    expected = RobotModel.from_params({}).forward([0.090, 0.070, 0.085])
    assert_allclose(pose_matrix(probe.got['tip_pose'][0].pose), expected.tip, atol=1e-12)
    namespaces = {m.ns for m in probe.got['markers'][0].markers}
    assert namespaces == {'cdsm/backbone', 'cdsm/disks', 'cdsm/cables'}
    assert sum(m.ns == 'cdsm/cables' for m in probe.got['markers'][0].markers) == 3


def test_unstamped_input_gets_the_node_clock(setup):
    node, probe = setup
    probe.send([0.08, 0.085, 0.09], stamp=Time())
    probe.wait()
    stamp = probe.got['tip_pose'][0].header.stamp
    assert stamp.sec > 0


@pytest.mark.parametrize('positions, names, why', [
    ([0.09, 0.07], NAMES[:2], 'do not match'),
    ([0.09, 0.07, 0.085], ['a', 'b', 'c'], 'do not match'),
    ([0.09, float('nan'), 0.085], NAMES, 'L2 = nan m is not allowed'),
    ([0.09, -0.07, 0.085], NAMES, 'L2 = -0.07 m is not allowed'),
    ([0.25, 0.025, 0.025], NAMES, 'geometrically impossible'),
    ([0.09, 0.07], [], 'with no names'),
])
def test_refused_input_publishes_nothing_and_node_lives(setup, positions, names, why):
    node, probe = setup
    probe.send(positions, names=names)
    probe.ros.spin_until(lambda: node.refused == 1, 10, 'the refusal')
    assert why in node.last_refusal
    probe.ros.spin_for(0.2)
    assert all(not v for v in probe.got.values())
    probe.send([0.09, 0.07, 0.085])             # still alive and answering
    probe.wait()
    assert len(probe.got['tip_pose']) == 1


def test_geometry_change_validated_as_a_whole(setup):
    node, probe = setup
    bad = node.set_parameters_atomically([Parameter('robot.section_count', value=2),
                                          Parameter('robot.cable_offset', value=[0.02, 0.015])])
    assert not bad.successful
    assert 'refused as a whole' in bad.reason and 'robot.cable_angles has 3 value' in bad.reason
    assert node.get_parameter('robot.section_count').value == 1 and not node.staged
    bad = node.set_parameters([Parameter('robot.cable_offset', value=[-0.01])])[0]
    assert not bad.successful and 'cable_offset[0] = -0.01 m' in bad.reason
    bad = node.set_parameters([Parameter('base_frame', value=' ')])[0]
    assert not bad.successful and 'base_frame' in bad.reason
    ok = node.set_parameters_atomically([
        Parameter('robot.section_count', value=2),
        Parameter('robot.cable_offset', value=[0.02, 0.015]),
        Parameter('robot.cable_angles', value=[1.5708, 3.6652, 5.7596, 0.5, 2.6, 4.7]),
        Parameter('robot.cable_names', value=[f'c{i}' for i in range(6)]),
        Parameter('base_frame', value='arm_base')])
    assert ok.successful, ok.reason
    assert node.model.geometry.n_sections == 2
    probe.send([0.08, 0.085, 0.09, 0.16, 0.17, 0.165], names=[f'c{i}' for i in range(6)])
    probe.wait()
    assert probe.got['tip_pose'][0].header.frame_id == 'arm_base'
    assert len(probe.got['configuration'][0].name) == 8
    assert len(probe.got['backbone'][0].poses) == 1 + 2 * 20


def test_bad_start_up_parameters_raise(ros):
    with pytest.raises(ValueError, match='robot.cable_angles has 3 value'):
        KinematicsNode(context=ros.context, parameter_overrides=overrides(
            {'robot.section_count': 2, 'robot.cable_offset': [0.02, 0.02]}))


def test_millimetres_as_metres_warn_and_still_publish(setup):
    node, probe = setup
    probe.send([90.0, 70.0, 85.0])
    probe.wait()
    assert node.refused == 0 and node.unit_warnings == 1
    assert 'cable lengths [90, 70, 85] m are' in node.last_unit_warning
    assert node.last_unit_warning.endswith(
        'did you mean lengths in mm (cable_lengths is in metres)?')
    probe.send([0.09, 0.07, 0.085])
    probe.wait(2)
    assert node.unit_warnings == 1


def stamps(messages):
    return [(m.header.stamp.sec, m.header.stamp.nanosec) for m in messages]


def test_an_unchanged_input_is_restamped_not_recomputed(setup):
    # At rest the actuator sends the same lengths at 100 Hz: each still gets its messages,
    # stamped with its own stamp, from the one result computed for the first.
    node, probe = setup
    lengths = [0.090, 0.070, 0.085]
    probe.send(lengths, stamp=Time(sec=7, nanosec=1))
    probe.wait()
    first = node.last_outputs
    probe.send(lengths, stamp=Time(sec=7, nanosec=2))
    probe.wait(2)
    assert node.last_outputs is first                       # the same result, not a new one
    for topic in ('tip_pose', 'backbone', 'configuration'):
        assert stamps(probe.got[topic]) == [(7, 1), (7, 2)], topic
    assert all(stamps(path.poses) == [(7, 2)] * 21 for path in probe.got['backbone'][1:])
    tips = [pose_matrix(m.pose) for m in probe.got['tip_pose']]
    assert_allclose(tips[1], tips[0], atol=0)
    probe.send([0.090, 0.070, 0.0851], stamp=Time(sec=7, nanosec=3))     # a change
    probe.wait(3)
    assert node.last_outputs is not first
    expected = RobotModel.from_params({}).forward([0.090, 0.070, 0.0851])
    assert_allclose(pose_matrix(probe.got['tip_pose'][2].pose), expected.tip, atol=1e-12)


def test_a_parameter_change_recomputes_the_same_input(setup):
    node, probe = setup
    lengths = [0.090, 0.070, 0.085]
    probe.send(lengths)
    probe.wait()
    first = node.last_outputs
    ok = node.set_parameters([Parameter('robot.cable_offset', value=[0.025])])[0]
    assert ok.successful, ok.reason
    probe.send(lengths)
    probe.wait(2)
    assert node.last_outputs is not first and node.last_outputs.model is node.model
    expected = RobotModel.from_params({'robot.cable_offset': [0.025]}).forward(lengths)
    assert_allclose(pose_matrix(probe.got['tip_pose'][1].pose), expected.tip, atol=1e-12)
    ok = node.set_parameters([Parameter('frame_prefix', value='arm1/')])[0]
    assert ok.successful, ok.reason
    probe.send(lengths)
    probe.wait(3)
    assert probe.got['tip_pose'][2].header.frame_id == 'arm1/cdsm_base'


def test_only_subscribed_outputs_are_built(ros):
    node = ros.add(KinematicsNode(context=ros.context))
    probe = ros.node('tip_only')
    pub = probe.create_publisher(JointState, 'cable_lengths', 10)
    tips = []
    probe.create_subscription(PoseStamped, 'tip_pose', tips.append, 10)
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 10, 'kinematics_node subscription')
    ros.spin_until(lambda: node.count_subscribers('tip_pose') > 0, 10, 'the tip subscriber')
    pub.publish(JointState(name=NAMES, position=[0.09, 0.07, 0.085]))
    ros.spin_until(lambda: tips, 10, 'a tip_pose')
    out = node.last_outputs
    assert out.tip is not None
    if node.count_subscribers('backbone') == 0 and node.count_subscribers('markers') == 0:
        # No other test run in this ROS domain: not even the backbone is sampled.
        assert out.path is None and out.markers is None and out.result.backbone is None
    paths = []
    probe.create_subscription(Path, 'backbone', paths.append, 10)
    ros.spin_until(lambda: node.count_subscribers('backbone') > 0, 10, 'the path subscriber')
    pub.publish(JointState(name=NAMES, position=[0.09, 0.07, 0.085]))
    ros.spin_until(lambda: paths, 10, 'a backbone')
    assert node.last_outputs is out and out.path is not None and len(out.path.poses) == 21
    expected = RobotModel.from_params({}).forward([0.09, 0.07, 0.085])
    for pose, t in zip(out.path.poses, expected.backbone):
        assert_allclose(pose_matrix(pose.pose), t, atol=1e-12)


def test_no_output_listened_to_no_input_taken(ros):
    """A lazy subscription: cable_lengths is taken only while some output has a subscriber."""
    node = ros.add(KinematicsNode(context=ros.context, parameter_overrides=overrides(
        {'publish_tf': False})))
    probe = ros.node('lazy_probe')
    pub = probe.create_publisher(JointState, 'cable_lengths', 10)
    assert not node.taking_input
    ros.spin_for(0.3)
    assert pub.get_subscription_count() == 0
    got = []
    sub = probe.create_subscription(PoseStamped, 'tip_pose', got.append, 10)
    ros.spin_until(lambda: node.taking_input and pub.get_subscription_count() == 1, 10,
                   'cable_lengths taken once tip_pose has a subscriber')
    ros.spin_until(lambda: node.get_subscriptions_info_by_topic('/cable_lengths'), 10,
                   'the subscription in the graph')

    def sent():
        pub.publish(JointState(name=NAMES, position=[0.09, 0.07, 0.085]))
        return got
    ros.spin_until(sent, 10, 'a tip pose')
    probe.destroy_subscription(sub)
    ros.spin_until(lambda: not node.taking_input, 10, 'cable_lengths dropped with the last one')
    # The backbone alone (or markers, configuration, /tf) is listened to as well.
    probe.create_subscription(Path, 'backbone', got.append, 10)
    ros.spin_until(lambda: node.taking_input, 10, 'cable_lengths taken for the backbone')


def test_tf_alone_is_listened_to(ros):
    node = ros.add(KinematicsNode(context=ros.context))
    if not node.tf_enabled:
        pytest.skip('tf2_msgs is not importable here')
    assert not node.taking_input
    from tf2_msgs.msg import TFMessage
    probe = ros.node('tf_probe')
    probe.create_subscription(TFMessage, '/tf', lambda m: None, 10)
    ros.spin_until(lambda: node.taking_input, 10, 'cable_lengths taken for /tf')
    node.set_parameters([Parameter('publish_tf', value=False)])
    ros.spin_until(lambda: not node.taking_input, 10, 'dropped with publish_tf off')
