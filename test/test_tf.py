"""TF: tf2_msgs built by the set-up, its type hash, and the kinematics node's frames on /tf."""

import json
from pathlib import Path
import random
import shutil
import sys

from ament_index_python.packages import get_package_share_directory
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
import numpy as np
from numpy.testing import assert_allclose
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_harness import overrides
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.kinematics.rotations import quaternion_to_matrix
from cdsm_ros.ros import tf
from cdsm_ros.ros.kinematics_node import KinematicsNode

#: The standard definition of tf2_msgs/msg/TFMessage (ros2/geometry2, tf2_msgs/msg).
TFMESSAGE_DEFINITION = 'geometry_msgs/TransformStamped[] transforms\n'
#: Its RIHS01 type hash on Jazzy as published elsewhere (a ZettaScale rmw_zenoh example
#: declares /tf with it; the same example's PointCloud2 hash equals the venv's Jazzy one).
JAZZY_TFMESSAGE_HASH = 'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087'
COMPILER = bool(shutil.which('cc') and shutil.which('c++'))
TFMessage = tf.load_tf_message()
needs_tf2_msgs = pytest.mark.skipif(TFMessage is None, reason='tf2_msgs not built')
NAMES = ['cable_1', 'cable_2', 'cable_3']
TWO = {'robot.section_count': 2, 'robot.cable_offset': [0.02, 0.015],
       'robot.cable_angles': [1.5708, 3.6652, 5.7596, 0.5, 2.6, 4.7],
       'robot.cable_names': [f'c{i}' for i in range(6)]}
STATIC_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


def test_tf2_msgs_is_built_wherever_a_compiler_is():
    # make setup builds it (tools/build_tf2_msgs.sh); only a machine without a C/C++
    # compiler goes without, so CI (which has one) cannot skip the TF tests silently.
    if COMPILER:
        assert TFMessage is not None, 'tf2_msgs is missing: run make setup'
    else:
        pytest.skip('no C/C++ compiler: tf2_msgs cannot be built here')


def _rosidl_hash(tmp_path: Path) -> str:
    """Hash that rosidl computes for the standard definition (not our build's output)."""
    from rosidl_adapter.msg import convert_msg_to_idl
    from rosidl_generator_type_description import generate_type_hash
    pkg = tmp_path / 'tf2_msgs'
    (pkg / 'msg').mkdir(parents=True)
    (pkg / 'msg' / 'TFMessage.msg').write_text(TFMESSAGE_DEFINITION)
    convert_msg_to_idl(pkg, 'tf2_msgs', Path('msg/TFMessage.msg'), pkg / 'msg')
    out = tmp_path / 'out'
    args = {'package_name': 'tf2_msgs', 'output_dir': str(out),
            'idl_tuples': [f'{pkg}:msg/TFMessage.idl'],
            'include_paths': [f'{name}:{get_package_share_directory(name)}' for name in
                              ('geometry_msgs', 'std_msgs', 'builtin_interfaces')]}
    (tmp_path / 'args.json').write_text(json.dumps(args))
    generate_type_hash(str(tmp_path / 'args.json'))
    return json.loads((out / 'msg' / 'TFMessage.json').read_text())['type_hashes'][0][
        'hash_string']


@needs_tf2_msgs
def test_type_hash_is_the_standard_one(ros, tmp_path):
    computed = _rosidl_hash(tmp_path)
    assert computed == JAZZY_TFMESSAGE_HASH
    installed = Path(get_package_share_directory('tf2_msgs')) / 'msg' / 'TFMessage.json'
    assert json.loads(installed.read_text())['type_hashes'][0]['hash_string'] == computed
    # What the middleware announces for our build's type support.
    node = ros.node('hash_probe')
    node.create_publisher(TFMessage, '/tf', 10)
    info = ros.spin_until(lambda: node.get_publishers_info_by_topic('/tf'), 10, 'publisher')
    assert str(info[0].topic_type_hash) == computed
    assert info[0].topic_type == 'tf2_msgs/msg/TFMessage'


