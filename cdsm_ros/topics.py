"""Names and types of every topic of the suite: the one table of them.

The nodes, the recorder and the report take their names from here, and ``test_topics``
checks the README's Interfaces table against :data:`TOPICS`. Topic names are relative (they
follow the namespace); ``/diagnostics`` is absolute by ROS convention.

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

``tip_measured`` is the tip as a tracker measures it, in the tracker's frame (not the base):
from a real tracker's driver, or from the twin's ``tracker_sim_node`` (its ``tracker.topic``
parameter, whose default this is; see :mod:`cdsm_ros.twin`).

``tip_target_error`` (geometry_msgs/Vector3Stamped, ``base_frame``) is the target minus the
tip [m] (the measured tip in closed loop, else the model's tip of the measured cable
lengths): its norm is the distance to the target.
"""

from typing import Dict, List, NamedTuple, Tuple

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
TIP_TARGET = 'tip_target'
TIP_POSE_TARGET = 'tip_pose_target'
TIP_TARGET_ERROR = 'tip_target_error'
#: The tip as a tracker measures it: the tip controller's default ``tip_measured_topic``
#: and the default ``tracker.topic`` of the twin's simulated tracker.
TIP_MEASURED = 'tip_measured'

#: Fields of the configuration topic, per section, in order.
CONFIGURATION_FIELDS = ('arc_length', 'curvature', 'bending_plane', 'bend_angle')


class Topic(NamedTuple):
    """One topic of the suite: its name, type and the suite's nodes on each end."""

    name: str
    msg_type: str                     # pkg/msg/Type
    publishers: Tuple[str, ...]       # nodes of the suite (or 'user')
    subscribers: Tuple[str, ...]
    #: Subscribers that take the topic only while they need it (kinematics_node: while an
    #: output is listened to; tip_controller: while a target is engaged); none at rest.
    lazy: Tuple[str, ...] = ()


_ACT, _KIN, _WS, _TRIAL = 'actuator_node', 'kinematics_node', 'workspace_node', 'trial_runner'
_TRACKER = 'tracker_sim_node'
_TIP = 'tip_controller'

#: Every topic the suite publishes or is commanded with, in the README's order.
TOPICS: Tuple[Topic, ...] = (
    # The tip controller listens to both command topics: a command that is not its own
    # releases its target (it never fights another command source).
    Topic(MOTOR_COMMANDS, 'std_msgs/msg/Float64MultiArray', ('user', _TRIAL), (_ACT, _TIP)),
    Topic(CABLE_LENGTH_COMMANDS, 'std_msgs/msg/Float64MultiArray', ('user', _TRIAL, _TIP),
          (_ACT, _TIP)),
    Topic(MOTOR_STATES, 'sensor_msgs/msg/JointState', (_ACT,), (_TRIAL, _TRACKER)),
    Topic(CABLE_LENGTHS, 'sensor_msgs/msg/JointState', (_ACT,), (_KIN, _TIP), (_KIN, _TIP)),
    Topic(TIP_POSE, 'geometry_msgs/msg/PoseStamped', (_KIN,), ()),
    Topic(BACKBONE, 'nav_msgs/msg/Path', (_KIN,), ()),
    Topic(CONFIGURATION, 'sensor_msgs/msg/JointState', (_KIN,), ()),
    Topic(MARKERS, 'visualization_msgs/msg/MarkerArray', (_KIN,), ()),
    Topic(WORKSPACE_POINTS, 'sensor_msgs/msg/PointCloud2', (_WS,), ()),
    Topic(WORKSPACE_MARKERS, 'visualization_msgs/msg/MarkerArray', (_WS,), ()),
    Topic(DIAGNOSTICS, 'diagnostic_msgs/msg/DiagnosticArray', (_ACT, _TIP), (_TRIAL, _TIP)),
    Topic(TRIAL_SCHEDULE, 'std_msgs/msg/String', (_TRIAL,), ()),
    Topic(TIP_TARGET, 'geometry_msgs/msg/PointStamped', ('user',), (_TIP,)),
    Topic(TIP_POSE_TARGET, 'geometry_msgs/msg/PoseStamped', ('user',), (_TIP,)),
    Topic(TIP_TARGET_ERROR, 'geometry_msgs/msg/Vector3Stamped', (_TIP,), ()),
    # A real tracker's driver publishes it ('user'); the twin's tracker_sim_node simulates one.
    Topic(TIP_MEASURED, 'geometry_msgs/msg/PoseStamped', ('user', _TRACKER), (_TIP,), (_TIP,)),
)

#: Topic -> type (``pkg/msg/Type``) of :data:`TOPICS`: the default topic set of ``cdsm
#: record``.
SUITE_TOPICS: Dict[str, str] = {t.name: t.msg_type for t in TOPICS}


def configuration_names(n_sections: int) -> List[str]:
    """Entry names of the configuration topic for ``n_sections`` sections."""
    return [f'section_{k + 1}/{field}' for k in range(n_sections)
            for field in CONFIGURATION_FIELDS]
