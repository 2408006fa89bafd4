"""Names and types of every topic of the suite.

The one list that the nodes, the recorder and the report share. Topic names are relative
(they follow the namespace); ``/diagnostics`` is absolute by ROS convention.

=========================  ===============================  ==========================
name                       type                             published by
=========================  ===============================  ==========================
motor_commands             std_msgs/Float64MultiArray       user / trial runner [rad]
cable_length_commands      std_msgs/Float64MultiArray       user / trial runner [m]
motor_states               sensor_msgs/JointState           actuator_node [rad, rad/s]
cable_lengths              sensor_msgs/JointState           actuator_node [m, m/s]
tip_pose                   geometry_msgs/PoseStamped        kinematics_node [m]
backbone                   nav_msgs/Path                    kinematics_node [m]
configuration              sensor_msgs/JointState           kinematics_node (see below)
markers                    visualization_msgs/MarkerArray   kinematics_node
workspace/points           sensor_msgs/PointCloud2          workspace_node [m]
workspace/markers          visualization_msgs/MarkerArray   workspace_node
/diagnostics               diagnostic_msgs/DiagnosticArray  actuator_node
trial/schedule             std_msgs/String                  trial runner (see below)
=========================  ===============================  ==========================

``configuration`` carries, per section k (1-based), four named entries in ``position``:
``section_<k>/arc_length`` [m], ``section_<k>/curvature`` [1/m],
``section_<k>/bending_plane`` [rad], ``section_<k>/bend_angle`` [rad] (a plot tool picks
them out by name, e.g. ``/configuration/position[1]`` or by ``name``).

``trial/schedule`` (transient-local, depth 1) carries one JSON message per trial played, sent
when the first ramp starts: the trial's name, ``start_time_ns`` (the trial's start on the
runner's clock, the clock of a bag's receive times) and per step its ``label``, ``kind``,
``target`` (in the unit of its topic), ``angles_rad`` and ``ramp_begin_s``, ``ramp_end_s``,
``hold_begin_s``, ``hold_end_s`` [s from the start]. ``cdsm report`` takes the holds from it
(see :func:`cdsm_ros.ros.trial_runner.schedule_json`).
"""

from typing import List

MOTOR_COMMANDS = 'motor_commands'
CABLE_LENGTH_COMMANDS = 'cable_length_commands'
MOTOR_STATES = 'motor_states'
CABLE_LENGTHS = 'cable_lengths'
TIP_POSE = 'tip_pose'
BACKBONE = 'backbone'
CONFIGURATION = 'configuration'
MARKERS = 'markers'
WORKSPACE_POINTS = 'workspace/points'
WORKSPACE_MARKERS = 'workspace/markers'
DIAGNOSTICS = '/diagnostics'
TRIAL_SCHEDULE = 'trial/schedule'

#: Fields of the configuration topic, per section, in order.
CONFIGURATION_FIELDS = ('arc_length', 'curvature', 'bending_plane', 'bend_angle')

#: Topic -> type (``pkg/msg/Type``) of everything the suite publishes or is commanded with;
#: the default topic set of ``cdsm record``.
SUITE_TOPICS = {
    MOTOR_COMMANDS: 'std_msgs/msg/Float64MultiArray',
    CABLE_LENGTH_COMMANDS: 'std_msgs/msg/Float64MultiArray',
    MOTOR_STATES: 'sensor_msgs/msg/JointState',
    CABLE_LENGTHS: 'sensor_msgs/msg/JointState',
    TIP_POSE: 'geometry_msgs/msg/PoseStamped',
    BACKBONE: 'nav_msgs/msg/Path',
    CONFIGURATION: 'sensor_msgs/msg/JointState',
    MARKERS: 'visualization_msgs/msg/MarkerArray',
    WORKSPACE_POINTS: 'sensor_msgs/msg/PointCloud2',
    WORKSPACE_MARKERS: 'visualization_msgs/msg/MarkerArray',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
    TRIAL_SCHEDULE: 'std_msgs/msg/String',
}


def configuration_names(n_sections: int) -> List[str]:
    """Entry names of the configuration topic for ``n_sections`` sections."""
    return [f'section_{k + 1}/{field}' for k in range(n_sections)
            for field in CONFIGURATION_FIELDS]
