"""Tip targets for the robot as built: target -> cable lengths -> motor angles, inside the limits.

The robot-dependent inverse kinematics: :func:`cdsm_ros.kinematics.ik.solve_cable_ik` solves
for cable lengths inside a box; here the box is the one the actuator enforces, the
:meth:`~cdsm_ros.actuation.spool.SpoolMapping.length_range` of the spool mapping (the
configured cable length range cut to the images of the motor angle limits), and the answer
carries the motor angles and names the motor whose limit binds. The kinematics know nothing
of the actuation, so this composition lives above both.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, Optional

import numpy as np

from cdsm_ros.actuation.spool import SpoolMapping
from cdsm_ros.kinematics.ik import IkResult, solve_cable_ik
from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.kinematics.rotations import matrix_to_quaternion


@dataclass(frozen=True)
class TipSolution:
    """A solved tip target: the IK result with the motor angles of its cable lengths.

    Attributes
    ----------
    result : IkResult
        The cable-space solve (``cable_lengths`` set). When not reachable, its tip is the
        nearest reachable tip found and ``limit`` names what binds.
    motor_angles : numpy.ndarray, shape (n_motors,)
        Motor angles [rad] of ``result.cable_lengths`` through the spool mapping; inside the
        angle limits (the box is their image).
    limit : str
        Empty when reachable; else ``result.limit`` with the motor of a binding cable.
    """

    result: IkResult
    motor_angles: np.ndarray
    limit: str = ''

    @property
    def reachable(self) -> bool:
        """True when the target is reached within the tolerances."""
        return bool(self.result.reachable)

    @property
    def cable_lengths(self) -> np.ndarray:
        """Cable lengths [m], shape (n_cables,), section-major."""
        assert self.result.cable_lengths is not None
        return self.result.cable_lengths

    @property
    def tip_position(self) -> np.ndarray:
        """Tip position [m] of the solution (the nearest one when unreachable), shape (3,)."""
        return self.result.tip[:3, 3]

    def summary(self, scale: float = 1.0) -> Dict[str, Any]:
        """Return the solution as plain JSON values, lengths multiplied by ``scale``.

        Keys: ``reachable``, ``cable_lengths``, ``motor_angles`` [rad], ``tip``
        {``position``, ``orientation`` (quaternion x, y, z, w)}, ``residual`` {``position``
        (scaled), ``orientation`` [rad] or None for a position target}, ``iterations``,
        ``limit`` ('' when reachable).
        """
        r = self.result
        orientation = r.orientation_residual
        return {
            'reachable': self.reachable,
            'cable_lengths': (self.cable_lengths * scale).tolist(),
            'motor_angles': self.motor_angles.tolist(),
            'tip': {'position': (self.tip_position * scale).tolist(),
                    'orientation': matrix_to_quaternion(r.tip[:3, :3]).tolist()},
            'residual': {'position': float(r.position_residual) * scale,
                         'orientation': None if np.isnan(orientation) else float(orientation)},
            'iterations': int(r.iterations),
            'limit': self.limit,
        }


def _with_motor(result: IkResult, angles: np.ndarray, motor_names) -> str:
    """Append to ``result.limit`` the motor (and its ``angles`` [rad]) of each binding cable."""
    notes = [f'{motor_names[i]} at {angles[i]:.4f} rad' for i in result.bound
             if 0 <= i < len(motor_names)]
    return f'{result.limit} ({", ".join(notes)})' if notes else result.limit


def solve_tip(model: RobotModel, spool: SpoolMapping, position, orientation=None,
              start_lengths=None, motor_names: Optional[list] = None,
              **options: Any) -> TipSolution:
    """Solve a tip target for cable lengths and motor angles inside the actuator's limits.

    Parameters
    ----------
    model : RobotModel
        The robot's geometry (one cable per motor, same order).
    spool : SpoolMapping
        The spool mapping and motor limits; its ``length_range()`` is the cable box.
    position : array-like, shape (3,)
        Target tip position [m], base frame.
    orientation : array-like, shape (3, 3) or (4,), optional
        Target tip rotation (matrix, or quaternion x, y, z, w); None: position only.
    start_lengths : array-like, shape (n_cables,), optional
        Start of the solve [m] (the current cable lengths, for smooth motion).
    motor_names : list of str, optional
        Names for the limit sentence (default ``motor_1 ...``).
    **options
        Passed to :func:`~cdsm_ros.kinematics.ik.solve_cable_ik` (tolerances, iterations,
        restarts, time limit, seed).

    Returns
    -------
    TipSolution

    Raises
    ------
    ValueError
        Motor and cable counts that differ, or a target / start the solver refuses (the
        message names the value).
    """
    n = model.geometry.n_cables
    if spool.n_motors != n:
        raise ValueError(f'{spool.n_motors} motors for {n} cables: the tip solve needs one '
                         'motor per cable')
    lower, upper = spool.length_range()
    result = solve_cable_ik(model.geometry, position, lower, upper, orientation=orientation,
                            start_lengths=start_lengths, **options)
    assert result.cable_lengths is not None
    # The box is the image of the angle limits: the angles are inside them up to rounding.
    raw = spool.lengths_to_angles(result.cable_lengths)
    angles = np.clip(raw, *spool.angle_range())
    names = list(motor_names or [f'motor_{i + 1}' for i in range(n)])
    limit = '' if result.reachable else _with_motor(result, raw, names)
    return TipSolution(result, angles, limit)
