"""The report of a recorded bag: CSV rows, summary numbers, plots and bad-bag refusals."""

import csv
import json
import shutil

from geometry_msgs.msg import PoseStamped
import matplotlib.image
from nav_msgs.msg import Path as PathMsg
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from cdsm_ros.actuation.spool import SpoolMapping
from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.report import make_report, read_bag
from cdsm_ros.ros.recorder import Recorder

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
MODEL = RobotModel.from_params({})
SPOOL = SpoolMapping.uniform(3, 0.010, 0.085, 2.0)
TARGETS = [[0.5, -0.5, 0.0], [0.0, 0.3, -0.3], [0.0, 0.0, 0.0]]
PER_HOLD = 8


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    """Record a scripted 'trial' from a probe node: commands, then feedback lagging behind."""
    from ros_harness import RosHarness
    ros = RosHarness()
    path = tmp_path_factory.mktemp('report') / 'run'
    try:
        probe = ros.node('probe')
        pubs = {'motor_commands': probe.create_publisher(Float64MultiArray, 'motor_commands',
                                                         10),
                'motor_states': probe.create_publisher(JointState, 'motor_states', 10),
                'cable_lengths': probe.create_publisher(JointState, 'cable_lengths', 10),
                'tip_pose': probe.create_publisher(PoseStamped, 'tip_pose', 10),
                'backbone': probe.create_publisher(PathMsg, 'backbone', 10)}
        rec = ros.add(Recorder(str(path), list(pubs), context=ros.context))
        ros.spin_until(lambda: len(rec.subscribed) == 5
                       and all(p.get_subscription_count() for p in pubs.values()),
                       what='recorder ready')
        sent = 0
        current = np.zeros(3)
        for target in TARGETS:
            cmd = Float64MultiArray()
            cmd.data = [float(v) for v in target]
            pubs['motor_commands'].publish(cmd)
            sent += 1
            ros.spin_until(lambda: rec.counts['/motor_commands'] == sent and
                           sum(rec.counts.values()) == (sent - 1) * 4 * PER_HOLD + sent,
                           what='command recorded')
            for k in range(PER_HOLD):
                current = current + 0.5 * (np.asarray(target) - current)   # first-order lag
                stamp = probe.get_clock().now().to_msg()
                js = JointState(name=['motor_1', 'motor_2', 'motor_3'],
                                position=current.tolist())
                js.header.stamp = stamp
                pubs['motor_states'].publish(js)
                q = SPOOL.angles_to_lengths(current)
                cl = JointState(name=['cable_1', 'cable_2', 'cable_3'], position=q.tolist())
                cl.header.stamp = stamp
                pubs['cable_lengths'].publish(cl)
                fk = MODEL.forward(q)
                pose = PoseStamped()
                pose.header.stamp = stamp
                pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = \
                    (float(v) for v in fk.tip[:3, 3])
                pubs['tip_pose'].publish(pose)
                path_msg = PathMsg()
                path_msg.header.stamp = stamp
                for T in fk.backbone:
                    p = PoseStamped()
                    p.pose.position.x, p.pose.position.y, p.pose.position.z = \
                        (float(v) for v in T[:3, 3])
                    path_msg.poses.append(p)
                pubs['backbone'].publish(path_msg)
                expected = (sent - 1) * 4 * PER_HOLD + sent + 4 * (k + 1)
                ros.spin_until(lambda: sum(rec.counts.values()) == expected,
                               what='feedback recorded')
        rec.destroy_node()
    finally:
        ros.close()
    return path


def messages(bag):
    out = {}
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
    return out


@pytest.fixture(scope='module')
def report(bag, tmp_path_factory):
    return make_report(bag, tmp_path_factory.mktemp('out') / 'rep', min_hold=1e-6)


def test_csv_rows_equal_message_counts(bag, report):
    msgs = messages(bag)
    assert set(report.csv) == set(msgs)
    for topic, rows in msgs.items():
        with report.csv[topic].open() as f:
            table = list(csv.DictReader(f))
        assert len(table) == len(rows)
        assert [int(r['bag_time_ns']) for r in table] == [t for t, _ in rows]
    with report.csv['/motor_states'].open() as f:
        first = next(csv.DictReader(f))
    assert float(first['position.motor_1']) == msgs['/motor_states'][0][1].position[0]


