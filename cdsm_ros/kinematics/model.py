"""The whole forward model of one robot: cable lengths -> configuration, tip and backbone.

:class:`RobotModel` bundles the cable geometry with the backbone sampling and is what the
`cdsm` command and the ROS nodes call; it is built from the ``robot.*`` parameters.
"""

from __future__ import annotations

from dataclasses import dataclass
import numbers
from typing import Any, Dict, List, Mapping, NamedTuple

import numpy as np

from cdsm_ros.kinematics.cables import CableGeometry, configuration_from_lengths
from cdsm_ros.kinematics.cables import geometry_from_params
from cdsm_ros.kinematics.pcc import Configuration, FrameWriter
# BACKBONE_SAMPLES_MAX (50): the largest robot.backbone_samples, the spec's maximum (the
# measurement behind it is there).
from cdsm_ros.params.robot import BACKBONE_SAMPLES_MAX, ROBOT

#: Defaults of the ``robot.*`` parameters, from the spec: the paper's robot (equal to
#: config/cdsm.yaml).
ROBOT_DEFAULTS: Dict[str, Any] = ROBOT.defaults()


class ForwardResult(NamedTuple):
    """Everything the forward model gives for a batch of cable-length sets.

    Attributes
    ----------
    config : Configuration
        Arc parameters, each of shape (..., n_sections).
    section_ends : numpy.ndarray, shape (..., n_sections, 4, 4)
        Frame at the end of each section in the base frame; the last is the tip.
    backbone : numpy.ndarray, shape (..., 1 + n_sections * samples, 4, 4) or None
        Sampled backbone poses, base first (None when not asked for).
    """

    config: Configuration
    section_ends: np.ndarray
    backbone: Any

    @property
    def tip(self) -> np.ndarray:
        """Tip transform in the base frame, shape (..., 4, 4)."""
        return self.section_ends[..., -1, :, :]


@dataclass(frozen=True, eq=False)
class RobotModel:
    """Cable geometry, cable names and backbone sampling of one robot.

    Attributes
    ----------
    geometry : CableGeometry
        Where the cables run.
    cable_names : list of str, length n_cables
        Names of the cables (in sensor_msgs/JointState), section-major.
    backbone_samples : int
        Backbone poses per section, in [1, BACKBONE_SAMPLES_MAX] = [1, 50].
    """

    geometry: CableGeometry
    cable_names: List[str]
    backbone_samples: int = 20

    def __post_init__(self) -> None:
        names = list(self.cable_names)
        if len(names) != self.geometry.n_cables:
            raise ValueError(f'robot.cable_names has {len(names)} name(s) {names}; '
                             f'{self.geometry.n_sections} section(s) need '
                             f'{self.geometry.n_cables}')
        if len(set(names)) != len(names) or not all(isinstance(n, str) and n for n in names):
            raise ValueError(f'robot.cable_names must be distinct non-empty strings, got {names}')
        samples = self.backbone_samples
        if isinstance(samples, bool) or not isinstance(samples, numbers.Real) \
                or not float(samples).is_integer() or not 1 <= samples <= BACKBONE_SAMPLES_MAX:
            raise ValueError(f'robot.backbone_samples = {self.backbone_samples!r} is not '
                             f'allowed: it must be an integer in [1, {BACKBONE_SAMPLES_MAX}] '
                             '(poses per section; more cannot keep up with a 100 Hz input)')
        object.__setattr__(self, 'cable_names', names)
        object.__setattr__(self, 'backbone_samples', int(self.backbone_samples))

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> 'RobotModel':
        """Build from flat ``robot.*`` parameters (missing names take ROBOT_DEFAULTS)."""
        p = dict(ROBOT_DEFAULTS)
        p.update({k: v for k, v in params.items() if k.startswith('robot.')})
        count = p['robot.section_count']
        names = p['robot.cable_names']
        if count != ROBOT_DEFAULTS['robot.section_count'] \
                and 'robot.cable_names' not in params:
            names = [f'cable_{i + 1}' for i in range(3 * int(count))]
        geometry = geometry_from_params(count, list(p['robot.cable_offset']),
                                        list(p['robot.cable_angles']))
        # Not int() here: 20.5 must be refused, not truncated.
        return cls(geometry, list(names), p['robot.backbone_samples'])

    def forward(self, lengths, backbone: bool = True) -> ForwardResult:
        """Cable lengths -> configuration, section frames and (optionally) backbone.

        Parameters
        ----------
        lengths : array-like, shape (..., n_cables)
            Cable lengths [m], section-major.
        backbone : bool
            Also sample the backbone (``backbone_samples`` poses per section).

        Returns
        -------
        ForwardResult
            Its transforms are views of entry-first arrays, not C-contiguous for batches
            (see :meth:`~cdsm_ros.kinematics.pcc.FrameWriter.result`).

        Raises
        ------
        ValueError
            For lengths the model refuses (see
            :func:`~cdsm_ros.kinematics.cables.configuration_from_lengths`).
        """
        # The transforms run block by block with the solve and take theta and cos/sin(phi)
        # from it (no trigonometry).
        writer = FrameWriter(self.geometry.n_sections,
                             self.backbone_samples if backbone else None)
        config = configuration_from_lengths(lengths, self.geometry, writer)
        ends, path = writer.result()
        return ForwardResult(config, ends, path)
