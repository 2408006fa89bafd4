"""The nodes' own parameters (no namespace prefix), and which tables each node declares.

``frames`` is shared by the two nodes that publish frames; ``workspace_node``,
``trial_runner`` and ``recorder`` are the parameters of one node each (``tracker.*``, the
simulated tracker's, is in :mod:`cdsm_ros.params.tracker`) (``actuator_name`` is
in two of them: the same name with two meanings).
"""

from __future__ import annotations

from typing import Dict, Tuple

from cdsm_ros.params.actuation import ACTUATION
from cdsm_ros.params.robot import ROBOT
from cdsm_ros.params.spec import Param, Spec
from cdsm_ros.params.tracker import TRACKER
from cdsm_ros.params.workspace import WORKSPACE
from cdsm_ros.topics import SUITE_TOPICS

#: Frame ids: kinematics_node declares them all, workspace_node base_frame and frame_prefix.
FRAMES = Spec('frames', '', [
    Param('base_frame', 'str', 'cdsm_base',
          'frame id of the manipulator base (every output), before frame_prefix'),
    Param('tip_frame', 'str', 'cdsm_tip',
          'frame id of the tip (TF child of the last section), before frame_prefix'),
    Param('frame_prefix', 'str', '',
          'prefix of every frame id published (kinematics_node: base_frame, tip_frame, '
          "section_<k>; workspace_node: points, markers), e.g. 'arm1/' for one of two arms "
          "('arm1/cdsm_base'); empty: none"),
    Param('publish_tf', 'bool', True,
          'kinematics_node: broadcast base_frame -> section_<k> on /tf (stamp of the input) '
          'and section_N -> tip_frame on /tf_static (needs tf2_msgs)'),
], notes='kinematics_node applies a change of the frame ids at run time, staged with '
         '`robot.*`.')

#: actuator_node's own parameter.
ACTUATOR_NODE = Spec('actuator_node', '', [
    Param('autostart', 'bool', True,
          'configure and activate the node as it starts (false: it stays unconfigured until '
          '`ros2 lifecycle set <node> configure`)', read_only=True),
])

#: workspace_node's own parameter.
WORKSPACE_NODE = Spec('workspace_node', '', [
    Param('actuator_name', 'str', 'actuator_node',
          'node whose actuation.* spool parameters this node follows (/parameter_events); '
          "relative names are in this node's namespace", read_only=True),
])

#: The trial runner's own parameters (``cdsm trial`` sets them from its options).
TRIAL_RUNNER = Spec('trial_runner', '', [
    Param('trial_file', 'str', '', 'trial YAML to play (config/trials/)', read_only=True),
    Param('publish_rate', 'float', 50.0, 'setpoint publish rate', 'Hz', 0.1, 1000.0,
          read_only=True),
    Param('start_timeout', 'float', 10.0,
          'longest wait for the actuator to subscribe to the commands', 's', 0.0, 3600.0,
          read_only=True),
    Param('state_timeout', 'float', 3.0,
          'longest wait, once the actuator has subscribed, for its /diagnostics and for '
          'motor_states to start the first ramp from', 's', 0.0, 3600.0, read_only=True),
    Param('state_max_age', 'float', 0.5,
          'oldest motor_states value the first ramp may start from', 's', 0.001, 3600.0,
          read_only=True),
    Param('actuator_name', 'str', 'actuator_node',
          'node name of the actuator, whose lifecycle state (~/get_state, '
          '~/transition_event) and /diagnostics say whether it accepts commands',
          read_only=True),
    Param('min_subscribers', 'int', 1,
          'subscribers each command topic needs before the trial starts',
          minimum=0, maximum=100),
], notes='Besides these, trial_runner declares the `actuation.*` parameters of the limits '
         'and `robot.*` (read-only).')

#: The recorder's parameters (``cdsm record`` and ``cdsm trial --record`` set the first
#: three from their options).
RECORDER = Spec('recorder', '', [
    Param('output', 'str', 'cdsm_bag', 'bag directory to create', read_only=True),
    Param('storage', 'str', 'mcap', 'bag storage: mcap | sqlite3', read_only=True),
    Param('topics', 'str[]', tuple(SUITE_TOPICS),
          'topics to record (relative names follow the namespace)', read_only=True),
    Param('discovery_period', 'float', 0.2, 'period of the search for new publishers', 's',
          0.01, 60.0),
    Param('fast_discovery_period', 'float', 0.01,
          'period of the search for new publishers at start', 's', 0.001, 60.0),
    Param('fast_discovery_time', 'float', 3.0,
          'how long the search runs at fast_discovery_period after start', 's', 0.0, 3600.0),
    Param('flush_period', 'float', 1.0,
          'period of the flush to disk (the most a crash loses)', 's', 0.01, 3600.0),
])

