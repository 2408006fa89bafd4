"""The trial, record, report and shapes commands: refusals, outputs, Ctrl-C."""

import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys

import matplotlib.image
import numpy as np
import pytest
from rclpy.serialization import serialize_message
import yaml

from cdsm_ros.cli import main
from cdsm_ros.recording import BagWriter, make_qos
from cdsm_ros.recording.recover import _mcap_records

REPO = Path(__file__).resolve().parent.parent


def run(capsys, *argv):
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def one_line_error(err: str, command: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f'cdsm {command}: error: ')
    return lines[0]


def test_trial_refuses_a_bad_step_before_anything_starts(capsys, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump({'steps': [{'motor_angles': [0, 0, 0]},
                                             {'motor_angles': [0, 3.0, 0]}]}))
    status, out, err = run(capsys, 'trial', bad)
    assert status == 2 and out == ''
    line = one_line_error(err, 'trial')
    assert "step 2 (motor_angles): field 'motor_angles' = [0, 3.0, 0]" in line
    assert 'motor_2' in line and re.search(r'\[-2(\.0)?, 2(\.0)?\] rad', line)


def test_trial_refusal_uses_the_params_file_limits(capsys, tmp_path):
    params = tmp_path / 'p.yaml'
    params.write_text(yaml.safe_dump({'/**': {'ros__parameters': {'actuation': {
        'angle_min': [-0.1, -0.1, -0.1], 'angle_max': [0.1, 0.1, 0.1]}}}}))
    status, _, err = run(capsys, 'trial', REPO / 'config/trials/paper_table1.yaml', '--params',
                         params)
    assert status == 2
    assert 'step 2 (cable_lengths)' in one_line_error(err, 'trial')


def test_trial_check_lists_the_steps(capsys):
    status, out, _ = run(capsys, 'trial', REPO / 'config/trials/paper_table1.yaml', '--check')
    assert status == 0
    assert 'step 2: cable_lengths [0.09, 0.07, 0.085] ramp 1 s hold 2 s' in out
    assert out.strip().endswith('6 steps, 18 s')


def test_trial_missing_file_and_bad_rate(capsys, tmp_path):
    status, _, err = run(capsys, 'trial', tmp_path / 'none.yaml')
    assert status == 2 and 'cannot read trial file' in one_line_error(err, 'trial')


@pytest.mark.parametrize('option, value, match', [
    ('--rate', '0', '--rate 0 is not allowed: it must be in [0.1, 1000] Hz'),
    ('--rate', '0.05', '--rate 0.05 is not allowed: it must be in [0.1, 1000] Hz'),
    ('--rate', '5000', '--rate 5000 is not allowed: it must be in [0.1, 1000] Hz'),
    ('--timeout', '0', '--timeout 0 is not allowed: it must be in (0, 3600] s'),
    ('--timeout', '-1', '--timeout -1 is not allowed: it must be in (0, 3600] s'),
])
def test_trial_out_of_range_options_are_one_line(capsys, option, value, match):
    status, _, err = run(capsys, 'trial', REPO / 'config/trials/circle.yaml', option, value)
    assert status == 2 and match in one_line_error(err, 'trial')


@pytest.mark.parametrize('option, value', [('--timeout', 'nan'), ('--rate', 'inf'),
                                           ('--rate', 'fast')])
def test_trial_non_numbers_are_argparse_errors(capsys, option, value):
    with pytest.raises(SystemExit) as exc:
        main(['trial', str(REPO / 'config/trials/circle.yaml'), option, value])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and 'Traceback' not in err
    assert f'argument {option}: {value!r} is not a' in err.strip().splitlines()[-1]


def test_trial_without_a_suite_says_so(capsys):
    status, _, err = run(capsys, 'trial', REPO / 'config/trials/paper_table1.yaml',
                         '--timeout', '0.3')
    assert status == 1
    assert 'no actuator after 0.3 s: nothing subscribes to cable_length_commands' in err


def test_record_refusals(capsys, tmp_path):
    (tmp_path / 'taken').mkdir()
    status, _, err = run(capsys, 'record', '--output', tmp_path / 'taken', '--duration', '1')
    assert status == 2 and 'exists already' in one_line_error(err, 'record')
    status, _, err = run(capsys, 'record', '--duration', '-1')
    assert status == 2 and '--duration -1.0' in one_line_error(err, 'record')
    status, _, err = run(capsys, 'record', '--recover', tmp_path / 'taken')
    assert status == 2 and 'one .mcap or .db3' in one_line_error(err, 'record')
    with pytest.raises(SystemExit) as exc:
        main(['record', '--storage', 'zip'])
    assert exc.value.code == 2