def test_summary_numbers_equal_the_messages(bag, report):
    msgs = messages(bag)
    s = json.loads((report.output / 'summary.json').read_text())
    assert s == report.summary
    start = min(t for rows in msgs.values() for t, _ in rows)
    end = max(t for rows in msgs.values() for t, _ in rows)
    assert s['duration_s'] == pytest.approx((end - start) * 1e-9)
    assert s['message_count'] == sum(len(v) for v in msgs.values()) == 3 + 4 * 3 * PER_HOLD
    for topic, rows in msgs.items():
        t = (np.array([x for x, _ in rows]) - start) * 1e-9      # ns ints: exact differences
        stats = s['topics'][topic]
        assert stats['count'] == len(rows)
        if len(rows) > 1:
            assert stats['rate_hz'] == pytest.approx((len(t) - 1) / (t[-1] - t[0]))
            assert stats['max_gap_s'] == pytest.approx(np.max(np.diff(t)))
    # Tracking error: each measured state against the last command received before it.
    cmds = msgs['/motor_commands']
    errors = []
    for t, m in msgs['/motor_states']:
        before = [c for tc, c in cmds if tc <= t]
        if before:
            errors.append(np.asarray(m.position) - np.asarray(before[-1].data))
    errors = np.array(errors)
    assert s['tracking']['samples'] == len(errors) == 3 * PER_HOLD
    assert s['tracking']['rms_rad'] == pytest.approx(np.sqrt(np.mean(errors ** 2)))
    assert s['tracking']['max_abs_rad'] == pytest.approx(np.max(np.abs(errors)))
    assert s['tracking']['per_motor']['motor_2']['max_abs_rad'] == pytest.approx(
        np.max(np.abs(errors[:, 1])))
    xyz = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z]
                    for _, m in msgs['/tip_pose']])
    assert s['tip']['source'] == 'tip_pose'
    assert s['tip']['path_length_m'] == pytest.approx(
        np.sum(np.linalg.norm(np.diff(xyz, axis=0), axis=1)))
    assert s['tip']['reach_max_m'] == pytest.approx(np.max(np.linalg.norm(xyz, axis=1)))
    assert s['tip']['min_m'] == pytest.approx(xyz.min(axis=0).tolist())
    # One hold per command; its shape is the last backbone received in it.
    assert [h['commanded_angles_rad'] for h in s['holds']] == TARGETS
    last_tip = msgs['/backbone'][-1][1].poses[-1].pose.position
    assert s['holds'][-1]['tip_m'] == pytest.approx([last_tip.x, last_tip.y, last_tip.z])
    assert s['holds'][0]['backbone_from'] == 'backbone'


@pytest.mark.parametrize('name', ['tip_trajectory', 'cable_lengths', 'motor_angles',
                                  'tracking_error', 'hold_shapes'])
def test_plots_written_and_not_blank(report, name):
    png = report.plots[name]
    assert png.stat().st_size > 10_000
    image = matplotlib.image.imread(png)[..., :3]
    ink = np.mean(np.any(image < 0.9, axis=-1))      # share of pixels that are not white
    assert 0.01 < ink < 0.9
    assert report.summary['plots'][name] == png.name


def test_report_without_tip_pose_uses_the_model(bag, tmp_path):
    # A bag of only cable lengths (e.g. the kinematics node was not running).
    from cdsm_ros.recording import BagWriter, make_qos
    light = tmp_path / 'light'
    with AnyReader([bag], default_typestore=TYPESTORE) as reader, \
            BagWriter(light, 'sqlite3') as out:
        conns = [c for c in reader.connections if c.topic == '/cable_lengths']
        out.add_topic('/cable_lengths', 'sensor_msgs/msg/JointState', [make_qos()])
        q = []
        for c, t, raw in reader.messages(connections=conns):
            out.write('/cable_lengths', t, raw)
            q.append(reader.deserialize(raw, c.msgtype).position)
    rep = make_report(light, tmp_path / 'r')
    tips = MODEL.forward(np.array(q), backbone=False).tip[:, :3, 3]
    assert rep.summary['tip']['source'] == 'model tip from cable_lengths'
    assert rep.summary['tip']['reach_max_m'] == pytest.approx(
        np.max(np.linalg.norm(tips, axis=1)))
    assert rep.summary['tracking'] is None
    assert 'tracking_error' in rep.summary['plots_skipped']
    assert rep.summary['storage'] == 'sqlite3'


