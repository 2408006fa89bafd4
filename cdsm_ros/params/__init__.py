"""Parameters: one spec per namespace, and the params-file reader (no rclpy).

Modules
-------
spec
    :class:`Param` (one parameter: type, default, unit, description, range, read-only,
    array length rule) and :class:`Spec` (the ordered table of one namespace).
robot, actuation, workspace, tracker, nodes
    The tables: :data:`ROBOT` (``robot.*``), :data:`ACTUATION` (``actuation.*``),
    :data:`WORKSPACE` (``workspace.*``), :data:`TRACKER` (``tracker.*``), and the nodes'
    own: :data:`FRAMES`,
    :data:`ACTUATOR_NODE`, :data:`WORKSPACE_NODE`, :data:`TRIAL_RUNNER`, :data:`TIP_CONTROLLER`,
    :data:`RECORDER`;
    :data:`NODES` says which tables each node declares from.
docs
    The README's parameter tables (``python -m cdsm_ros.params --markdown``, ``--readme``).
file, yaml
    ROS 2 params files read without ROS; YAML read as rcl reads it.

A new parameter is one :class:`Param` line in its table: the nodes that declare the whole
table declare it, ``--help`` shows it, and the library takes its default. Then (each checked
by ``test/test_params_spec.py``): its value in config/cdsm.yaml (and cdsm_hardware.yaml for
``actuation.*``), an ``ActuationConfig`` field for ``actuation.*``, the README tables
(``python -m cdsm_ros.params --readme README.md``); a node that declares part of a table
(``LIMIT_PARAMS``, ``SPOOL_PARAMS``, ...) lists it there if it needs it; and the code that
reads the value.
"""

from cdsm_ros.params.actuation import ACTUATION
from cdsm_ros.params.nodes import ACTUATOR_NODE, FRAMES, NODES, RECORDER, SPECS
from cdsm_ros.params.nodes import TIP_CONTROLLER, TRIAL_RUNNER, WORKSPACE_NODE
from cdsm_ros.params.robot import ROBOT
from cdsm_ros.params.spec import Param, Spec
from cdsm_ros.params.tracker import TRACKER
from cdsm_ros.params.workspace import WORKSPACE

__all__ = ['ACTUATION', 'ACTUATOR_NODE', 'FRAMES', 'NODES', 'Param', 'RECORDER', 'ROBOT',
           'SPECS', 'Spec', 'TIP_CONTROLLER', 'TRACKER', 'TRIAL_RUNNER', 'WORKSPACE',
           'WORKSPACE_NODE']