def test_record_ctrl_c_closes_the_bag(ros, tmp_path):
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from sensor_msgs.msg import JointState
    probe = ros.node('probe')
    # Transient-local (the recorder then subscribes so too): a message published between the
    # publisher seeing the subscription and the subscription seeing the publisher is kept
    # for it, not lost to discovery (the CI run that lost one).
    pub = probe.create_publisher(JointState, 'cable_lengths', QoSProfile(
        depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    out = tmp_path / 'rec'
    proc = subprocess.Popen([sys.executable, '-m', 'cdsm_ros.cli', 'record', '-o', str(out),
                             'cable_lengths'], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=dict(os.environ), cwd=str(REPO))
    try:
        ros.spin_until(lambda: pub.get_subscription_count() > 0, timeout=30,
                       what='cdsm record subscribed')
        for i in range(5):
            msg = JointState(name=['cable_1'], position=[0.08 + i * 1e-3])
            msg.header.stamp.sec = i + 1
            pub.publish(msg)
        # Wait until the messages are on disk (flushed each second), then Ctrl-C.
        storage = out / 'rec_0.mcap'
        ros.spin_until(lambda: storage.exists() and len(list(_mcap_records(storage)[1])) == 5,
                       timeout=30, what='messages flushed by cdsm record')
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, stderr.decode()
    result = json.loads(stdout)
    assert result['counts'] == {'/cable_lengths': 5}
    meta = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['message_count'] == 5 and meta['version'] == 9


def small_bag(path):
    from geometry_msgs.msg import PoseStamped
    with BagWriter(path) as bag:
        bag.add_topic('/tip_pose', 'geometry_msgs/msg/PoseStamped', [make_qos()])
        for i in range(4):
            pose = PoseStamped()
            pose.pose.position.x = 0.01 * i
            pose.pose.position.z = 0.085
            bag.write('/tip_pose', 10**9 + i * 10**8, serialize_message(pose))


def test_report_prints_the_summary(capsys, tmp_path):
    small_bag(tmp_path / 'b')
    status, out, _ = run(capsys, 'report', tmp_path / 'b', '-o', tmp_path / 'r')
    assert status == 0
    summary = json.loads(out)
    assert summary['topics']['/tip_pose']['count'] == 4
    assert summary['tip']['path_length_m'] == pytest.approx(0.03)
    assert summary['duration_s'] == pytest.approx(0.3)
    assert (tmp_path / 'r' / 'tip_pose.csv').exists()
    assert (tmp_path / 'r' / 'tip_trajectory.png').stat().st_size > 10_000
    assert set(summary['plots_skipped']) == {'cable_lengths', 'motor_angles',
                                             'tracking_error', 'hold_shapes'}


def test_report_refuses_bad_bags(capsys, tmp_path):
    status, out, err = run(capsys, 'report', tmp_path / 'nothing')
    assert status == 2 and out == ''
    assert 'nothing does not exist' in one_line_error(err, 'report')
    (tmp_path / 'empty').mkdir()
    status, _, err = run(capsys, 'report', tmp_path / 'empty')
    assert status == 2 and 'has no metadata.yaml' in one_line_error(err, 'report')


def test_shapes_writes_a_png(capsys, tmp_path):
    png = tmp_path / 'fig7.png'
    status, out, _ = run(capsys, 'shapes', '--units', 'mm', '-o', png,
                         90, 70, 85, 80, 85, 90, 75, 90, 85, 70, 95, 80)
    assert status == 0
    tips = json.loads(out)['tips']
    assert tips[0] == pytest.approx([-17.16, -16.51, 76.84], abs=0.01)   # paper Table 1 row 1
    assert png.stat().st_size > 10_000
    image = matplotlib.image.imread(png)[..., :3]
    assert np.mean(np.any(image < 0.9, axis=-1)) > 0.01


@pytest.mark.parametrize('argv, match', [
    (['shapes', '0.09', '0.07'], 'got 2 cable length(s): give whole sets of 3'),
    (['shapes', '0.09', '0.07', 'x'], "cable length L3 = 'x' is not a number"),
    (['shapes', '0.01', '0.1', '0.01'], 'cable set 1: cable lengths [0.01, 0.1, 0.01] m are '
                                        'geometrically impossible'),
    (['shapes', '-o', 'x.jpg', '0.085', '0.085', '0.085'], "--output 'x.jpg'"),
])
def test_shapes_refusals(capsys, tmp_path, argv, match):
    status, _, err = run(capsys, *argv)
    assert status == 2
    assert match in one_line_error(err, 'shapes')