def test_bad_bags_are_refused_by_name(bag, tmp_path):
    with pytest.raises(ValueError, match=r'bag .*nowhere does not exist'):
        read_bag(tmp_path / 'nowhere')
    (tmp_path / 'file').write_text('x')
    with pytest.raises(ValueError, match=r'bag .*file is not a directory'):
        read_bag(tmp_path / 'file')
    crashed = tmp_path / 'crashed'
    shutil.copytree(bag, crashed)
    (crashed / 'metadata.yaml').unlink()
    with pytest.raises(ValueError, match=r'crashed has no metadata.yaml but has storage '
                                         r"file\(s\) \['run_0.mcap'\].*cdsm record --recover"):
        read_bag(crashed)
    (tmp_path / 'empty').mkdir()
    with pytest.raises(ValueError, match=r'empty has no metadata.yaml$'):
        read_bag(tmp_path / 'empty')
    broken = tmp_path / 'broken'
    shutil.copytree(bag, broken)
    (broken / 'metadata.yaml').write_text('just: text\n')
    with pytest.raises(ValueError, match=r'broken: metadata.yaml is not rosbag2 metadata'):
        read_bag(broken)
    cut = tmp_path / 'cut'
    shutil.copytree(bag, cut)
    data = (cut / 'run_0.mcap').read_bytes()
    (cut / 'run_0.mcap').write_bytes(data[:len(data) // 2])
    # Cut inside its only chunk: no complete message, said so (never a report of nothing).
    with pytest.raises(ValueError, match=r'bag .*cut: no message in its storage file\(s\) '
                                         r'\[.run_0.mcap.\].*cut before its first complete'):
        read_bag(cut)


def _write_bag(path, topics):
    """Write ``{topic: (msgtype, [(t_ns, message), ...])}`` into a new mcap bag."""
    from cdsm_ros.recording import BagWriter, make_qos
    with BagWriter(path, 'mcap') as out:
        for topic, (msgtype, rows) in topics.items():
            out.add_topic(topic, msgtype, [make_qos()])
            for t, msg in rows:
                out.write(topic, t, TYPESTORE.serialize_cdr(msg, msgtype))
    return path


def _array(values):
    Msg = TYPESTORE.types['std_msgs/msg/Float64MultiArray']
    Layout = TYPESTORE.types['std_msgs/msg/MultiArrayLayout']
    return Msg(layout=Layout(dim=[], data_offset=0), data=np.array(values, float))


def _states(position, t_ns):
    Msg = TYPESTORE.types['sensor_msgs/msg/JointState']
    Header = TYPESTORE.types['std_msgs/msg/Header']
    Time = TYPESTORE.types['builtin_interfaces/msg/Time']
    return Msg(header=Header(stamp=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9),
                             frame_id=''),
               name=['motor_1', 'motor_2', 'motor_3'], position=np.array(position, float),
               velocity=np.zeros(0), effort=np.zeros(0))


def test_one_wrong_width_command_is_left_out_and_the_rest_kept(tmp_path):
    s = 10**9
    cmds = [(1 * s, _array([0.1, 0.2, 0.3])), (2 * s, _array([9.0, 9.0, 9.0, 9.0])),
            (3 * s, _array([0.0, 0.0, 0.0]))]
    states = [(t * s // 2, _states([0.05, 0.1, 0.15], t * s // 2)) for t in (3, 5, 7)]
    bag = _write_bag(tmp_path / 'wide', {
        '/motor_commands': ('std_msgs/msg/Float64MultiArray', cmds),
        '/motor_states': ('sensor_msgs/msg/JointState', states)})
    rep = make_report(bag, tmp_path / 'r', min_hold=0.5)
    track = rep.summary['tracking']
    assert track is not None and track['commands_from'] == ['motor_commands']
    # 1.5 s and 2.5 s against the first command (the 4-value one was refused), 3.5 s the last.
    errors = np.array([[-0.05, -0.1, -0.15], [-0.05, -0.1, -0.15], [0.05, 0.1, 0.15]])
    assert track['samples'] == 3
    assert track['max_abs_rad'] == pytest.approx(0.15)
    assert track['rms_rad'] == pytest.approx(np.sqrt(np.mean(errors ** 2)))
    holds = rep.summary['holds']
    assert [h['commanded_angles_rad'] for h in holds] == [[0.1, 0.2, 0.3], [0.0, 0.0, 0.0]]
    assert holds[0]['end_s'] - holds[0]['begin_s'] == pytest.approx(2.0)


def test_find_matches_suite_topic_names_exactly(tmp_path):
    s = 10**9
    Markers = TYPESTORE.types['visualization_msgs/msg/MarkerArray']
    bag = _write_bag(tmp_path / 'ns', {
        '/workspace/markers': ('visualization_msgs/msg/MarkerArray', [(s, Markers(markers=[]))]),
        '/robot_1/motor_states': ('sensor_msgs/msg/JointState', [(s, _states([0, 0, 0], s))])})
    data = read_bag(bag)
    assert data.find('markers') is None
    assert data.find('workspace/markers').topic == '/workspace/markers'
    assert data.find('motor_states').topic == '/robot_1/motor_states'
    assert data.find('/motor_states') is None
