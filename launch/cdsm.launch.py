"""Start the cdsm_ros suite as separate processes (for a ROS 2 Jazzy install).

Arguments
---------
use_sim : bool (default true)
    true: simulated drives. With ``sim_channel`` empty (the default) they run inside the
    actuator process on python-can's ``virtual`` bus: nothing to set up. With
    ``sim_channel`` naming a SocketCAN channel (``vcan0``) they run as their own process
    (``motor_sim_node``) on that channel and the actuator talks to them there.
    false: real drives, with the CAN settings of the params file and no simulator.
params_file : path (default: config/cdsm.yaml with use_sim, config/cdsm_hardware.yaml without)
    One params file for every node.
sim_channel : str (default '')
    SocketCAN channel of a simulation in its own process (create one with ``sudo ip link
    add dev vcan0 type vcan && sudo ip link set up vcan0``).
namespace : str (default '')
    Namespace of every node and topic.
frame_prefix : str (default '')
    Prepended to every frame id (``arm1/`` -> ``arm1/cdsm_base``), so that two arms in two
    namespaces do not collide in RViz.
log_level : str (default info)
    debug | info | warn | error | fatal, for every node.
autostart : bool (default true)
    The actuator (a managed node, launch_ros ``LifecycleNode``) configures and activates
    itself as it starts; false leaves it unconfigured: ``ros2 lifecycle set /actuator_node
    configure``, then ``activate`` (its ``autostart`` parameter).
twin : path (default '': no twin)
    Params file of a twin (``config/twin.yaml``): starts ``tracker_sim_node`` with the
    params file and then this one, a true robot whose parameters differ from the model's
    and a simulated tracker that publishes its tip on ``tip_measured``; the tip controller
    closes its loop on that tracker.

When a CAN node (the actuator, or the simulator process) exits, the whole launch shuts
down: a robot whose driver died must not go on looking alive (respawning it would re-arm
drives behind the user's back).

Example::

    ros2 launch cdsm_ros cdsm.launch.py
    ros2 launch cdsm_ros cdsm.launch.py namespace:=arm1 frame_prefix:=arm1/
    ros2 launch cdsm_ros cdsm.launch.py use_sim:=false     # config/cdsm_hardware.yaml, can0
    ros2 launch cdsm_ros cdsm.launch.py autostart:=false   # then: ros2 lifecycle set ...
    ros2 launch cdsm_ros cdsm.launch.py twin:=config/twin.yaml   # + the twin's tracker
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node

from cdsm_ros.params.file import load_params
from cdsm_ros.twin import closed_loop_params, TrackerSettings

_TRUE = ('true', '1', 'yes', 'on')


def _stop_the_suite(context, *args, **kwargs):
    """Shut the launch down when a CAN node exits, unless it is shutting down already.

    A second Shutdown during the first one (Ctrl-C stops the nodes, and their exits would
    ask again) makes launch_ros shut its ROS adapter (the LifecycleNode's) down twice: an
    exception and exit status 1.
    """
    if context.is_shutdown:
        return []
    return [Shutdown(reason='a CAN node exited: the whole suite stops')]


def _nodes(context, *args, **kwargs):
    """Resolve the arguments and return the node actions."""
    share = get_package_share_directory('cdsm_ros')
    use_sim = LaunchConfiguration('use_sim').perform(context).strip().lower() in _TRUE
    params = LaunchConfiguration('params_file').perform(context) or os.path.join(
        share, 'config', 'cdsm.yaml' if use_sim else 'cdsm_hardware.yaml')
    channel = LaunchConfiguration('sim_channel').perform(context)
    namespace = LaunchConfiguration('namespace').perform(context)
    prefix = {'frame_prefix': LaunchConfiguration('frame_prefix').perform(context)}
    level = LaunchConfiguration('log_level').perform(context)
    autostart = LaunchConfiguration('autostart').perform(context).strip().lower() in _TRUE
    twin = LaunchConfiguration('twin').perform(context).strip()

    def node(executable, extra=(), on_exit=None):
        # The actuator is a managed node: launch_ros follows its transitions (and can send
        # it ChangeState events); its own autostart parameter makes the first ones.
        action = LifecycleNode if executable == 'actuator_node' else Node
        if action is LifecycleNode:
            extra = [*extra, {'autostart': autostart}]
        return action(package='cdsm_ros', executable=executable, name=executable,
                      namespace=namespace, parameters=[params, *extra], output='screen',
                      arguments=['--ros-args', '--log-level', level],
                      # No ANSI colour codes in the launch log files.
                      additional_env={'RCUTILS_COLORIZED_OUTPUT': '0'}, on_exit=on_exit)

    stop = [OpaqueFunction(function=_stop_the_suite)]
    if not use_sim:
        actuators = [node('actuator_node', [{'actuation.simulate': False}], stop)]
    elif not channel:
        actuators = [node('actuator_node', [{'actuation.interface': 'virtual',
                                             'actuation.simulate': True}], stop)]
    else:
        can = {'actuation.interface': 'socketcan', 'actuation.channel': channel}
        actuators = [node('motor_sim_node', [can], stop),
                     node('actuator_node', [{**can, 'actuation.simulate': False}], stop)]
    closed_loop = {}
    if twin:
        # The tip controller closes its loop on the twin's tracker (topic, frame, mount).
        closed_loop = closed_loop_params(TrackerSettings.from_params(
            load_params(os.path.abspath(twin), 'tracker_sim_node')))
    nodes = actuators + [node('kinematics_node', [prefix]), node('workspace_node', [prefix]),
                         node('tip_controller', [{**prefix, **closed_loop}])]
    if twin:
        # The twin's file after the suite's: the true robot's values win.
        nodes.append(node('tracker_sim_node', [os.path.abspath(twin)]))
    return nodes


def generate_launch_description() -> LaunchDescription:
    """Describe the suite: actuator, simulator, kinematics, workspace, tip control, twin."""
    return LaunchDescription([
        DeclareLaunchArgument('use_sim', default_value='true',
                              description='simulated drives (true) or real ones (false)'),
        DeclareLaunchArgument('params_file', default_value='',
                              description='params file for every node (default: '
                                          'config/cdsm.yaml, or cdsm_hardware.yaml without '
                                          'use_sim)'),
        DeclareLaunchArgument('sim_channel', default_value='',
                              description='SocketCAN channel of a simulator in its own '
                                          "process ('': in the actuator, virtual bus)"),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the nodes and topics'),
        DeclareLaunchArgument('frame_prefix', default_value='',
                              description='prefix of every frame id (e.g. arm1/)'),
        DeclareLaunchArgument('log_level', default_value='info',
                              description='debug | info | warn | error | fatal'),
        DeclareLaunchArgument('autostart', default_value='true',
                              description='the actuator configures and activates itself '
                                          '(false: unconfigured until ros2 lifecycle set '
                                          '/actuator_node configure)'),
        DeclareLaunchArgument('twin', default_value='',
                              description="params file of a twin's true robot and tracker "
                                          '(e.g. config/twin.yaml): starts tracker_sim_node; '
                                          "'': none"),
        OpaqueFunction(function=_nodes),
    ])
