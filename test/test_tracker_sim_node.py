"""tracker_sim_node: the twin's tracker in-process, as its own process, and in `cdsm run --twin`.

The published pose is checked against the twin library (:mod:`cdsm_ros.twin`) for the motor
state the test published, the latency by stamps: a pose stamped t shows the motor state that
was the latest at t, and arrives no earlier than t + latency.
"""

import os
import uuid

from builtin_interfaces.msg import Time
from conftest import DEFAULT_PARAMS, REPO
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
from ros_harness import overrides
from sensor_msgs.msg import JointState
from test_shutdown import assert_clean, BIN, Command

from cdsm_ros.kinematics.rotations import matrix_to_quaternion
from cdsm_ros.params.file import load_params
from cdsm_ros.ros.tracker_sim_node import TrackerSimNode
from cdsm_ros.twin import TrueRobot

TWIN = REPO / 'config' / 'twin.yaml'
MOTORS = ['motor_1', 'motor_2', 'motor_3']
A, B = [0.3, -0.2, 0.1], [-0.4, 0.5, 0.2]


def twin_params(**changes):
    """Return what tracker_sim_node gets: the suite's file, the twin's, then ``changes``."""
    return {**load_params(DEFAULT_PARAMS, 'cdsm'), **load_params(TWIN, 'tracker_sim_node'),
            **changes}


def pose_of(transform):
    """[x, y, z, qx, qy, qz, qw] as a PoseStamped carries it (float64)."""
    return [*transform[:3, 3].tolist(), *matrix_to_quaternion(transform[:3, :3]).tolist()]


def pose_in(msg):
    p, q = msg.pose.position, msg.pose.orientation
    return [p.x, p.y, p.z, q.x, q.y, q.z, q.w]


def transform_of(msg):
    from cdsm_ros.twin import pose_to_matrix
    return pose_to_matrix(pose_in(msg))


class Probe:
    """Publishes motor_states and collects tip_measured with its receive time [ns]."""

    def __init__(self, ros, ns):
        self.node = ros.node('tracker_probe')
        self.pub = self.node.create_publisher(JointState, f'{ns}/motor_states', 10)
        self.got = []
        self.node.create_subscription(
            PoseStamped, f'{ns}/tip_measured',
            lambda m: self.got.append((m, self.node.get_clock().now().nanoseconds)), 10)
        ros.spin_until(lambda: self.pub.get_subscription_count() > 0, 30, 'the subscription')
        ros.spin_until(lambda: self.node.count_publishers(f'{ns}/tip_measured') > 0, 30,
                       'the tip_measured publisher')

    def send(self, angles, names=MOTORS):
        """Publish a motor state stamped now; return its stamp [ns]."""
        now = self.node.get_clock().now()
        msg = JointState(name=list(names), position=[float(a) for a in angles])
        msg.header.stamp = now.to_msg()
        self.pub.publish(msg)
        return now.nanoseconds


def stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def make(ros, ns, **params):
    return ros.add(TrackerSimNode(context=ros.context, namespace=ns,
                                  cli_args=['--ros-args', '--params-file', str(TWIN)],
                                  parameter_overrides=overrides(params)))


def test_publishes_the_true_tip_in_the_tracker_frame_latency_after_its_stamp(ros):
    ns = f'/twin_{uuid.uuid4().hex[:8]}'
    latency = 0.2
    node = make(ros, ns, **{'tracker.latency': latency, 'tracker.position_noise': 0.0,
                            'tracker.orientation_noise': 0.0})
    twin = TrueRobot.from_params(twin_params())
    probe = Probe(ros, ns)
    ros.spin_for(0.1)                       # ten ticks: nothing without a motor state
    assert probe.got == [] and node.measurements == 0
    t_a = probe.send(A)
    ros.spin_until(lambda: probe.got, 10, 'a measurement of A')
    t_b = probe.send(B)
    ros.spin_until(lambda: any(pose_in(m) == pose_of(twin.tip_from_motor_angles(B))
                               for m, _ in probe.got), 10, 'a measurement of B')
    for msg, received in probe.got:
        stamp = stamp_ns(msg)
        assert msg.header.frame_id == 'tracker'
        assert stamp >= t_a                              # nothing from before the first state
        assert received - stamp >= latency * 1e9         # published latency after its stamp
        # The pose is the true tip of the motor state that was the latest at its stamp.
        assert pose_in(msg) == pose_of(twin.tip_from_motor_angles(A if stamp < t_b else B))
    assert [stamp_ns(m) for m, _ in probe.got] == sorted(stamp_ns(m) for m, _ in probe.got)
    assert node.measurements >= len(probe.got)       # (it goes on publishing meanwhile)
    # The tracker frame is not the base frame: twin.yaml's tracker looks down from 0.6 m.
    assert not np.allclose(twin.tip_from_motor_angles(A), twin.tip_in_base(A))
    assert np.allclose(np.linalg.inv(twin.base_to_tracker) @ transform_of(probe.got[0][0]),
                       twin.tip_in_base(A))


