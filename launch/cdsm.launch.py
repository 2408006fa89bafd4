"""Start the cdsm_ros suite as separate processes (for a ROS 2 Jazzy install).

Arguments
---------
params_file : path
    One params file for every node (default: this package's config/cdsm.yaml).
namespace : str
    Namespace of every node and topic (default: none).
use_sim : bool
    True: the motor simulator runs as its own process (``motor_sim_node``) on the SocketCAN
    channel ``sim_channel`` (default ``vcan0``), and the actuator node talks to it there.
    False: the actuator node uses the CAN settings of the params file (e.g. config/
    cdsm_hardware.yaml: socketcan on can0, drives disabled until ``~/enable``).
sim_channel : str
    SocketCAN channel for the simulation (create it with ``sudo ip link add dev vcan0 type
    vcan && sudo ip link set up vcan0``).

Example::

    ros2 launch cdsm_ros cdsm.launch.py use_sim:=true
    ros2 launch cdsm_ros cdsm.launch.py use_sim:=false \
        params_file:=$(ros2 pkg prefix cdsm_ros)/share/cdsm_ros/config/cdsm_hardware.yaml
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    """Describe the suite: actuator, simulator (optional), kinematics and workspace nodes."""
    default_params = os.path.join(get_package_share_directory('cdsm_ros'), 'config',
                                  'cdsm.yaml')
    params = LaunchConfiguration('params_file')
    namespace = LaunchConfiguration('namespace')
    use_sim = LaunchConfiguration('use_sim')
    channel = LaunchConfiguration('sim_channel')
    # In simulation the drives live in another process, so the bus must be a real
    # (virtual) SocketCAN device rather than python-can's in-process `virtual` interface.
    sim_can = {'actuation.interface': 'socketcan', 'actuation.channel': channel,
               'actuation.simulate': False, 'actuation.enable_on_start': True}

    def node(executable, condition=None, extra=()):
        return Node(package='cdsm_ros', executable=executable, name=executable,
                    namespace=namespace, parameters=[params, *extra], output='screen',
                    emulate_tty=True, condition=condition)

    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='params file for every node'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the nodes and topics'),
        DeclareLaunchArgument('use_sim', default_value='true',
                              description='run the motor simulator on sim_channel'),
        DeclareLaunchArgument('sim_channel', default_value='vcan0',
                              description='SocketCAN channel of the simulation'),
        node('motor_sim_node', IfCondition(use_sim),
             [{'actuation.interface': 'socketcan', 'actuation.channel': channel}]),
        node('actuator_node', IfCondition(use_sim), [sim_can]),
        node('actuator_node', UnlessCondition(use_sim)),
        node('kinematics_node'),
        node('workspace_node'),
    ])
