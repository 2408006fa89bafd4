"""Tip motion: a tip target -> one cable-length command per control period, within the limits.

The motion planning of the ``tip_controller`` node, without ROS. :func:`plan_tip_motion`
solves the target (:func:`~cdsm_ros.tip_ik.solve_tip`, inside the actuator's cable box) and
refuses an unreachable one (:class:`Unreachable`, with the nearest reachable tip). A
:class:`TipMotion` then yields the next command each period (:meth:`TipMotion.step`):

straight
    The tip moves on the straight segment from where the model puts it (the start lengths)
    to the target, its orientation (a pose target) along the shortest rotation; each
    period's point is solved warm-started from the previous command, so the cables follow
    the nearest branch. Before the first command the segment is checked at samples
    :data:`CHECK_SPACING` apart; if one is outside the workspace the motion is planned
    in cable space instead (and it switches there if a step's solve fails on the way).
cable space
    The cable lengths move on the straight line from the start (or the command where the
    straight path failed) to the target's solution. The box is convex and so are the
    per-section constraints of a real robot (kappa d below its bound): every point of the
    line is a robot the actuator accepts, and the tip stays in the workspace.

Each period the step is the nominal one of the task-space speed limit, shortened until no
cable moves faster than its speed limit (``actuation.velocity_limit`` times the spool radius)
and, in cable space, the tip no faster than the task-space limit. The last step lands on
the solution exactly.

The closed loop (:class:`TipCorrection`) adds a cable-space offset learned from measured tip
positions: each fresh measurement moves it by the damped least-squares (resolved-rate) step
of the measured error, ``gain dt J^+ (reference - measured)`` with J the position rows of
the tip Jacobian in cable lengths: an integral correction, so a constant model mismatch
(other cable offsets, other lengths) is corrected to zero error. :func:`limit_step` keeps
every published command within the cable speed limits and the box whatever the correction
asks.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Dict, Iterable, Optional, Tuple

import numpy as np

from cdsm_ros.actuation.spool import SpoolMapping
from cdsm_ros.kinematics.jacobians import tip_jacobian_cables
from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.kinematics.rotations import quaternion_to_matrix
from cdsm_ros.tip_ik import solve_tip, TipSolution

#: Spacing [m] of the samples at which a straight path is checked before it starts.
CHECK_SPACING = 1e-3
#: Most samples of that check (a long path is checked more coarsely).
CHECK_SAMPLES = 200
#: Shortenings of one step before its cable speeds are clipped instead.
STEP_TRIES = 8
#: Solver options of a path step: local (no restarts) and quick.
STEP_OPTIONS: Dict[str, Any] = {'max_restarts': 0, 'time_limit': 0.02}
#: Damping [m] of the closed loop's least-squares step (regularises a singular Jacobian).
DAMPING = 1e-3

STRAIGHT = 'straight'
CABLE_SPACE = 'cable space'


class Unreachable(ValueError):
    """The target is outside the workspace; nothing was planned.

    Attributes
    ----------
    solution : TipSolution
        The solve; its ``tip_position`` is the nearest reachable tip found and ``limit``
        names what binds.
    """

    def __init__(self, message: str, solution: TipSolution) -> None:
        super().__init__(message)
        self.solution = solution

    @property
    def nearest(self) -> np.ndarray:
        """The nearest reachable tip position found [m], shape (3,)."""
        return self.solution.tip_position


@dataclass(frozen=True)
class MotionLimits:
    """The limits of a tip motion.

    Attributes
    ----------
    rate : float
        Control rate [Hz]: one command per ``1 / rate`` s.
    speed_limit : float
        Largest tip speed [m/s], > 0.
    cable_speed : numpy.ndarray, shape (n_cables,)
        Largest rate of each cable length [m/s], > 0 (inf: none).
    """

    rate: float
    speed_limit: float
    cable_speed: np.ndarray

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise ValueError(f'control rate {self.rate!r} Hz is not allowed: it must be > 0')
        if not (math.isfinite(self.speed_limit) and self.speed_limit > 0):
            raise ValueError(f'speed limit {self.speed_limit!r} m/s is not allowed: it must '
                             'be > 0')
        speed = np.asarray(self.cable_speed, dtype=float).reshape(-1)
        if speed.size == 0 or np.any(np.isnan(speed)) or np.any(speed <= 0):
            raise ValueError(f'cable speed limits {speed.tolist()} m/s are not allowed: each '
                             'must be > 0')
        object.__setattr__(self, 'cable_speed', speed)

    @classmethod
    def of(cls, spool: SpoolMapping, velocity_limit: float, rate: float,
           speed_limit: float) -> 'MotionLimits':
        """Build the limits of an actuator: cable speed = ``velocity_limit`` x spool radius.

        Parameters
        ----------
        spool : SpoolMapping
        velocity_limit : float
            ``actuation.velocity_limit`` [rad/s]; 0 (the drive keeps its own): no cable
            speed limit but the task-space one.
        rate, speed_limit : float
            [Hz], [m/s].
        """
        speed = spool.radius * velocity_limit if velocity_limit > 0 else \
            np.full(spool.n_motors, np.inf)
        return cls(float(rate), float(speed_limit), speed)

    @property
    def period(self) -> float:
        """Control period [s]."""
        return 1.0 / self.rate

    @property
    def max_step(self) -> np.ndarray:
        """Largest change of each cable length in one period [m], shape (n_cables,)."""
        return self.cable_speed * self.period


def _rotation(orientation) -> Optional[np.ndarray]:
    if orientation is None:
        return None
    r = np.asarray(orientation, dtype=float)
    return quaternion_to_matrix(r) if r.shape == (4,) else r


def _log(rot: np.ndarray) -> np.ndarray:
    """Rotation vector [rad] of a rotation matrix (angle below pi: the shortest rotation)."""
    cos = np.clip((np.trace(rot) - 1.0) / 2.0, -1.0, 1.0)
    angle = math.acos(cos)
    axis = np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
    sin = math.sin(angle)
    if sin < 1e-9:
        if cos > 0:
            return 0.5 * axis                         # identity (to first order)
        # Half a turn: the axis from the symmetric part.
        sym = (rot + np.eye(3)) / 2.0
        k = int(np.argmax(np.diag(sym)))
        a = sym[:, k] / math.sqrt(sym[k, k])
        return angle * a
    return angle / (2.0 * sin) * axis


def _exp(w: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector (Rodrigues)."""
    angle = float(np.linalg.norm(w))
    if angle < 1e-12:
        return np.eye(3)
    k = w / angle
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * kx @ kx