@needs_tf2_msgs
def test_publisher_and_subscriber_in_process(ros):
    from geometry_msgs.msg import TransformStamped
    node = ros.node('tf_pair')
    got = []
    pub = node.create_publisher(TFMessage, 'tf_pair_test', 10)
    node.create_subscription(TFMessage, 'tf_pair_test', got.append, 10)
    t = TransformStamped(child_frame_id='b')
    t.header.frame_id = 'a'
    t.transform.translation.x = 0.25
    t.transform.rotation.w = 1.0
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 10, 'subscription')
    pub.publish(TFMessage(transforms=[t, t]))
    ros.spin_until(lambda: got, 10, 'the TFMessage')
    assert len(got[0].transforms) == 2
    assert got[0].transforms[1].child_frame_id == 'b'
    assert got[0].transforms[1].transform.translation.x == 0.25


class TfProbe:
    """Publish cable_lengths; record tip_pose, /tf and (transient local) /tf_static.

    Inputs carry a stamp of this probe's own (``self.stamp``); unless ``strict`` is false,
    /tf messages with another stamp are dropped, so a test run that happens to share the
    ROS domain cannot feed it.
    """

    def __init__(self, ros, static=True, strict=True):
        self.ros = ros
        self.node = ros.node('tf_probe')
        self.pub = self.node.create_publisher(JointState, 'cable_lengths', 10)
        self.tips, self.tf, self.static = [], [], []
        self.stamp = Time(sec=random.randint(1, 2 ** 30), nanosec=random.randint(0, 10 ** 9 - 1))
        self.strict = strict
        self.node.create_subscription(PoseStamped, 'tip_pose', self.tips.append, 10)
        if TFMessage is not None:
            self.node.create_subscription(TFMessage, '/tf', self._on_tf, 100)
            if static:
                self.subscribe_static()

    def _on_tf(self, msg):
        if not self.strict or (msg.transforms and msg.transforms[0].header.stamp == self.stamp):
            self.tf.append(msg)

    def subscribe_static(self):
        self.node.create_subscription(TFMessage, '/tf_static', self.static.append, STATIC_QOS)

    def send(self, positions, names=NAMES, stamp=None):
        msg = JointState(name=list(names), position=[float(p) for p in positions])
        msg.header.stamp = self.stamp if stamp is None else stamp
        self.ros.spin_until(lambda: self.pub.get_subscription_count() > 0, 10, 'subscription')
        self.pub.publish(msg)

    def wait(self, count=1):
        self.ros.spin_until(lambda: len(self.tips) >= count and len(self.tf) >= count, 10,
                            f'{count} tip_pose and /tf message(s)')


def matrix(transform):
    t = np.eye(4)
    q = transform.rotation
    t[:3, :3] = quaternion_to_matrix([q.x, q.y, q.z, q.w])
    t[:3, 3] = [transform.translation.x, transform.translation.y, transform.translation.z]
    return t


def pose_matrix(pose):
    t = np.eye(4)
    q = pose.orientation
    t[:3, :3] = quaternion_to_matrix([q.x, q.y, q.z, q.w])
    t[:3, 3] = [pose.position.x, pose.position.y, pose.position.z]
    return t


def chain(transforms, base):
    """Compose a list of TransformStamped from ``base``; return {frame: pose in base}."""
    poses = {base: np.eye(4)}
    pending = list(transforms)
    while pending:
        t = next(t for t in pending if t.header.frame_id in poses)
        poses[t.child_frame_id] = poses[t.header.frame_id] @ matrix(t.transform)
        pending.remove(t)
    return poses


@needs_tf2_msgs
@pytest.mark.parametrize('params, lengths, names', [
    ({}, [0.090, 0.070, 0.085], NAMES),
    (TWO, [0.08, 0.085, 0.09, 0.16, 0.17, 0.165], TWO['robot.cable_names']),
])
def test_tf_tree_equals_the_model(ros, params, lengths, names):
    node = ros.add(KinematicsNode(context=ros.context, parameter_overrides=overrides(params)))
    probe = TfProbe(ros)
    probe.send(lengths, names)
    probe.wait()
    n = len(lengths) // 3
    expected = RobotModel.from_params(params).forward(lengths)
    msg = probe.tf[0]
    sections = [f'section_{k + 1}' for k in range(n)]
    assert [t.child_frame_id for t in msg.transforms] == sections
    assert [t.header.frame_id for t in msg.transforms] == ['cdsm_base'] + sections[:-1]
    for t in msg.transforms:                       # stamped like tip_pose: the input's stamp
        assert t.header.stamp == probe.stamp == probe.tips[0].header.stamp
    ros.spin_until(lambda: probe.static, 10, '/tf_static')
    (tip,) = probe.static[-1].transforms
    assert (tip.header.frame_id, tip.child_frame_id) == (sections[-1], 'cdsm_tip')
    assert_allclose(matrix(tip.transform), np.eye(4), atol=0)
    poses = chain(list(msg.transforms) + [tip], 'cdsm_base')
    for k, name in enumerate(sections):
        assert_allclose(poses[name], expected.section_ends[k], atol=1e-12)
    assert_allclose(poses['cdsm_tip'], pose_matrix(probe.tips[0].pose), atol=1e-12)
    assert node.tf_enabled


