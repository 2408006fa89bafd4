"""tip_controller as its own process (the installed executable, on its class's executor).

The actuator (simulated drives) runs in the test's process, in the same namespace: the
controller process must take a target, move the cables there and report it reached on
/diagnostics, then stop cleanly on SIGINT and SIGTERM.
"""

import os
import random
import signal
import uuid

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
import numpy as np
import pytest
from ros_harness import overrides
from sensor_msgs.msg import JointState
from test_shutdown import assert_clean, BIN, Command, PARAMS

from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.ros.actuator_node import ActuatorNode
from cdsm_ros.tip_status import parse_tip_status, TipControlState

TARGET = (0.02, 0.0, 0.08)


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_moves_to_a_target_and_stops_cleanly(ros, signum):
    ns = f'/tip_proc_{random.randint(0, 10 ** 9)}'       # no other run's node answers
    ros.add(ActuatorNode(context=ros.context, namespace=ns, parameter_overrides=overrides(
        {'actuation.channel': f'tip_proc_{uuid.uuid4().hex}'})))
    argv = [BIN / 'tip_controller', '--ros-args', '--params-file', PARAMS, '-r',
            f'__ns:={ns}']
    with Command(argv, int(os.environ['ROS_DOMAIN_ID'])) as cmd:
        probe = ros.node('tip_proc_probe')
        statuses, lengths = [], []

        def on_diag(msg):
            status = parse_tip_status(msg.status, f'{ns}/tip_controller')
            if status is not None:
                statuses.append(status)
        probe.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 50)
        probe.create_subscription(JointState, f'{ns}/cable_lengths', lengths.append, 50)
        pub = probe.create_publisher(PointStamped, f'{ns}/tip_target', 10)
        ros.spin_until(lambda: pub.get_subscription_count() > 0, 30, 'the node subscription')
        ros.spin_until(lambda: statuses, 30, 'its first status')     # it has its inputs
        msg = PointStamped()
        msg.header.frame_id = 'cdsm_base'
        msg.point.x, msg.point.y, msg.point.z = TARGET
        done = {TipControlState.REACHED, TipControlState.REFUSED}

        def answered():
            # A target sent before the actuator's first /diagnostics (or cable lengths) reach
            # the controller is refused as not ready: send it again.
            if statuses[-1].state is TipControlState.REFUSED and \
                    ') mm refused: ' in statuses[-1].reason:
                pub.publish(msg)
                del statuses[:-1]
                return False
            return statuses[-1].state in done and statuses[-1].targets
        pub.publish(msg)
        ros.spin_until(answered, 30, 'the target reached or refused')
        assert statuses[-1].state is TipControlState.REACHED, statuses[-1]
        model = RobotModel.from_params({})
        tip = model.forward(np.array(lengths[-1].position), backbone=False).tip[:3, 3]
        assert np.linalg.norm(tip - TARGET) <= 1e-4
        cmd.send(signum)
        assert_clean(cmd)
