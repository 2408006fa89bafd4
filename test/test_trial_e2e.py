"""End to end: a short trial on the in-process suite, recorded, read back and reported."""

import json
import os
import subprocess
import sys

from geometry_msgs.msg import PoseStamped

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
import yaml

from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.report import make_report
from cdsm_ros.ros.bringup import create_nodes
from cdsm_ros.ros.recorder import Recorder
from cdsm_ros.ros.trial_runner import TrialRunner
from cdsm_ros.trials import parse_trial, TrialLimits

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
STEPS = [
    {'cable_lengths': [0.090, 0.070, 0.085], 'ramp_time': 0.3, 'hold_time': 0.5},
    {'bend': {'bend_angle': 0.3, 'bending_plane': 1.0}, 'ramp_time': 0.3, 'hold_time': 0.5},
    {'motor_angles': [0.0, 0.0, 0.0], 'ramp_time': 0.3, 'hold_time': 0.5},
]


@pytest.fixture
def suite(ros):
    # A channel of its own, so no other test's virtual bus hears these drives.
    params = {'actuation.channel': f'e2e_{id(ros)}', 'workspace.samples': 2000}
    for node in create_nodes(params, ros.context):
        ros.add(node)
    return ros


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def test_trial_recorded_and_reported(suite, tmp_path):
    ros = suite
    limits = TrialLimits.from_params({})
    trial = parse_trial({'steps': STEPS}, limits, 'e2e')
    bag = tmp_path / 'e2e'
    recorder = ros.add(Recorder(str(bag), context=ros.context))
    seen = {'/tip_pose': [], '/motor_states': [], '/motor_commands': []}
    probe = ros.node('probe')
    probe.create_subscription(PoseStamped, 'tip_pose', seen['/tip_pose'].append, 100)
    probe.create_subscription(JointState, 'motor_states', seen['/motor_states'].append, 100)
    probe.create_subscription(Float64MultiArray, 'motor_commands',
                              seen['/motor_commands'].append, 100)

    def ready():
        recorder.discover()
        return not recorder.missing() and '/tip_pose' in recorder.subscribed

    runner = ros.add(TrialRunner(trial=trial, ready=ready, context=ros.context,
                                 parameter_overrides=[]))
    ros.spin_until(lambda: runner.done, timeout=30.0, what='trial played')
    assert runner.ok, runner.error

    # The last setpoint reaches the bag before it is closed.
    def commands_recorded():
        c = recorder.counts
        return c.get('/motor_commands', 0) + c.get('/cable_length_commands', 0)

    ros.spin_until(lambda: commands_recorded() == runner.published,
                   what='every command recorded')
    counts = recorder.counts
    path = recorder.close()

    # rosbags' AnyReader: every command the runner published is there, in order.
    with AnyReader([path], default_typestore=TYPESTORE) as reader:
        msgs = {}
        for conn, t, raw in reader.messages():
            msgs.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
    assert {t: len(v) for t, v in msgs.items()} == counts
    assert len(msgs['/motor_commands']) + len(msgs['/cable_length_commands']) \
        == runner.published
    assert len(msgs['/cable_length_commands']) > 0 and len(msgs['/motor_commands']) > 0
    assert np.allclose(msgs['/motor_commands'][-1][1].data, [0.0, 0.0, 0.0])
    # The probe saw the same tip messages (by stamp) as the bag holds while both listened.
    bag_tips = [stamp_ns(m) for _, m in msgs['/tip_pose']]
    probe_tips = [stamp_ns(m) for m in seen['/tip_pose']]
    common = sorted(set(bag_tips) & set(probe_tips))
    assert len(common) > 10 and bag_tips == sorted(bag_tips)

    # mcap's own reader and ROS 2 decoder agree with rosbags.
    with open(path / 'e2e_0.mcap', 'rb') as f:
        decoded = {}
        for _, channel, _, msg in make_reader(
                f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            decoded.setdefault(channel.topic, []).append(msg)
    assert {t: len(v) for t, v in decoded.items()} == counts
    assert [stamp_ns(m) for m in decoded['/tip_pose']] == bag_tips

    # The report's numbers are the numbers of the recorded messages.
    report = make_report(path, tmp_path / 'report')
    summary = json.loads((tmp_path / 'report' / 'summary.json').read_text())
    assert summary['topics']['/motor_states']['count'] == len(msgs['/motor_states'])
    xyz = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z]
                    for _, m in msgs['/tip_pose']])
    assert summary['tip']['path_length_m'] == pytest.approx(
        np.sum(np.linalg.norm(np.diff(xyz, axis=0), axis=1)))
    assert summary['tip']['reach_max_m'] == pytest.approx(np.max(np.linalg.norm(xyz, axis=1)))
    # Three holds, and at the end of each the robot is where the trial sent it.
    model = RobotModel.from_params({})
    assert len(summary['holds']) == 3
    for hold, step in zip(summary['holds'], trial.steps):
        assert np.allclose(hold['commanded_angles_rad'], step.angles, atol=1e-12)
        assert np.allclose(hold['measured_lengths_m'], step.lengths, atol=2e-4)
        want = model.forward(step.lengths).tip[:3, 3]
        assert np.allclose(hold['tip_m'], want, atol=1e-3)
    assert summary['tracking']['samples'] > 0
    for name in ('tip_trajectory', 'cable_lengths', 'motor_angles', 'tracking_error',
                 'hold_shapes'):
        assert report.plots[name].stat().st_size > 10_000


def test_cdsm_trial_plays_and_records(suite, tmp_path):
    """``cdsm trial FILE --record DIR`` in its own process, against the suite in this one."""
    ros = suite
    trial_file = tmp_path / 'short.yaml'
    trial_file.write_text(yaml.safe_dump({'ramp_time': 0.2, 'hold_time': 0.3,
                                          'steps': STEPS[:2]}))
    bag = tmp_path / 'cli_bag'
    proc = subprocess.Popen([sys.executable, '-m', 'cdsm_ros.cli', 'trial', str(trial_file),
                             '--record', str(bag), '--timeout', '20'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=dict(os.environ))
    try:
        ros.spin_until(lambda: proc.poll() is not None, timeout=60, what='cdsm trial exit')
    finally:
        if proc.poll() is None:
            proc.kill()
    stdout, stderr = proc.communicate()
    err = stderr.decode()
    assert proc.returncode == 0, err
    assert 'step 2/2 done' in err and f'messages to {bag}' in err
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        last = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(
            connections=[c for c in reader.connections if c.topic == '/cable_length_commands'])]
    assert counts['/cable_length_commands'] > 0 and counts['/tip_pose'] > 0
    assert counts['/motor_states'] > 0 and counts['/backbone'] > 0
    want = TrialLimits.from_params({}).bend_lengths([0.3], [1.0], [0.085])
    assert np.allclose(last[-1].data, want)