#: The tip controller's own parameters (tip targets -> cable_length_commands).
TIP_CONTROLLER = Spec('tip_controller', '', [
    Param('speed_limit', 'float', 0.05, 'largest tip speed of a motion (task space)', 'm/s',
          1e-6, 10.0),
    Param('control_rate', 'float', 50.0, 'rate of cable_length_commands while it moves',
          'Hz', 0.1, 1000.0, read_only=True),
    Param('tolerance', 'float', 5e-5,
          'largest distance of the tip from the target that counts as reached', 'm', 1e-9,
          1.0),
    Param('reached_window', 'float', 0.5,
          'closed loop: the error that counts for reached is the mean of the measured '
          "errors of this last window (a tracker's noise averages out); 0: the latest alone",
          's', 0.0, 60.0),
    Param('tip_measured_topic', 'str', 'tip_measured',
          'measured tip poses (geometry_msgs/PoseStamped in base_frame) for the closed loop; '
          'empty: none (the model alone)', read_only=True),
    Param('measured_frame', 'str', '',
          "closed loop: frame id of tip_measured (a tracker's); empty: base_frame (with "
          'frame_prefix)', read_only=True),
    Param('base_in_measured_frame', 'float[]', (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0),
          'closed loop: pose of the robot base in measured_frame, position x, y, z [m], then '
          'the unit quaternion qx, qy, qz, qw (the tracker registration)', read_only=True,
          length='seven: x, y, z, qx, qy, qz, qw'),
    Param('correction_gain', 'float', 5.0,
          'closed loop: integral gain on the measured tip error (resolved rate); 0: no '
          'correction', '1/s', 0.0, 1000.0),
    Param('measurement_timeout', 'float', 0.2,
          'closed loop: tip_measured older than this is stale and the model alone commands',
          's', 0.001, 3600.0),
    Param('lengths_timeout', 'float', 0.5,
          'oldest measured cable_lengths a motion starts or goes on from', 's', 0.001,
          3600.0),
    Param('diagnostics_period', 'float', 1.0, 'period of its /diagnostics status', 's',
          0.01, 3600.0, read_only=True),
    Param('actuator_name', 'str', 'actuator_node',
          'node name of the actuator, whose /diagnostics (lifecycle, enabled) say whether it '
          'accepts commands', read_only=True),
], notes='Besides these, tip_controller declares `robot.*` and the `actuation.*` parameters '
         'of the limits (read-only, but the spool mapping follows the actuator, its '
         "`~/zero` included, as workspace_node's does), and `base_frame`, `frame_prefix`.")

#: Every table, in the README's order.
SPECS: Tuple[Spec, ...] = (ROBOT, FRAMES, ACTUATION, ACTUATOR_NODE, WORKSPACE, WORKSPACE_NODE,
                           TRIAL_RUNNER, TIP_CONTROLLER, RECORDER, TRACKER)

#: The tables each node executable declares parameters from (a test starts every node and
#: compares what it declares with these).
NODES: Dict[str, Tuple[Spec, ...]] = {
    'actuator_node': (ACTUATION, ROBOT, ACTUATOR_NODE),
    'motor_sim_node': (ACTUATION,),
    'kinematics_node': (ROBOT, FRAMES),
    'workspace_node': (ROBOT, WORKSPACE, ACTUATION, FRAMES, WORKSPACE_NODE),
    'trial_runner': (TRIAL_RUNNER, ACTUATION, ROBOT),
    'recorder': (RECORDER,),
    'tracker_sim_node': (TRACKER, ROBOT, ACTUATION),
    'tip_controller': (TIP_CONTROLLER, ACTUATION, ROBOT, FRAMES),
}


def declared_by(spec: Spec) -> Tuple[str, ...]:
    """Return the nodes that declare parameters of ``spec``, in :data:`NODES` order."""
    return tuple(node for node, specs in NODES.items() if spec in specs)


def node_param(node: str, name: str) -> Param:
    """Return the entry ``name`` as ``node`` declares it (KeyError if it has none)."""
    for spec in NODES[node]:
        if name in spec:
            return spec[name]
    raise KeyError(f'{node} declares no parameter {name!r} in its tables')