@needs_tf2_msgs
def test_static_tf_is_latched_and_follows_the_section_count(ros):
    node = ros.add(KinematicsNode(context=ros.context))
    probe = TfProbe(ros, static=False)
    probe.subscribe_static()                       # after the node published it: latched
    ros.spin_until(lambda: probe.static, 10, 'the latched /tf_static')
    assert probe.static[-1].transforms[0].header.frame_id == 'section_1'
    ok = node.set_parameters_atomically([Parameter(k, value=v) for k, v in TWO.items()])
    assert ok.successful, ok.reason
    ros.spin_until(lambda: probe.static[-1].transforms[0].header.frame_id == 'section_2', 10,
                   'tip_frame under section_2')
    assert probe.static[-1].transforms[0].child_frame_id == 'cdsm_tip'


@needs_tf2_msgs
def test_unstamped_input_gets_one_stamp_everywhere(ros):
    ros.add(KinematicsNode(context=ros.context))
    probe = TfProbe(ros, strict=False)
    probe.send([0.08, 0.085, 0.09], stamp=Time())
    probe.wait()
    stamp = probe.tips[0].header.stamp
    assert stamp.sec > 0
    assert probe.tf[0].transforms[0].header.stamp == stamp


@needs_tf2_msgs
def test_frame_prefix_on_every_frame(ros):
    from nav_msgs.msg import Path as PathMsg
    node = ros.add(KinematicsNode(context=ros.context, parameter_overrides=overrides(
        {'frame_prefix': 'arm1/'})))
    probe = TfProbe(ros)
    paths, configs, markers = [], [], []
    probe.node.create_subscription(PathMsg, 'backbone', paths.append, 10)
    probe.node.create_subscription(JointState, 'configuration', configs.append, 10)
    probe.node.create_subscription(MarkerArray, 'markers', markers.append, 10)
    ros.spin_until(lambda: node.count_subscribers('markers') > 0, 10, 'markers subscription')
    probe.send([0.090, 0.070, 0.085])
    probe.wait()
    ros.spin_until(lambda: paths and configs and markers and probe.static, 10, 'every output')
    assert {m.header.frame_id for m in markers[0].markers} == {'arm1/cdsm_base'}
    assert probe.tips[0].header.frame_id == 'arm1/cdsm_base'
    assert paths[0].header.frame_id == 'arm1/cdsm_base'
    assert paths[0].poses[0].header.frame_id == 'arm1/cdsm_base'
    assert configs[0].header.frame_id == 'arm1/cdsm_base'
    (t,) = probe.tf[0].transforms
    assert (t.header.frame_id, t.child_frame_id) == ('arm1/cdsm_base', 'arm1/section_1')
    (tip,) = probe.static[-1].transforms
    assert (tip.header.frame_id, tip.child_frame_id) == ('arm1/section_1', 'arm1/cdsm_tip')
    assert node.frames.tip == 'arm1/cdsm_tip'
    # Changed at run time: every frame follows.
    assert node.set_parameters([Parameter('frame_prefix', value='arm2/')])[0].successful
    probe.send([0.090, 0.070, 0.085])
    probe.wait(2)
    assert probe.tips[1].header.frame_id == 'arm2/cdsm_base'
    assert probe.tf[1].transforms[0].child_frame_id == 'arm2/section_1'
    ros.spin_until(lambda: probe.static[-1].transforms[0].child_frame_id == 'arm2/cdsm_tip',
                   10, 'the new static tip frame')


@pytest.mark.parametrize('name, value, why', [
    ('frame_prefix', '/arm1/', 'must not start with "/"'),
    ('frame_prefix', 'arm 1/', 'whitespace'),
    ('tip_frame', 'section_1', 'must be distinct'),
    ('base_frame', '', 'non-empty'),
])
def test_bad_frames_are_refused(ros, name, value, why):
    node = ros.add(KinematicsNode(context=ros.context))
    result = node.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful and why in result.reason
    assert node.frames == tf.FrameNames('cdsm_base', 'cdsm_tip', ('section_1',))
    with pytest.raises(ValueError, match=why):
        KinematicsNode(context=ros.context, parameter_overrides=overrides({name: value}))


