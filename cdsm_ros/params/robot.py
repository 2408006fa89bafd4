"""The ``robot.*`` parameters: the geometry and sampling of the forward model.

Their ranges are the model's (:mod:`cdsm_ros.kinematics.cables`,
:class:`~cdsm_ros.kinematics.model.RobotModel`): for the arrays the nodes put the range in
the descriptor's ``additional_constraints`` and the model checks the elements.
"""

from __future__ import annotations

from cdsm_ros.kinematics.cables import CABLE_ANGLE_MAX, CABLE_OFFSET_MAX, CABLE_OFFSET_MIN
from cdsm_ros.kinematics.cables import PAPER_CABLE_ANGLES
from cdsm_ros.params.spec import Param, PER_SECTION, Spec, THREE_PER_SECTION

#: Largest ``robot.backbone_samples`` (poses per section). The kinematics node's cost per
#: input is about linear in the backbone poses (building the Path message dominates):
#: measured on this project's 2-core machine for 3 sections, 2.8 ms per message at 50 samples
#: (5.5 ms with RViz markers subscribed), 5.4 ms at 100 (10 ms with markers) and 9.5 ms at
#: 200, against the 10 ms period of a 100 Hz input. 50 keeps the node under 30 % of a core
#: at 100 Hz (under 60 % with markers) and still draws a smooth arc (a bend of 1.5 rad is
#: 0.03 rad per pose).
BACKBONE_SAMPLES_MAX = 50

#: The ``robot.*`` parameters; the defaults are the paper's robot (equal to config/cdsm.yaml).
ROBOT = Spec('robot', 'robot.', [
    Param('robot.section_count', 'int', 1, 'number of constant-curvature sections',
          minimum=1, maximum=64),
    Param('robot.cable_offset', 'float[]', (0.020,),
          'distance d of the cables from the backbone, one per section', 'm',
          CABLE_OFFSET_MIN, CABLE_OFFSET_MAX, length=PER_SECTION),
    Param('robot.cable_angles', 'float[]', tuple(float(a) for a in PAPER_CABLE_ANGLES),
          'angle of each cable around the backbone from the base x axis, three per section, '
          'section-major', 'rad', -CABLE_ANGLE_MAX, CABLE_ANGLE_MAX, length=THREE_PER_SECTION),
    Param('robot.cable_names', 'str[]', ('cable_1', 'cable_2', 'cable_3'),
          'names of the cables in cable_lengths (sensor_msgs/JointState), section-major; '
          'to the actuator node one per motor, in motor order', length=THREE_PER_SECTION),
    Param('robot.backbone_samples', 'int', 20,
          'poses per section in the backbone path, after its first pose, the base: '
          '1 + section_count * backbone_samples poses in all (at most '
          f'{BACKBONE_SAMPLES_MAX}: the node keeps up with 100 Hz input)',
          minimum=1, maximum=BACKBONE_SAMPLES_MAX),
], notes='kinematics_node applies a change at run time (staged: see below); trial_runner '
         'declares them read-only, actuator_node only `robot.cable_names`, read-only.')