class TipMotion:
    """One planned motion of the tip (see the module docstring); made by :func:`plan_tip_motion`.

    Attributes
    ----------
    target : numpy.ndarray, shape (3,)
        Target tip position [m].
    orientation : numpy.ndarray, shape (3, 3) or None
        Target tip rotation (None: a position target).
    goal : TipSolution
        The target's solution from the start lengths.
    mode : str
        :data:`STRAIGHT` or :data:`CABLE_SPACE`; :attr:`fallback` says why cable space.
    command : numpy.ndarray, shape (n_cables,)
        The latest command [m] (the start lengths before the first step).
    progress : float
        Fraction of the path done, 0 to 1.
    """

    def __init__(self, model: RobotModel, spool: SpoolMapping, limits: MotionLimits,
                 start_lengths: np.ndarray, target: np.ndarray, orientation: Optional[np.ndarray],
                 goal: TipSolution, options: Dict[str, Any]) -> None:
        self._model, self._spool, self.limits = model, spool, limits
        self._options = options
        self.start_lengths = start_lengths.copy()
        self.target = target
        self.orientation = orientation
        self.goal = goal
        start_tip = model.forward(start_lengths, backbone=False).tip
        self.start_position = start_tip[:3, 3].copy()
        self._start_rotation = start_tip[:3, :3].copy()
        self._turn = None if orientation is None else \
            _log(orientation @ self._start_rotation.T)
        self.command = start_lengths.copy()
        self.progress = 0.0
        self.mode = STRAIGHT
        self.fallback = ''
        self.steps = 0
        self._line_start = start_lengths.copy()      # cable space: the line's start
        self._line_progress = 0.0                    # and the fraction of it done
        self.path_length = float(np.linalg.norm(target - self.start_position))

    @property
    def done(self) -> bool:
        """True once the last command (the solution) has been given."""
        return self.progress >= 1.0

    def reference(self, s: Optional[float] = None) -> np.ndarray:
        """Return the straight path's tip position at progress ``s`` (default: now) [m], (3,)."""
        s = self.progress if s is None else s
        return self.start_position + s * (self.target - self.start_position)

    def _rotation_at(self, s: float) -> Optional[np.ndarray]:
        if self._turn is None:
            return None
        return _exp(s * self._turn) @ self._start_rotation

    def _solve(self, s: float, start: np.ndarray) -> Optional[np.ndarray]:
        """Cable lengths of the straight path's point at ``s``; None outside the workspace."""
        solution = solve_tip(self._model, self._spool, self.reference(s), self._rotation_at(s),
                             start_lengths=start, **{**self._options, **STEP_OPTIONS})
        return solution.cable_lengths if solution.reachable else None

    def _tip(self, lengths: np.ndarray) -> np.ndarray:
        return self._model.forward(lengths, backbone=False).tip[:3, 3]

    def check_straight(self) -> bool:
        """Check the straight path: solve it at samples :data:`CHECK_SPACING` apart.

        Returns False, and switches to cable space, if a sample is outside the workspace.
        """
        n = int(min(CHECK_SAMPLES, max(2, math.ceil(self.path_length / CHECK_SPACING))))
        q = self.start_lengths
        for s in np.linspace(0.0, 1.0, n + 1)[1:]:
            solved = self._solve(float(s), q)
            if solved is None:
                self._to_cable_space(f'the straight path leaves the workspace at '
                                     f'{_mm(self.reference(float(s)))}')
                return False
            q = solved
        return True

    def _to_cable_space(self, why: str) -> None:
        self.mode, self.fallback = CABLE_SPACE, why
        self._line_start = self.command.copy()
        self._line_progress = 0.0

    def _cable_point(self, s: float) -> np.ndarray:
        return self._line_start + s * (self.goal.cable_lengths - self._line_start)

    def step(self) -> np.ndarray:
        """Return the next command [m], shape (n_cables,) (the last one again once done)."""
        if self.done:
            return self.command
        dt, max_step = self.limits.period, self.limits.max_step
        q = self.command
        if self.mode == STRAIGHT:
            ds = 1.0 if self.path_length == 0 else \
                self.limits.speed_limit * dt / self.path_length
            ds = min(ds, 1.0 - self.progress)
            for _ in range(STEP_TRIES):
                s = 1.0 if ds >= 1.0 - self.progress else self.progress + ds
                solved = self._solve(s, q)
                if solved is None:
                    self._to_cable_space(f'the step to {_mm(self.reference(s))} left the '
                                         'workspace')
                    return self.step()
                ratio = float(np.max(np.abs(solved - q) / max_step))
                if ratio <= 1.0 + 1e-9:
                    break
                ds *= 0.98 / ratio
            else:
                solved = q + np.clip(solved - q, -max_step, max_step)
                s = self.progress + ds
            self.progress, self.command = min(s, 1.0), solved
        else:
            self.command, self.progress = self._cable_step(q, dt, max_step)
        self.steps += 1
        return self.command

    def _cable_step(self, q: np.ndarray, dt: float, max_step: np.ndarray):
        delta = self.goal.cable_lengths - self._line_start
        # Progress on the line: by the cable speeds, then by the tip speed.
        moving = np.abs(delta) > 0
        ds = float(np.min(max_step[moving] / np.abs(delta[moving]))) if np.any(moving) else 1.0
        done = self._line_progress
        ds = min(ds, 1.0 - done)
        tip = self._tip(q)
        for _ in range(STEP_TRIES):
            nxt = self._cable_point(done + ds) if done + ds < 1.0 else self.goal.cable_lengths
            moved = float(np.linalg.norm(self._tip(nxt) - tip))
            ratio = moved / (self.limits.speed_limit * dt)
            if ratio <= 1.0 + 1e-9:
                break
            ds *= 0.98 / ratio
        self._line_progress = min(done + ds, 1.0)
        return nxt, self._line_progress


