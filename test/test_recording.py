"""Recording real published messages into rosbag2 bags, read back by independent readers."""

import ast
import os
from pathlib import Path
import re
import shutil

from geometry_msgs.msg import PoseStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from nav_msgs.msg import Path as PathMsg
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import JointState
import yaml

from cdsm_ros.recording import BagWriter, make_qos, recover_bag, rosbags_internals
from cdsm_ros.recording.recover import recover
from cdsm_ros.recording.rosbags_internals import check_version, RosbagsVersionError
from cdsm_ros.ros.recorder import Recorder

N = 15
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def stamp_ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def record(ros, path, storage, close=True):
    """Publish N JointStates, N PoseStamped and one latched Path; return what was sent."""
    probe = ros.node('probe')
    joints = probe.create_publisher(JointState, 'cable_lengths', 10)
    poses = probe.create_publisher(PoseStamped, 'tip_pose', 10)
    latched = probe.create_publisher(PathMsg, 'backbone', LATCHED)
    path_msg = PathMsg()
    path_msg.header.frame_id = 'cdsm_base'
    path_msg.poses = [PoseStamped() for _ in range(3)]
    latched.publish(path_msg)       # before the recorder exists: only transient_local gets it
    rec = ros.add(Recorder(str(path), ['cable_lengths', 'tip_pose', 'backbone'], storage,
                           context=ros.context))
    ros.spin_until(lambda: len(rec.subscribed) == 3, what='recorder subscriptions')
    ros.spin_until(lambda: joints.get_subscription_count() and poses.get_subscription_count(),
                   what='recorder matched')
    sent = []
    for i in range(N):
        msg = JointState()
        msg.header.stamp = probe.get_clock().now().to_msg()
        msg.name = ['cable_1', 'cable_2', 'cable_3']
        msg.position = [0.08 + 1e-4 * i, 0.085, 0.09]
        joints.publish(msg)
        pose = PoseStamped()
        pose.header.stamp = msg.header.stamp
        pose.pose.position.x = float(i)
        poses.publish(pose)
        sent.append(stamp_ns(msg.header))
    ros.spin_until(lambda: rec.counts.get('/cable_lengths') == N
                   and rec.counts.get('/tip_pose') == N and rec.counts.get('/backbone') == 1,
                   what='all messages recorded')
    if close:
        rec.destroy_node()          # the Ctrl-C path: destroy_node closes the bag
    return rec, sent


@pytest.mark.parametrize('storage, ext', [('mcap', '.mcap'), ('sqlite3', '.db3')])
def test_record_and_read_back_with_rosbags(ros, tmp_path, storage, ext):
    bag = tmp_path / 'trial'
    _, sent = record(ros, bag, storage)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == storage
    # ros2 bag reindex only finds '<name>_<N>.<ext>'.
    assert meta['relative_file_paths'] == [f'trial_0{ext}']
    assert sorted(p.name for p in bag.iterdir()) == ['metadata.yaml', f'trial_0{ext}']
    topics = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    assert topics['/cable_lengths']['message_count'] == N
    assert topics['/backbone']['message_count'] == 1
    qos = topics['/backbone']['topic_metadata']['offered_qos_profiles']
    # Depth and history are not discovered over DDS (rosbag2 records the same).
    assert qos[0]['durability'] == 'transient_local' and qos[0]['reliability'] == 'reliable'
    assert topics['/cable_lengths']['topic_metadata']['offered_qos_profiles'][0][
        'durability'] == 'volatile'
    assert topics['/tip_pose']['topic_metadata']['type'] == 'geometry_msgs/msg/PoseStamped'

    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        got = {}
        times = []
        for conn, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            got.setdefault(conn.topic, []).append(msg)
            times.append(t)
    assert [stamp_ns(m.header) for m in got['/cable_lengths']] == sent
    assert [stamp_ns(m.header) for m in got['/tip_pose']] == sent
    assert [m.pose.position.x for m in got['/tip_pose']] == [float(i) for i in range(N)]
    assert list(got['/cable_lengths'][3].position) == pytest.approx([0.0803, 0.085, 0.09])
    assert len(got['/backbone'][0].poses) == 3
    # Receive times: never before the message was stamped on the same clock.
    assert min(times) >= sent[0] - 10**9 and times == sorted(times)