def test_frames_that_collide_until_the_next_change_are_staged(ros):
    # Swapping base and tip one parameter at a time (as ros2 param load does) passes through
    # a set where both are equal: staged, not applied, until the second one arrives.
    node = ros.add(KinematicsNode(context=ros.context))
    assert node.set_parameters([Parameter('base_frame', value='cdsm_tip')])[0].successful
    assert 'must be distinct' in node.pending
    assert node.frames.base == 'cdsm_base'
    assert node.set_parameters([Parameter('tip_frame', value='cdsm_base')])[0].successful
    assert not node.pending and node.frames[:2] == ('cdsm_tip', 'cdsm_base')
    with pytest.raises(ValueError, match='must be distinct'):
        KinematicsNode(context=ros.context, parameter_overrides=overrides(
            {'base_frame': 'cdsm_tip'}))


@needs_tf2_msgs
def test_publish_tf_false_publishes_no_tf_and_can_be_turned_on(ros):
    node = ros.add(KinematicsNode(context=ros.context, parameter_overrides=overrides(
        {'publish_tf': False})))
    probe = TfProbe(ros)
    assert not node.tf_enabled
    assert node.count_publishers('/tf') == 0 and node.count_publishers('/tf_static') == 0
    probe.send([0.090, 0.070, 0.085])
    ros.spin_until(lambda: probe.tips, 10, 'tip_pose')
    ros.spin_for(0.2)
    assert not probe.tf and not probe.static
    assert node.set_parameters([Parameter('publish_tf', value=True)])[0].successful
    assert node.tf_enabled
    ros.spin_until(lambda: probe.static, 10, '/tf_static once turned on')
    probe.send([0.090, 0.070, 0.085])
    probe.wait()
    assert node.set_parameters([Parameter('publish_tf', value=False)])[0].successful
    assert node.count_publishers('/tf') == 0


def test_without_tf2_msgs_the_node_warns_once_and_runs(ros, monkeypatch, capfd):
    # As on a venv whose set-up could not build tf2_msgs: importing it fails.
    monkeypatch.setitem(sys.modules, 'tf2_msgs', None)
    monkeypatch.setitem(sys.modules, 'tf2_msgs.msg', None)
    assert tf.load_tf_message() is None
    node = ros.add(KinematicsNode(context=ros.context))
    assert not node.tf_enabled
    assert node.count_publishers('/tf') == 0
    probe = TfProbe(ros, static=False)
    probe.send([0.090, 0.070, 0.085])
    ros.spin_until(lambda: probe.tips, 10, 'tip_pose')
    err = capfd.readouterr().err
    warnings = [line for line in err.splitlines() if 'tf2_msgs cannot be imported' in line]
    assert len(warnings) == 1 and 'WARN' in warnings[0], err


@needs_tf2_msgs
def test_an_unchanged_input_restamps_every_transform(ros):
    # The transforms of a repeated input are the ones built for the first, restamped: each
    # carries the stamp of its own input.
    node = ros.add(KinematicsNode(context=ros.context, parameter_overrides=overrides(TWO)))
    probe = TfProbe(ros, static=False, strict=False)
    lengths, names = [0.08, 0.085, 0.09, 0.16, 0.17, 0.165], TWO['robot.cable_names']
    first, second = probe.stamp, Time(sec=probe.stamp.sec + 1, nanosec=5)
    probe.send(lengths, names, stamp=first)
    ros.spin_until(lambda: any(m.transforms[0].header.stamp == first for m in probe.tf), 10,
                   'the first /tf')
    out = node.last_outputs
    probe.send(lengths, names, stamp=second)
    ros.spin_until(lambda: any(m.transforms[0].header.stamp == second for m in probe.tf), 10,
                   'the second /tf')
    assert node.last_outputs is out
    mine = [m for m in probe.tf if m.transforms[0].header.stamp in (first, second)]
    assert [[t.header.stamp for t in m.transforms] for m in mine] == [[first] * 2, [second] * 2]
    assert [[t.header.frame_id for t in m.transforms] for m in mine] == \
        [['cdsm_base', 'section_1']] * 2
