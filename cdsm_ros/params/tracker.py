"""The ``tracker.*`` parameters: the simulated tip tracker of the twin (tracker_sim_node).

A tracker (motion capture, EM tracker, camera) measures the tip in a frame of its own; the
simulated one measures the tip of a simulated "true robot" (its own ``robot.*`` and
``actuation.*`` values, see :mod:`cdsm_ros.twin`) with noise, at a rate and after a latency.
"""

from __future__ import annotations

from cdsm_ros.params.spec import Param, Spec
from cdsm_ros.topics import TIP_MEASURED

#: Values of ``tracker.base_to_tracker``: a position and a quaternion.
POSE_LENGTH = 'seven: x, y, z, qx, qy, qz, qw'
#: The identity pose: the tracker frame is the robot's base frame.
IDENTITY_POSE = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
#: How far from 1 the norm of the quaternion of ``tracker.base_to_tracker`` may be (it is
#: then normalised): four decimals typed by hand (0.7071) are about 1e-5 off.
QUATERNION_NORM_TOLERANCE = 1e-3

#: The ``tracker.*`` parameters, all read-only (the node reads them once).
TRACKER = Spec('tracker', 'tracker.', [
    Param('tracker.rate', 'float', 100.0, 'rate of the measurements published', 'Hz',
          0.1, 1000.0, read_only=True),
    Param('tracker.latency', 'float', 0.01,
          'delay from the moment a pose is true to its publication (the stamp is the moment '
          'it was true)', 's', 0.0, 10.0, read_only=True),
    Param('tracker.position_noise', 'float', 0.0002,
          'standard deviation of the Gaussian noise on each position coordinate (isotropic)',
          'm', 0.0, 1.0, read_only=True),
    Param('tracker.orientation_noise', 'float', 0.001,
          'standard deviation of each component of the rotation vector of a small random '
          'rotation applied to the orientation', 'rad', 0.0, 1.0, read_only=True),
    Param('tracker.seed', 'int', 0, 'seed of the noise RNG (numpy PCG64)',
          minimum=0, maximum=2 ** 63 - 1, read_only=True),
    Param('tracker.topic', 'str', TIP_MEASURED,
          'topic of the measured tip (geometry_msgs/PoseStamped); a relative name follows '
          'the namespace', read_only=True),
    Param('tracker.frame_id', 'str', 'tracker',
          "frame id of the tracker: header.frame_id of every measurement (not the robot's "
          'base frame)', read_only=True),
    Param('tracker.base_to_tracker', 'float[]', IDENTITY_POSE,
          'pose of the robot base in the tracker frame: position x, y, z [m], then the '
          'unit quaternion qx, qy, qz, qw', read_only=True, length=POSE_LENGTH),
], notes='tracker_sim_node also declares `robot.section_count`, `cable_offset`, '
         '`cable_angles` and `actuation.motor_names`, `spool_radius`, `winding_sign`, '
         "`rest_length`, `zero_angle`, read-only: the true robot's values, from a params "
         'file of its own (`config/twin.yaml`).')