def test_mcap_reads_with_the_mcap_ros2_decoder(ros, tmp_path):
    bag = tmp_path / 'mc'
    _, sent = record(ros, bag, 'mcap')
    with open(bag / 'mc_0.mcap', 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        stamps, counts = [], {}
        for schema, channel, message, msg in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == '/cable_lengths':
                stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
                assert schema.name == 'sensor_msgs/msg/JointState'
                assert channel.message_encoding == 'cdr'
        summary = reader.get_summary()
    assert counts == {'/cable_lengths': N, '/tip_pose': N, '/backbone': 1}
    assert stamps == sent
    assert summary.statistics.message_count == 2 * N + 1


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_crash_leaves_a_recoverable_bag(ros, tmp_path, storage):
    bag = tmp_path / 'live'
    rec, sent = record(ros, bag, storage, close=False)
    rec.bag.flush()
    # A snapshot of the directory now is what a killed recorder leaves: no metadata.yaml,
    # a storage file without its summary.
    crashed = tmp_path / 'crashed'
    shutil.copytree(bag, crashed)
    assert not (crashed / 'metadata.yaml').exists()
    with pytest.raises(FileNotFoundError, match='Expected metadata file'):
        AnyReader([crashed], default_typestore=TYPESTORE).open()
    fixed = recover_bag(crashed)
    assert fixed == tmp_path / 'crashed_recovered'
    with AnyReader([fixed], default_typestore=TYPESTORE) as reader:
        conns = [c for c in reader.connections if c.topic == '/cable_lengths']
        stamps = [stamp_ns(reader.deserialize(raw, c.msgtype).header)
                  for c, _, raw in reader.messages(connections=conns)]
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert stamps == sent
    assert qos['/backbone'][0].durability.name == 'TRANSIENT_LOCAL'
    rec.destroy_node()
    assert (bag / 'metadata.yaml').exists()


def _joint_state(i):
    msg = TYPESTORE.types['sensor_msgs/msg/JointState'](
        header=TYPESTORE.types['std_msgs/msg/Header'](
            stamp=TYPESTORE.types['builtin_interfaces/msg/Time'](sec=i, nanosec=0),
            frame_id=''),
        name=['cable_1'], position=np.array([0.08 + 1e-4 * i]), velocity=np.zeros(0),
        effort=np.zeros(0))
    return TYPESTORE.serialize_cdr(msg, 'sensor_msgs/msg/JointState')


def test_mcap_cut_mid_chunk_keeps_the_chunks_before_the_cut(tmp_path):
    # A recorder killed while the OS was writing a chunk leaves half of it on disk.
    bag = BagWriter(tmp_path / 'live', 'mcap').open()
    bag.add_topic('/cable_lengths', 'sensor_msgs/msg/JointState', [make_qos()])
    for i in range(10):
        bag.write('/cable_lengths', (i + 1) * 10**9, _joint_state(i))
    bag.flush()
    first = os.path.getsize(bag.storage_file)
    for i in range(10, 20):
        bag.write('/cable_lengths', (i + 1) * 10**9, _joint_state(i))
    bag.flush()
    second = os.path.getsize(bag.storage_file)
    assert second > first
    crashed = tmp_path / 'crashed'
    crashed.mkdir()
    data = bag.storage_file.read_bytes()[:(first + second) // 2]     # inside chunk 2
    (crashed / 'crashed_0.mcap').write_bytes(data)
    bag.close()
    fixed = recover_bag(crashed)
    with AnyReader([fixed], default_typestore=TYPESTORE) as reader:
        stamps = [stamp_ns(reader.deserialize(raw, c.msgtype).header)
                  for c, _, raw in reader.messages()]
    assert stamps == [i * 10**9 for i in range(10)]


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_crashed_bag_under_a_path_with_uri_characters_is_recovered(tmp_path, storage):
    # rosbags' own sqlite writer cannot create a bag under such a path, so it is written
    # elsewhere and moved; the recovery reads it under a path with ?, # and %.
    with BagWriter(tmp_path / 'run', storage) as bag:
        bag.add_topic('/cable_lengths', 'sensor_msgs/msg/JointState', [make_qos()])
        for i in range(3):
            bag.write('/cable_lengths', (i + 1) * 10**9, _joint_state(i))
    crashed = tmp_path / 'a?b#c%20d'
    shutil.copytree(tmp_path / 'run', crashed)
    (crashed / 'metadata.yaml').unlink()
    fixed = recover_bag(crashed, tmp_path / 'fixed')
    with AnyReader([fixed], default_typestore=TYPESTORE) as reader:
        stamps = [stamp_ns(reader.deserialize(raw, c.msgtype).header)
                  for c, _, raw in reader.messages()]
    assert stamps == [0, 10**9, 2 * 10**9]


def test_bag_writer_refusals(tmp_path):
    (tmp_path / 'there').mkdir()
    with pytest.raises(ValueError, match='there exists already'):
        BagWriter(tmp_path / 'there')
    with pytest.raises(ValueError, match="storage 'zip' is not one of"):
        BagWriter(tmp_path / 'x', 'zip')
    with BagWriter(tmp_path / 'y') as bag:
        with pytest.raises(ValueError, match="type 'my_pkg/msg/Thing' is not a ROS 2 Jazzy"):
            bag.add_topic('/t', 'my_pkg/msg/Thing', [make_qos()])
        bag.add_topic('/t', 'std_msgs/msg/String', [make_qos()])
        with pytest.raises(ValueError, match='registered already'):
            bag.add_topic('/t', 'std_msgs/msg/String')
    with pytest.raises(ValueError, match='expected a bag directory with one'):
        recover_bag(tmp_path / 'there')


def test_make_qos_infinite_durations_like_rosbag2():
    q = make_qos()
    assert (q.deadline.sec, q.deadline.nsec) == (9223372036, 854775807)


def test_topic_that_appears_later_is_picked_up(ros, tmp_path):
    rec = ros.add(Recorder(str(tmp_path / 'late'), ['motor_states'], context=ros.context))
    assert rec.subscribed == [] and rec.missing() == []
    probe = ros.node('probe')
    pub = probe.create_publisher(JointState, 'motor_states', 10)
    ros.spin_until(lambda: rec.subscribed == ['/motor_states'], what='periodic discovery')
    ros.spin_until(pub.get_subscription_count, what='matched')
    pub.publish(JointState(name=['motor_1'], position=[0.25]))
    ros.spin_until(lambda: rec.counts.get('/motor_states') == 1, what='message recorded')
    path = rec.close()
    with AnyReader([path], default_typestore=TYPESTORE) as reader:
        (conn, _, raw), = list(reader.messages())
        assert list(reader.deserialize(raw, conn.msgtype).position) == [0.25]


def test_recovery_that_finds_nothing_says_so(tmp_path, caplog):
    # A recorder killed while writing its first chunk leaves no complete message.
    bag = BagWriter(tmp_path / 'live', 'mcap').open()
    bag.add_topic('/cable_lengths', 'sensor_msgs/msg/JointState', [make_qos()])
    for i in range(10):
        bag.write('/cable_lengths', (i + 1) * 10**9, _joint_state(i))
    bag.flush()
    data = bag.storage_file.read_bytes()
    bag.close()
    crashed = tmp_path / 'crashed'
    crashed.mkdir()
    (crashed / 'crashed_0.mcap').write_bytes(data[:len(data) // 2])      # inside the chunk
    result = recover(crashed)
    assert result.path == tmp_path / 'crashed_recovered' and result.messages == 0
    assert result.counts == {}
    assert 'no complete message found in' in caplog.text
    assert recover_bag(tmp_path / 'crashed', tmp_path / 'again') == tmp_path / 'again'


def test_recovery_counts_what_it_copied(tmp_path):
    with BagWriter(tmp_path / 'run', 'sqlite3') as bag:
        bag.add_topic('/cable_lengths', 'sensor_msgs/msg/JointState', [make_qos()])
        for i in range(3):
            bag.write('/cable_lengths', (i + 1) * 10**9, _joint_state(i))
    (tmp_path / 'run' / 'metadata.yaml').unlink()
    result = recover(tmp_path / 'run')
    assert result.counts == {'/cable_lengths': 3} and result.messages == 3


def test_recovery_counts_a_topic_without_messages_as_zero(tmp_path):
    with BagWriter(tmp_path / 'run', 'mcap') as bag:
        bag.add_topic('/cable_lengths', 'sensor_msgs/msg/JointState', [make_qos()])
        bag.add_topic('/tip_pose', 'geometry_msgs/msg/PoseStamped', [make_qos()])
        bag.write('/cable_lengths', 10**9, _joint_state(0))
    (tmp_path / 'run' / 'metadata.yaml').unlink()
    result = recover(tmp_path / 'run')
    assert result.counts == {'/cable_lengths': 1, '/tip_pose': 0} and result.messages == 1


def test_mcap_cut_inside_the_message_index_keeps_the_chunk(tmp_path):
    # The chunk is complete, its message index after it is not: struct.error, not a traceback.
    bag = BagWriter(tmp_path / 'live', 'mcap').open()
    bag.add_topic('/cable_lengths', 'sensor_msgs/msg/JointState', [make_qos()])
    for i in range(10):
        bag.write('/cable_lengths', (i + 1) * 10**9, _joint_state(i))
    bag.flush()
    data = bag.storage_file.read_bytes()
    bag.close()
    crashed = tmp_path / 'crashed'
    crashed.mkdir()
    (crashed / 'crashed_0.mcap').write_bytes(data[:len(data) - 20])
    result = recover(crashed)
    assert result.counts == {'/cable_lengths': 10}


ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize('version', ['0.11.9', '0.11.12', '0.11.10.post1'])
def test_supported_rosbags_releases_pass_the_check(version):
    assert check_version(version) == version


@pytest.mark.parametrize('version', ['0.11.8', '0.12.0', '0.10.4', '1.0', 'unknown'])
def test_other_rosbags_releases_are_refused_naming_the_supported_ones(version):
    with pytest.raises(RosbagsVersionError,
                       match=rf'rosbags {re.escape(version)} is not supported: .*'
                             rf'{re.escape(rosbags_internals.SUPPORTED)}'):
        check_version(version)


def test_installed_and_pinned_rosbags_are_supported():
    assert check_version() == rosbags_internals.installed_version()
    pins = re.findall(r'^rosbags==(\S+)', (ROOT / 'requirements.txt').read_text(), re.M)
    assert len(pins) == 1 and check_version(pins[0]) == pins[0]


# rosbags' public API as its documentation shows it; anything deeper is an internal.
ROSBAGS_PUBLIC = {'rosbags.highlevel', 'rosbags.interfaces', 'rosbags.rosbag2',
                  'rosbags.typesys', 'rosbags.typesys.store'}


def test_rosbags_internals_are_used_in_one_module_only():
    found = {}
    for path in sorted((ROOT / 'cdsm_ros').rglob('*.py')):
        if path.name == 'rosbags_internals.py':
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            names = ([node.module or ''] if isinstance(node, ast.ImportFrom)
                     else [a.name for a in node.names] if isinstance(node, ast.Import) else [])
            bad = [n for n in names if n.startswith('rosbags.') and n not in ROSBAGS_PUBLIC]
            if bad:
                found.setdefault(str(path.relative_to(ROOT)), []).extend(bad)
    assert found == {}
