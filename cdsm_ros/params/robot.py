"""The ``robot.*`` parameters: the geometry and sampling of the forward model.

Their ranges are the model's: :mod:`cdsm_ros.kinematics.cables` and
:class:`~cdsm_ros.kinematics.model.RobotModel` check them with the constants defined here
(this package imports no other library, so the model reads the one table). For the arrays
the nodes put the range in the descriptor's ``additional_constraints`` and the model checks
the elements.
"""

from __future__ import annotations

import math

from cdsm_ros.params.spec import Param, PER_SECTION, Spec, THREE_PER_SECTION

#: The paper's cable angles [rad]: 90, 210 and 330 degrees from the base x axis.
PAPER_CABLE_ANGLES = (math.pi / 2, 7 * math.pi / 6, 11 * math.pi / 6)
#: Range of the cable offset d [m]. Below 0.1 mm the cable would run inside the backbone,
#: and the bend is about (length difference) / d: at d = 0.1 mm a 1 um length error is
#: already 0.01 rad, at d = 1e-300 m any difference is 1e298 rad (the tip curls onto the
#: origin). No continuum manipulator has its cables 1 m from the backbone (the paper's d is
#: 20 mm, large robots a few cm); at d = 1e308 m the solve overflows into a wrong arc length.
CABLE_OFFSET_MIN, CABLE_OFFSET_MAX = 1e-4, 1.0
#: Cable angles beta [rad] are in [-4 pi, 4 pi]: an angle in [0, 2 pi) or (-pi, pi] plus up
#: to one turn of twist added by hand. Far outside it an angle is meaningless (cos(1e300) is
#: rounding noise, the geometry a wrong one) and is a unit or typing mistake (degrees from
#: 12.6 deg up are refused as rad).
CABLE_ANGLE_MAX = 4 * math.pi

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
         'and tip_controller declare them read-only, actuator_node only '
         '`robot.cable_names`, read-only; tracker_sim_node the geometry of the true robot '
         'of a twin, read-only.')