def test_the_noise_is_the_configured_one_around_the_true_tip(ros):
    ns = f'/twin_{uuid.uuid4().hex[:8]}'
    make(ros, ns)                                        # twin.yaml: 0.2 mm, 1 mrad
    twin = TrueRobot.from_params(twin_params())
    probe = Probe(ros, ns)
    probe.send(A)
    ros.spin_until(lambda: len(probe.got) >= 100, 30, '100 measurements')
    true = twin.tip_from_motor_angles(A)
    offsets = np.array([transform_of(m)[:3, 3] for m, _ in probe.got[:100]]) - true[:3, 3]
    # 100 draws of the seeded generator: the sample deviation within 30 % of 0.2 mm, the
    # mean within 4 standard errors of the true tip.
    np.testing.assert_allclose(offsets.std(axis=0), 0.0002, rtol=0.3)
    assert np.all(np.abs(offsets.mean(axis=0)) < 4 * 0.0002 / np.sqrt(100))
    angles = [np.linalg.norm(np.linalg.inv(true[:3, :3]) @ transform_of(m)[:3, :3]
                             - np.eye(3)) for m, _ in probe.got[:100]]
    assert 0.0 < np.median(angles) < 0.01


def test_a_motor_state_it_cannot_use_publishes_nothing(ros):
    ns = f'/twin_{uuid.uuid4().hex[:8]}'
    node = make(ros, ns, **{'tracker.latency': 0.0})
    probe = Probe(ros, ns)
    probe.send(A[:2], names=['motor_1', 'motor_2'])      # a partial set: a drive is stale
    probe.send(A, names=['m1', 'm2', 'm3'])
    ros.spin_until(lambda: node.refused == 2, 10, 'both motor states skipped')
    ros.spin_for(0.1)
    assert probe.got == [] and "names ['m1', 'm2', 'm3'] do not match" in node.last_refusal
    probe.send(A)
    ros.spin_until(lambda: probe.got, 10, 'a measurement once a usable state came')


@pytest.mark.parametrize('params, message', [
    ({'tracker.base_to_tracker': [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0]},
     'tracker.base_to_tracker: the quaternion'),
    ({'tracker.rate': 0.0}, "parameter 'tracker.rate'"),
    ({'tracker.rate': 100}, "parameter 'tracker.rate' has the wrong type"),
    ({'tracker.topic': 'no spaces'}, "tracker.topic = 'no spaces' is not a valid topic name"),
    ({'actuation.spool_radius': [0.01, 0.0, 0.01]},
     'the true robot: actuation.spool_radius must be > 0 m'),
    ({'actuation.motor_names': ['motor_1', 'motor_2']}, 'one motor per cable is needed'),
])
def test_bad_parameters_are_refused_with_their_name(ros, params, message):
    with pytest.raises(ValueError) as info:
        TrackerSimNode(context=ros.context, parameter_overrides=overrides(params))
    assert message in str(info.value)


def test_as_ros2_run_runs_it_and_stops_cleanly_on_sigint(ros):
    ns = f'/twin_proc_{uuid.uuid4().hex[:8]}'
    argv = [BIN / 'tracker_sim_node', '--ros-args', '--params-file', DEFAULT_PARAMS,
            '--params-file', TWIN, '-r', f'__ns:={ns}']
    with Command(argv, int(os.environ['ROS_DOMAIN_ID'])) as cmd:
        probe = Probe(ros, ns)
        probe.send(A)
        ros.spin_until(lambda: len(probe.got) >= 3, 30, 'measurements from the process')
        true = TrueRobot.from_params(twin_params()).tip_from_motor_angles(A)
        for msg, _ in probe.got:
            assert msg.header.frame_id == 'tracker'
            assert np.linalg.norm(transform_of(msg)[:3, 3] - true[:3, 3]) < 10 * 0.0002
        cmd.wait_for('twin: a simulated tracker', 30)
        cmd.send(2)                                          # SIGINT
        assert_clean(cmd)


