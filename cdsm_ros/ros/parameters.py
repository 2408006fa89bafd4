"""Declarations of the parameters several nodes share: ``robot.*`` and ``actuation.*``.

One place for their descriptors, so that every node that reads a name shows the same
description, unit and range (``ros2 param describe``).
"""

from __future__ import annotations

from typing import Dict, Iterable, Optional

from rclpy.node import Node

from cdsm_ros.actuation.config import PREFIX, RANGES, SPEC
from cdsm_ros.kinematics.cables import CABLE_ANGLE_MAX, CABLE_OFFSET_MAX, CABLE_OFFSET_MIN
from cdsm_ros.kinematics.model import BACKBONE_SAMPLES_MAX, ROBOT_DEFAULTS
from cdsm_ros.ros.node_support import declare

#: Description (with unit), minimum and maximum of each ``robot.*`` parameter: the ranges of
#: the model (:mod:`cdsm_ros.kinematics.cables`, :mod:`~cdsm_ros.kinematics.model`). For the
#: arrays the range goes into ``additional_constraints`` and the model checks the elements.
ROBOT_DESCRIPTIONS = {
    'robot.section_count': ('number of constant-curvature sections', 1, 64),
    'robot.cable_offset': ('distance d of the cables from the backbone, one per section [m]',
                           CABLE_OFFSET_MIN, CABLE_OFFSET_MAX),
    'robot.cable_angles': ('angle of each cable around the backbone from the base x axis, '
                           'three per section, section-major [rad]', -CABLE_ANGLE_MAX,
                           CABLE_ANGLE_MAX),
    'robot.cable_names': ('names of the cables in cable_lengths (JointState), section-major',
                          None, None),
    'robot.backbone_samples': ('poses per section in the backbone path, after its first '
                               'pose, the base: 1 + section_count * backbone_samples poses in '
                               f'all (at most {BACKBONE_SAMPLES_MAX}: the node keeps up with '
                               '100 Hz input)', 1, BACKBONE_SAMPLES_MAX),
}


def declare_robot_parameters(node: Node, read_only: bool = False) -> Dict[str, object]:
    """Declare the ``robot.*`` parameters on ``node``; return their values by full name."""
    values = {}
    for name, default in ROBOT_DEFAULTS.items():
        text, lo, hi = ROBOT_DESCRIPTIONS[name]
        values[name] = declare(node, name, default, text, minimum=lo, maximum=hi,
                               read_only=read_only)
    return values


def declare_actuation_parameters(node: Node, names: Optional[Iterable[str]] = None,
                                 read_only: bool = True) -> Dict[str, object]:
    """Declare ``actuation.<name>`` for ``names`` (default all); return values by full name.

    Descriptions and defaults come from :data:`cdsm_ros.actuation.config.SPEC`, ranges from
    :data:`~cdsm_ros.actuation.config.RANGES`. Read-only by default: the CAN set-up and the
    spool mapping need a restart.
    """
    values = {}
    for name in SPEC if names is None else names:
        default, description = SPEC[name]
        lo, hi = RANGES.get(name, (None, None))
        values[PREFIX + name] = declare(node, PREFIX + name, default, description,
                                        minimum=lo, maximum=hi, read_only=read_only)
    return values
