"""The suite as one: bringup in-process (motor command -> tip pose) and as executables."""

import os
from pathlib import Path
import signal
import subprocess
import sys
import uuid

from geometry_msgs.msg import PoseStamped
import numpy as np
from numpy.testing import assert_allclose
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from test_shutdown import assert_clean, BAD_OUTPUT, Command, new_domain

from cdsm_ros.actuation.config import ActuationConfig
from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.kinematics.paper import PAPER_TABLE_1
from cdsm_ros.ros import bringup
from cdsm_ros.ros.actuator_node import ActuatorNode
from cdsm_ros.ros.bringup import NODE_NAMES
from cdsm_ros.ros.kinematics_node import KinematicsNode
from cdsm_ros.ros.motor_sim_node import MotorSimNode
from cdsm_ros.ros.runtime import NodeThreadsExecutor
from cdsm_ros.ros.tip_controller import TipController
from cdsm_ros.ros.workspace_node import WorkspaceNode

BIN = Path(sys.prefix) / 'bin'
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def suite(ros):
    return ros.suite('bringup')


def test_motor_command_to_tip_pose(ros, suite):
    assert [n.get_name() for n in suite] == list(NODE_NAMES)
    probe = ros.node('chain_probe')
    tips, lengths = {}, {}

    def keep(table):
        return lambda m: table.__setitem__((m.header.stamp.sec, m.header.stamp.nanosec), m)
    probe.create_subscription(PoseStamped, 'tip_pose', keep(tips), 50)
    probe.create_subscription(JointState, 'cable_lengths', keep(lengths), 50)
    pub = probe.create_publisher(Float64MultiArray, 'motor_commands', 10)
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 10, 'actuator subscription')
    spool = ActuationConfig.from_params({}).spool
    target_lengths = np.array(PAPER_TABLE_1[0][0]) * 1e-3          # 90, 70, 85 mm
    angles = spool.lengths_to_angles(target_lengths)
    assert_allclose(angles, [-0.5, 1.5, 0.0], atol=1e-12)           # r 10 mm, L0 85 mm
    pub.publish(Float64MultiArray(data=angles.tolist()))
    model = RobotModel.from_params({})
    expected = model.forward(target_lengths, backbone=False).tip

    def arrived():
        for stamp, tip in tips.items():
            p = tip.pose.position
            if np.allclose([p.x, p.y, p.z], expected[:3, 3], atol=1e-6) and stamp in lengths:
                return stamp
        return None
    stamp = ros.spin_until(arrived, 20, 'the tip of the commanded cable set')
    # The tip is the model's answer for the measured lengths of the same stamp, exactly.
    measured = np.array(lengths[stamp].position)
    assert_allclose(measured, target_lengths, atol=1e-6)
    p = tips[stamp].pose.position
    assert_allclose([p.x, p.y, p.z], model.forward(measured, backbone=False).tip[:3, 3],
                    atol=1e-12)


def test_with_a_twin_the_tip_controller_closes_its_loop_on_the_twins_tracker(ros):
    nodes = ros.suite('bringup', twin=str(REPO / 'config' / 'twin.yaml'))
    tip = next(n for n in nodes if isinstance(n, TipController))
    tracker = next(n for n in nodes if n.get_name() == 'tracker_sim_node')
    assert tip.get_parameter('tip_measured_topic').value == tracker.settings.topic
    assert tip.get_parameter('measured_frame').value == tracker.settings.frame_id
    # config/twin.yaml mounts the tracker over the robot: [0.1, -0.05, 0.6, 1, 0, 0, 0].
    assert_allclose(tip.get_parameter('base_in_measured_frame').value,
                    [0.1, -0.05, 0.6, 1.0, 0.0, 0.0, 0.0], atol=1e-12)


def test_workspace_service_under_bringup(ros, suite):
    client = ros.node('ws_client').create_client(Trigger, '/workspace_node/compute')
    response = ros.call(client, Trigger.Request(), timeout=60)
    assert response.success and '"reach": 0.105' in response.message


def test_bringup_executable_stops_cleanly_on_sigint():
    # Ctrl-C once the kinematics node has logged its start-up line: whether the workspace node
    # is still being created or the suite already serves is down to timing (a few ms either
    # way), so each of those moments is hit for sure by the in-process test below.
    channel = f'exe_{uuid.uuid4().hex}'
    argv = [BIN / 'bringup', '--ros-args', '-p', f'actuation.channel:={channel}',
            '-p', 'workspace.compute_on_start:=false']
    with Command(argv, new_domain()) as cmd:
        cmd.wait_for('cable_1', 30)      # the kinematics node's start-up line
        cmd.send(signal.SIGINT)
        assert_clean(cmd, 'bringup: stopped; drives idle')