def _mm(p: Iterable[float]) -> str:
    return '(' + ', '.join(f'{1e3 * v:.2f}' for v in p) + ') mm'


def plan_tip_motion(model: RobotModel, spool: SpoolMapping, limits: MotionLimits,
                    start_lengths, position, orientation=None, **options: Any) -> TipMotion:
    """Plan the motion of the tip from ``start_lengths`` to a target.

    Parameters
    ----------
    model : RobotModel
    spool : SpoolMapping
        Its ``length_range()`` is the box every command stays in.
    limits : MotionLimits
    start_lengths : array-like, shape (n_cables,)
        The measured cable lengths [m] (the first command moves from them).
    position : array-like, shape (3,)
        Target tip position [m], base frame.
    orientation : array-like, shape (3, 3) or (4,), optional
        Target tip rotation (matrix, or quaternion x, y, z, w); None: position only.
    **options
        Solver options of :func:`~cdsm_ros.tip_ik.solve_tip` (tolerances, restarts, ...).

    Returns
    -------
    TipMotion
        Checked: straight when the whole segment is in the workspace, else cable space.

    Raises
    ------
    Unreachable
        The target is outside the workspace (the message names it and the nearest reachable
        tip); nothing was planned.
    ValueError
        A bad target, start or limits (the message names the value).
    """
    n = model.geometry.n_cables
    start = np.asarray(start_lengths, dtype=float).reshape(-1)
    if start.size != n or not np.all(np.isfinite(start)):
        raise ValueError(f'start cable lengths {start.tolist()} m: expected {n} finite values')
    if limits.cable_speed.size != n:
        raise ValueError(f'{limits.cable_speed.size} cable speed limits for {n} cables')
    target = np.asarray(position, dtype=float).reshape(-1)
    if target.size != 3 or not np.all(np.isfinite(target)):
        raise ValueError(f'tip target {target.tolist()} m: expected 3 finite coordinates')
    rotation = _rotation(orientation)
    goal = solve_tip(model, spool, target, rotation, start_lengths=start,
                     motor_names=list(spool.names), **options)
    if not goal.reachable:
        raise Unreachable(f'tip target {_mm(target)} is outside the workspace: the nearest '
                          f'reachable tip is {_mm(goal.tip_position)} '
                          f'({1e3 * goal.result.distance:.2f} mm away; {goal.limit})', goal)
    lower, upper = spool.length_range()
    motion = TipMotion(model, spool, limits, np.clip(start, lower, upper), target, rotation,
                       goal, options)
    motion.check_straight()
    return motion