def test_cdsm_run_with_a_twin_measures_the_tip_millimetres_from_the_model(ros):
    """The open-loop error of config/twin.yaml's robot (5 % off): a few millimetres."""
    argv = [BIN / 'cdsm', 'run', '--twin', TWIN]
    with Command(argv, int(os.environ['ROS_DOMAIN_ID'])) as cmd:
        cmd.wait_for('serving:', 120)
        assert 'twin: tracker_sim_node publishes tip_measured in frame tracker' in cmd.out
        node = ros.node('twin_run_probe')
        latest = {}
        for topic, kind in (('/tip_pose', PoseStamped), ('/tip_measured', PoseStamped),
                            ('/motor_states', JointState)):
            node.create_subscription(kind, topic, lambda m, t=topic: latest.__setitem__(t, m),
                                     10)
        ros.spin_until(lambda: len(latest) == 3, 30, 'tip_pose, tip_measured, motor_states')
        # At rest after the table (the last set held): every topic shows the same pose.
        state, measured, model_tip = (latest['/motor_states'], latest['/tip_measured'],
                                      latest['/tip_pose'])
        assert list(state.name) == MOTORS and measured.header.frame_id == 'tracker'
        twin = TrueRobot.from_params(twin_params())
        true = twin.tip_from_motor_angles(list(state.position))
        seen = transform_of(measured)
        assert np.linalg.norm(seen[:3, 3] - true[:3, 3]) < 10 * 0.0002      # noise only
        in_base = np.linalg.inv(twin.base_to_tracker) @ seen
        error = np.linalg.norm(in_base[:3, 3] - transform_of(model_tip)[:3, 3])
        predicted = np.linalg.norm(twin.tip_in_base(list(state.position))[:3, 3]
                                   - transform_of(model_tip)[:3, 3])
        print(f'open-loop error of the twin: {error * 1e3:.2f} mm measured, '
              f'{predicted * 1e3:.2f} mm without noise')
        assert 1e-3 < predicted < 2e-2                       # millimetres
        assert abs(error - predicted) < 10 * 0.0002
        cmd.send(2)
        assert_clean(cmd, 'cdsm run: stopped; drives idle')


def test_stamps_are_node_clock_times(ros):
    """A motor state without a stamp counts from its arrival (node clock), as elsewhere."""
    ns = f'/twin_{uuid.uuid4().hex[:8]}'
    make(ros, ns, **{'tracker.latency': 0.0})
    probe = Probe(ros, ns)
    before = probe.node.get_clock().now().nanoseconds
    msg = JointState(name=MOTORS, position=A)
    msg.header.stamp = Time()
    probe.pub.publish(msg)
    ros.spin_until(lambda: probe.got, 10, 'a measurement')
    assert stamp_ns(probe.got[0][0]) >= before


@pytest.mark.parametrize('text, message', [
    ('    tracker:\n      rate: 0.0\n', 'tracker.rate = 0.0 is not allowed'),
    ('    tracker:\n      latncy: 0.1\n', "unknown parameter(s) ['tracker.latncy']"),
    ('    actuation:\n      spool_radius: [0.01, 0.01]\n',
     'actuation.spool_radius = [0.01, 0.01] is not allowed: one value per motor (3'),
])
def test_cdsm_run_refuses_a_bad_twin_file_before_anything_starts(tmp_path, capsys, text,
                                                                 message):
    from cdsm_ros.cli import main
    bad = tmp_path / 'twin.yaml'
    bad.write_text('/**/tracker_sim_node:\n  ros__parameters:\n' + text)
    assert main(['run', '--twin', str(bad)]) == 2
    out, err = capsys.readouterr()
    assert out == '' and len(err.splitlines()) == 1 and message in err, err
