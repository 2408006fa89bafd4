"""What a trial may ask of the robot: motor angle limits, spool range and the model.

:class:`TrialLimits` is built from the same flat parameters as the nodes (``actuation.*`` and
``robot.*``, defaults where missing), so a trial is checked against the robot it will run on.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Optional

import numpy as np

from cdsm_ros.actuation.config import ActuationConfig
from cdsm_ros.actuation.spool import SpoolMapping
from cdsm_ros.kinematics.cables import configuration_with_validity, lengths_from_configuration
from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.kinematics.pcc import Configuration


@dataclass(frozen=True, eq=False)
class TrialLimits:
    """Spool mapping, angle limits, velocity limit and kinematic model of one robot.

    Attributes
    ----------
    spool : SpoolMapping
        Motor angle <-> cable length mapping with the angle limits [rad].
    model : RobotModel
        Forward model (cable lengths -> configuration); refuses impossible lengths.
    velocity_limit : float
        Highest motor speed a ramp may ask for [rad/s]; 0 means no limit.
    """

    spool: SpoolMapping
    model: RobotModel
    velocity_limit: float = 0.0

    def __post_init__(self) -> None:
        if self.spool.n_motors != self.model.geometry.n_cables:
            raise ValueError(f'{self.spool.n_motors} motors but {self.model.geometry.n_cables} '
                             'cables: a trial needs one motor per cable')

    @classmethod
    def from_params(cls, params: Optional[Mapping[str, Any]] = None) -> 'TrialLimits':
        """Build from flat dotted parameters (``actuation.*``, ``robot.*``; others ignored)."""
        params = dict(params or {})
        act = {k: v for k, v in params.items() if k.startswith('actuation.')}
        config = ActuationConfig.from_params(act)
        return cls(config.spool, RobotModel.from_params(params), float(config.velocity_limit))

    @property
    def n_motors(self) -> int:
        """Number of motors (= cables)."""
        return self.spool.n_motors

    @property
    def length_min(self) -> np.ndarray:
        """Shortest cable length the spool range allows, per cable [m], shape (n_motors,)."""
        return self.spool.length_range()[0]

    @property
    def length_max(self) -> np.ndarray:
        """Longest cable length the spool range allows, per cable [m], shape (n_motors,)."""
        return self.spool.length_range()[1]

    def rest_arc_lengths(self) -> np.ndarray:
        """Arc length of each section with every cable at its rest length [m], (n_sections,)."""
        config, valid = configuration_with_validity(self.spool.rest_length, self.model.geometry)
        if not valid:
            raise ValueError(f'the rest lengths {self.spool.rest_length.tolist()} m are '
                             'geometrically impossible for this robot')
        return np.asarray(config.arc_length, float)

    def bend_lengths(self, bend_angle, bending_plane, arc_length) -> np.ndarray:
        """Cable lengths of a bend target (the actuator-space inverse of the model).

        Parameters
        ----------
        bend_angle, bending_plane, arc_length : array-like, shape (..., n_sections)
            theta [rad] >= 0, phi [rad], l [m] > 0 of each section.

        Returns
        -------
        numpy.ndarray, shape (..., n_motors)
            Cable lengths [m].
        """
        theta = np.asarray(bend_angle, float)
        arc = np.asarray(arc_length, float)
        if np.any(theta < 0):
            raise ValueError(f'bend_angle must be >= 0 rad, got {theta.tolist()}')
        with np.errstate(divide='ignore', invalid='ignore'):
            kappa = np.where(arc > 0, theta / np.where(arc > 0, arc, 1.0), np.inf)
        config = Configuration(kappa, np.asarray(bending_plane, float) + 0 * kappa, arc)
        return lengths_from_configuration(config, self.model.geometry)

    def length_problem(self, lengths) -> Optional[str]:
        """Say why cable lengths cannot be commanded, or return None when they can.

        The spool range is the actuator's own check
        (:meth:`~cdsm_ros.actuation.spool.SpoolMapping.angles_for_lengths`), so a trial that passes
        here is never refused by the actuator for its range; then the model must accept it.

        Parameters
        ----------
        lengths : array-like, shape (n_motors,)
            Cable lengths [m].
        """
        try:
            self.spool.angles_for_lengths(lengths)
        except ValueError as exc:          # LimitError
            return f'{exc} (actuation.angle_min/max)'
        return self._model_problem(np.asarray(lengths, float))

    def angle_problem(self, angles) -> Optional[str]:
        """Say why motor angles cannot be commanded, or return None when they can.

        The actuator's check (:meth:`~cdsm_ros.actuation.spool.SpoolMapping.check_angles`),
        then the model on the cable lengths the angles give.

        Parameters
        ----------
        angles : array-like, shape (n_motors,)
            Motor angles [rad].
        """
        try:
            theta = self.spool.check_angles(angles)
        except ValueError as exc:          # LimitError
            return f'{exc} (actuation.angle_min/max)'
        return self._model_problem(self.spool.angles_to_lengths(theta))

    def _model_problem(self, lengths: np.ndarray) -> Optional[str]:
        try:
            self.model.forward(lengths, backbone=False)
        except ValueError as exc:
            return f'the model refuses it: {exc}'
        return None

    def max_bend_angle(self, bending_plane: float, arc_length, section: int = 0) -> float:
        """Largest bend angle of one section the limits and the model allow [rad].

        Bisection on ``theta`` in ``bending_plane`` (other sections straight), 1e-9 rad.

        Parameters
        ----------
        bending_plane : float
            phi [rad].
        arc_length : array-like, shape (n_sections,)
            l [m] of every section.
        section : int
            0-based index of the bending section.
        """
        arc = np.asarray(arc_length, float)
        n = arc.size
        plane = np.zeros(n)
        plane[section] = bending_plane

        def ok(theta: float) -> bool:
            bend = np.zeros(n)
            bend[section] = theta
            try:
                q = self.bend_lengths(bend, plane, arc)
            except ValueError:
                return False
            return self.length_problem(q) is None

        if not ok(0.0):
            raise ValueError('the straight robot is outside the limits')
        lo, hi = 0.0, np.pi
        if ok(hi):
            return hi
        while hi - lo > 1e-9:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if ok(mid) else (lo, mid)
        return lo