def limit_step(previous: np.ndarray, wanted: np.ndarray, limits: MotionLimits,
               spool: SpoolMapping) -> np.ndarray:
    """Return ``wanted`` moved at most one period's cable travel from ``previous``, in the box.

    Parameters
    ----------
    previous, wanted : numpy.ndarray, shape (n_cables,)
        The last command and the next one asked for [m].
    limits : MotionLimits
    spool : SpoolMapping

    Returns
    -------
    numpy.ndarray, shape (n_cables,)
    """
    step = limits.max_step
    out = previous + np.clip(wanted - previous, -step, step)
    return np.clip(out, *spool.length_range())


class TipCorrection:
    """The closed loop's integral correction: a cable-space offset learned from measurements.

    Parameters
    ----------
    model : RobotModel
    gain : float
        Correction gain [1/s], >= 0: a constant error decays as ``exp(-gain t)`` while the
        drives follow the commands.
    max_dt : float
        Longest interval [s] one measurement integrates over (a measurement after a gap does
        not make one big step).

    Attributes
    ----------
    offset : numpy.ndarray, shape (n_cables,)
        Added to the model's command [m].
    updates : int
        Measurements integrated.
    """

    def __init__(self, model: RobotModel, gain: float, max_dt: float) -> None:
        if not (math.isfinite(gain) and gain >= 0):
            raise ValueError(f'correction gain {gain!r} 1/s is not allowed: it must be >= 0')
        self._geometry = model.geometry
        self.gain = float(gain)
        self.max_dt = float(max_dt)
        self.offset = np.zeros(model.geometry.n_cables)
        self.updates = 0

    def update(self, lengths: np.ndarray, reference, measured, dt: float,
               box: Optional[Tuple[np.ndarray, np.ndarray]] = None) -> np.ndarray:
        """Integrate one measurement; return the offset's change [m], shape (n_cables,).

        Parameters
        ----------
        lengths : numpy.ndarray, shape (n_cables,)
            Cable lengths [m] where the Jacobian is taken (the model's command).
        reference, measured : array-like, shape (3,)
            Where the tip should be and where it was measured [m], base frame.
        dt : float
            Time since the previous measurement [s] (capped at ``max_dt``).
        box : (numpy.ndarray, numpy.ndarray), optional
            Cable length range [m]: the offset stops growing where ``lengths + offset``
            reaches it (no windup while a limit holds the true tip away from the target).
        """
        error = np.asarray(reference, dtype=float) - np.asarray(measured, dtype=float)
        _, jac = tip_jacobian_cables(lengths, self._geometry)
        j = jac[:3]
        # Damped least squares: the minimum-norm cable change that moves the tip by error.
        step = j.T @ np.linalg.solve(j @ j.T + DAMPING ** 2 * np.eye(3), error)
        change = self.gain * min(max(dt, 0.0), self.max_dt) * step
        offset = self.offset + change
        if box is not None:
            lengths = np.asarray(lengths, dtype=float)
            offset = np.clip(lengths + offset, *box) - lengths
            change = offset - self.offset
        self.offset = offset
        self.updates += 1
        return change