#: The moments of a bringup that a signal can hit: while each node is created, and serving.
STEPS = {'motor_sim_node': MotorSimNode.__init__, 'actuator_node': ActuatorNode.__init__,
         'kinematics_node': KinematicsNode.__init__, 'workspace_node': WorkspaceNode.__init__,
         'tip_controller': TipController.__init__,
         'serving': NodeThreadsExecutor.spin_once}


@pytest.mark.parametrize('step', list(STEPS))
def test_sigint_at_each_step_of_bringup_stops_it_in_order(step, capfd):
    # bringup's main in this process, and a real SIGINT to it as the main thread enters the
    # step (sys.setprofile sees the call): the moment is exact, not a race with the output
    # of a subprocess. The signal only sets the runtime's flag; the nodes still being made
    # are made, then executor, nodes and context go down with the drives idle.
    code = STEPS[step].__code__
    sent = []

    def at_step(frame, event, arg) -> None:
        if event == 'call' and frame.f_code is code and not sent:
            sent.append(step)
            os.kill(os.getpid(), signal.SIGINT)
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    sys.setprofile(at_step)
    try:
        status = bringup.main(['--ros-args', '-p', f'actuation.channel:=step_{uuid.uuid4().hex}',
                               '-p', 'workspace.compute_on_start:=false'])
    finally:
        sys.setprofile(None)
        for signum, handler in handlers.items():     # it leaves them ignored, as it exits
            signal.signal(signum, handler)
    err = capfd.readouterr().err
    assert sent == [step] and status == 0, err
    assert err.count('bringup: stopped; drives idle') == 1, err
    for bad in BAD_OUTPUT:
        assert bad not in err, err


def run_params(tmp_path: Path) -> Path:
    """Write config/cdsm.yaml with a CAN channel of its own and no start-up workspace."""
    params = tmp_path / 'run.yaml'
    params.write_text((REPO / 'config' / 'cdsm.yaml').read_text()
                      .replace('channel: cdsm_sim', f'channel: run_{uuid.uuid4().hex}')
                      .replace('compute_on_start: true', 'compute_on_start: false'))
    return params


def test_cdsm_run_once_reproduces_the_paper(tmp_path):
    params = run_params(tmp_path)
    proc = subprocess.run([str(BIN / 'cdsm'), 'run', '--once', '--params', str(params)],
                          capture_output=True, text=True, timeout=120,
                          env=dict(os.environ, ROS_DOMAIN_ID=str(new_domain())))
    assert proc.returncode == 0, proc.stderr
    rows = [line.split() for line in proc.stdout.splitlines() if line[:3].strip().isdigit()]
    assert len(rows) == 4
    for row, (cables, paper_error) in zip(rows, PAPER_TABLE_1):
        commanded = [float(v) for v in row[1:4]]
        measured = [float(v) for v in row[4:7]]
        assert commanded == list(cables)
        assert_allclose(measured, cables, atol=0.005)
        assert float(row[-2]) == pytest.approx(paper_error, abs=0.005)
    assert 'mean distance from the straight pose: 21.01 mm' in proc.stdout
    assert 'Traceback' not in proc.stderr and 'never retrieved' not in proc.stderr
    assert proc.stderr.count('cdsm run: stopped; drives idle') == 1, proc.stderr


def test_cdsm_run_serving_keeps_no_subscription_of_its_table(ros, tmp_path):
    # The table's runner kept cable_lengths and tip_pose while the suite served: the
    # kinematics node then computed a tip pose for every input, for nobody (24 % of a core).
    params = run_params(tmp_path)
    # In the test session's domain (conftest.py), where the harness's probe lives.
    with Command([BIN / 'cdsm', 'run', '--params', params],
                 int(os.environ['ROS_DOMAIN_ID'])) as cmd:
        cmd.wait_for('serving:', 90)
        probe = ros.node('run_probe')

        def subscribers(topic):
            return sorted(i.node_name for i in probe.get_subscriptions_info_by_topic(topic))
        # The suite's other endpoints, made before the table's, are known to the probe...
        ros.spin_until(lambda: subscribers('/tip_target') == ['tip_controller']
                       and 'actuator_node' in subscribers('/cable_length_commands'), 30,
                       'the suite discovered')
        # ... and nothing takes the measurements the table needed.
        ros.spin_until(lambda: subscribers('/tip_pose') == []
                       and subscribers('/cable_lengths') == [], 30,
                       'no subscriber of tip_pose and cable_lengths while serving')
        cmd.send(signal.SIGINT)
        assert_clean(cmd, 'cdsm run: stopped; drives idle')


def test_cdsm_run_refuses_a_bad_params_file(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters: [1\n')
    proc = subprocess.run([str(BIN / 'cdsm'), 'run', '--once', '--params', str(bad)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and 'is not valid YAML' in proc.stderr
