"""kinematics_node as its own process (the installed executable, on rclpy's EventsExecutor).

The node's main spins it on the executor its class names (``KinematicsNode.EXECUTOR``): the
process must serve its topics and parameter services on it, restamp an unchanged input, and
stop cleanly on SIGINT and SIGTERM.
"""

import os
import random
import signal

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from test_shutdown import assert_clean, BIN, Command, PARAMS


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_serves_restamps_takes_parameters_and_stops_cleanly(ros, signum):
    ns = f'/kin_proc_{random.randint(0, 10 ** 9)}'       # no other run's node answers
    argv = [BIN / 'kinematics_node', '--ros-args', '--params-file', PARAMS, '-r',
            f'__ns:={ns}']
    # In the test session's domain (conftest.py), where the harness's node lives.
    with Command(argv, int(os.environ['ROS_DOMAIN_ID'])) as cmd:
        probe = ros.node('kin_proc_probe')
        pub = probe.create_publisher(JointState, f'{ns}/cable_lengths', 10)
        tips = []
        probe.create_subscription(PoseStamped, f'{ns}/tip_pose', tips.append, 10)
        ros.spin_until(lambda: pub.get_subscription_count() > 0, 30, 'the node subscription')
        ros.spin_until(lambda: probe.count_publishers(f'{ns}/tip_pose') > 0, 30, 'tip_pose')

        def send(nanosec):
            msg = JointState(name=['cable_1', 'cable_2', 'cable_3'],
                             position=[0.090, 0.070, 0.085])
            msg.header.stamp = Time(sec=3, nanosec=nanosec)
            pub.publish(msg)
        for i in range(1, 4):           # the same lengths: each one answered, restamped
            send(i)
            ros.spin_until(lambda: len(tips) >= i, 30, f'tip_pose {i}')
        assert [t.header.stamp.nanosec for t in tips] == [1, 2, 3]
        assert tips[0].pose == tips[2].pose
        client = probe.create_client(SetParameters, f'{ns}/kinematics_node/set_parameters')
        ros.spin_until(client.service_is_ready, 30, 'the parameter service')
        request = SetParameters.Request(parameters=[
            ParameterMsg(name='base_frame',
                         value=Parameter('base_frame', value='arm_base').get_parameter_value())])
        future = client.call_async(request)
        ros.spin_until(future.done, 30, 'the parameter set')
        assert future.result().results[0].successful, future.result().results[0].reason
        send(4)
        ros.spin_until(lambda: len(tips) >= 4, 30, 'tip_pose after the set')
        assert tips[3].header.frame_id == 'arm_base' and tips[3].pose == tips[0].pose
        cmd.send(signum)
        assert_clean(cmd)
