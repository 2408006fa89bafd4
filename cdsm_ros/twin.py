"""A twin for testing without hardware: a "true robot" and a simulated tip tracker (no rclpy).

A real cable-driven robot is not its model (friction, cable stretch, offsets), and a tracker
(motion capture, EM tracker, camera) measures where its tip really is, in a frame of its own.
Here the true robot is a second :class:`~cdsm_ros.kinematics.model.RobotModel` and
:class:`~cdsm_ros.actuation.spool.SpoolMapping` built from ``robot.*`` and ``actuation.*``
values of its own (``config/twin.yaml``), fed with the drives' measured motor angles:

    motor angles -> true spool mapping -> true cable lengths -> true model -> tip in the base
    frame -> ``tracker.base_to_tracker`` -> tip in the tracker frame -> noise.

:class:`TrueRobot` is the first part, :class:`TrackerNoise` the noise (seeded), and
:class:`LatencyQueue` the latency: what is published at a time ``t`` is the pose that was
true at ``t - latency``, stamped with that time (a pose whose motor state came late: with that
state's own time). :class:`TrackerSettings` holds and checks the
``tracker.*`` parameters (:data:`cdsm_ros.params.tracker.TRACKER`). tracker_sim_node
(:mod:`cdsm_ros.ros.tracker_sim_node`) is the ROS side.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
import numbers
from typing import Any, Deque, Dict, Generic, Mapping, Optional, Sequence, Tuple, TypeVar

import numpy as np

from cdsm_ros.actuation.errors import ConfigError
from cdsm_ros.actuation.spool import SpoolMapping
from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.kinematics.rotations import matrix_to_quaternion, quaternion_to_matrix
from cdsm_ros.params import ACTUATION, ROBOT, TRACKER
from cdsm_ros.params.tracker import QUATERNION_NORM_TOLERANCE

#: The ``robot.*`` parameters of the true robot (the geometry; names and sampling are not
#: needed to find the tip).
ROBOT_PARAMS = ('section_count', 'cable_offset', 'cable_angles')
#: The ``actuation.*`` parameters of the true robot: which motor is which, and the spools.
SPOOL_PARAMS = ('motor_names', 'spool_radius', 'winding_sign', 'rest_length', 'zero_angle')
#: Half-width [rad] of the angle range the true spools accept. A real spool has no limits of
#: its own (the drives' limits are the actuator's business): the twin follows any angle the
#: drives report, so the range is only there because a SpoolMapping needs one.
SPOOL_ANGLE_SPAN = 1.0e6


def pose_to_matrix(pose: Sequence[float], name: str = 'tracker.base_to_tracker') -> np.ndarray:
    """Turn ``[x, y, z, qx, qy, qz, qw]`` (m, unit quaternion) into a 4x4 transform.

    Parameters
    ----------
    pose : sequence of float, length 7
        Position [m] and quaternion (x, y, z, w) of a frame in its parent.
    name : str
        Parameter name for the error message.

    Returns
    -------
    numpy.ndarray, shape (4, 4)

    Raises
    ------
    ValueError
        Not seven finite numbers, or a quaternion whose norm is more than
        QUATERNION_NORM_TOLERANCE from 1 (it is normalised otherwise).
    """
    try:
        values = np.array([float(v) for v in pose], dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f'{name} = {pose!r} is not allowed: seven numbers x, y, z [m], '
                         'qx, qy, qz, qw are needed') from None
    if values.shape != (7,) or not np.all(np.isfinite(values)):
        raise ValueError(f'{name} = {list(pose)!r} is not allowed: seven finite numbers x, y, '
                         'z [m], qx, qy, qz, qw are needed')
    norm = float(np.linalg.norm(values[3:]))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise ValueError(f'{name}: the quaternion {values[3:].tolist()} has norm {norm:.6g}; '
                         f'a unit quaternion (norm within {QUATERNION_NORM_TOLERANCE:g} of 1) '
                         'is needed')
    out = np.eye(4)
    out[:3, :3] = quaternion_to_matrix(values[3:])
    out[:3, 3] = values[:3]
    return out


def matrix_to_pose(transform: np.ndarray) -> np.ndarray:
    """Turn a 4x4 transform into ``[x, y, z, qx, qy, qz, qw]`` (the inverse of pose_to_matrix)."""
    t = np.asarray(transform, dtype=float)
    return np.concatenate([t[:3, 3], matrix_to_quaternion(t[:3, :3])])


def rotation_from_vector(rotvec: np.ndarray) -> np.ndarray:
    """Rotation matrices of rotation vectors (axis times angle [rad]), shape (..., 3, 3).

    Exact at zero (the identity); ``np.sinc`` keeps small angles accurate.
    """
    w = np.asarray(rotvec, dtype=float)
    angle = np.linalg.norm(w, axis=-1, keepdims=True)
    # sin(angle / 2) / angle, which np.sinc (sin(pi x) / (pi x)) gives without 0 / 0.
    half = 0.5 * np.sinc(angle / (2.0 * np.pi))
    quaternion = np.concatenate([w * half, np.cos(angle / 2.0)], axis=-1)
    return quaternion_to_matrix(quaternion)


def _check(spec_name: str, value: Any) -> Any:
    """Check a scalar ``tracker.*`` value's type and range as rcl does for the node."""
    param = TRACKER[spec_name]
    kind = param.element_type
    # As rcl types a params file's values: 100 is an integer, no double (write 100.0).
    ok = isinstance(value, str) if kind is str else isinstance(value, float) \
        if kind is float else isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if not ok:
        kinds = {float: 'a double (with a decimal point, e.g. 1.0)', int: 'an integer',
                 str: 'a string'}
        raise ValueError(f'{spec_name} = {value!r} has the wrong type: it must be '
                         f'{kinds[kind]}')
    if not param.in_range(value):
        raise ValueError(f'{spec_name} = {value!r} is not allowed: it must be finite and in '
                         f'{param.range_text()}{f" {param.unit}" if param.unit else ""}')
    return kind(value)


@dataclass(frozen=True)
class TrackerSettings:
    """The simulated tracker's ``tracker.*`` parameters, checked.

    Attributes
    ----------
    rate : float
        Measurements per second [Hz].
    latency : float
        From the moment a pose is true to its publication [s].
    position_noise : float
        Standard deviation of each position coordinate's noise [m].
    orientation_noise : float
        Standard deviation of each rotation-vector component of the orientation noise [rad].
    seed : int
        Seed of the noise RNG.
    topic : str
        Topic of the measurements.
    frame_id : str
        The tracker's frame.
    base_to_tracker : numpy.ndarray, shape (4, 4)
        Pose of the robot base in the tracker frame (translation in m).
    """

    rate: float
    latency: float
    position_noise: float
    orientation_noise: float
    seed: int
    topic: str
    frame_id: str
    base_to_tracker: np.ndarray

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> 'TrackerSettings':
        """Build from flat ``tracker.*`` parameters (missing names take the table's defaults).

        Raises
        ------
        ValueError
            A value of the wrong type or out of range, an empty topic or frame id, a bad
            pose (each naming the parameter and what is allowed).
        """
        p = TRACKER.defaults()
        p.update({k: v for k, v in params.items() if k in TRACKER})
        values = {TRACKER.local(n): _check(n, p[n]) for n in TRACKER if n !=
                  'tracker.base_to_tracker'}
        for name in ('topic', 'frame_id'):
            if not values[name].strip():
                raise ValueError(f'tracker.{name} is empty: a name is needed')
        return cls(base_to_tracker=pose_to_matrix(p['tracker.base_to_tracker']), **values)

    @property
    def period(self) -> float:
        """Time between two measurements [s]."""
        return 1.0 / self.rate


def _check_motor_count(names: Sequence[str], model: RobotModel) -> None:
    """Raise ValueError unless there is one motor per cable of ``model``."""
    n_cables = model.geometry.n_cables
    if len(names) != n_cables:
        raise ValueError(f'the true robot has {len(names)} motor(s) {list(names)} '
                         f'(actuation.motor_names) but {n_cables} cable(s) '
                         f'(robot.section_count = {model.geometry.n_sections}): one motor per '
                         'cable is needed')


@dataclass(frozen=True, eq=False)
class TrueRobot:
    """The robot as it really is: its own model and spools, and where the tracker sees it.

    Attributes
    ----------
    model : RobotModel
        The true geometry (``robot.*``).
    spool : SpoolMapping
        The true spools (``actuation.*``), one motor per cable in the cables' order.
    base_to_tracker : numpy.ndarray, shape (4, 4)
        Pose of the robot base in the tracker frame (identity: the tracker is the base).
    """

    model: RobotModel
    spool: SpoolMapping
    base_to_tracker: np.ndarray

    def __post_init__(self) -> None:
        _check_motor_count(self.spool.names, self.model)
        transform = np.array(self.base_to_tracker, dtype=float)
        if transform.shape != (4, 4):
            raise ValueError(f'base_to_tracker must be a 4x4 transform, got shape '
                             f'{transform.shape}')
        transform.setflags(write=False)
        object.__setattr__(self, 'base_to_tracker', transform)

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> 'TrueRobot':
        """Build from flat ``robot.*``, ``actuation.*`` and ``tracker.base_to_tracker`` values.

        Missing names take the tables' defaults (the configured robot of config/cdsm.yaml);
        other names are ignored.

        Raises
        ------
        ValueError
            Values the model or the spool mapping refuses (naming the parameter).
        """
        model = RobotModel.from_params({f'robot.{n}': params[f'robot.{n}']
                                        for n in ROBOT_PARAMS if f'robot.{n}' in params})
        p = {n: params.get(f'actuation.{n}', ACTUATION[f'actuation.{n}'].value)
             for n in SPOOL_PARAMS}
        names = p['motor_names']
        if isinstance(names, str) or not all(isinstance(n, str) and n for n in names):
            raise ValueError(f'actuation.motor_names = {names!r} is not allowed: a list of '
                             'non-empty names is needed')
        _check_motor_count(names, model)
        for name in SPOOL_PARAMS[1:]:
            if np.ndim(p[name]) != 1 or len(p[name]) != len(names):
                raise ValueError(f'the true robot: actuation.{name} = {p[name]!r} is not '
                                 f'allowed: one value per motor ({len(names)}, '
                                 'actuation.motor_names) is needed')
        try:
            zero = np.array(p['zero_angle'], dtype=float)
            spool = SpoolMapping(radius=p['spool_radius'], winding_sign=p['winding_sign'],
                                 rest_length=p['rest_length'], zero_angle=zero,
                                 angle_min=zero - SPOOL_ANGLE_SPAN,
                                 angle_max=zero + SPOOL_ANGLE_SPAN, names=tuple(names))
        except (ConfigError, TypeError, ValueError) as exc:
            raise ValueError(f'the true robot: actuation.{exc}') from None
        pose = params.get('tracker.base_to_tracker', TRACKER['tracker.base_to_tracker'].value)
        return cls(model, spool, pose_to_matrix(pose))

    @property
    def motor_names(self) -> Tuple[str, ...]:
        """Return the names of the motors, in the cables' order."""
        return self.spool.names

    def cable_lengths(self, angles) -> np.ndarray:
        """Return the true cable lengths [m] of motor angles [rad], shape (..., n_motors)."""
        return self.spool.angles_to_lengths(angles)

    def tip_in_base(self, angles) -> np.ndarray:
        """Return the true tip in the base frame, shape (..., 4, 4), of motor angles [rad].

        Raises
        ------
        ValueError
            Angles whose true cable lengths the true model refuses.
        """
        # The call kinematics_node makes (with the backbone): a twin of the configured robot
        # gives tip_pose to the bit (the path without the backbone can differ in the last).
        return self.model.forward(self.cable_lengths(angles)).tip

    def tip_from_motor_angles(self, angles) -> np.ndarray:
        """Return the true tip in the tracker frame, (..., 4, 4), of angles (..., n_motors).

        Motor angles [rad] -> true spool mapping -> true cable lengths -> true model -> tip
        in the base frame -> ``base_to_tracker``. Raises ValueError as :meth:`tip_in_base`.
        """
        return self.base_to_tracker @ self.tip_in_base(angles)


class TrackerNoise:
    """The tracker's measurement noise, from a seeded numpy Generator (PCG64).

    Position: isotropic Gaussian, standard deviation ``position_sigma`` [m] per coordinate.
    Orientation: a random small rotation, its rotation vector Gaussian with standard deviation
    ``orientation_sigma`` [rad] per component, applied in the measurement's frame (on the
    left). A sigma of 0 leaves that part exactly as it was.

    Parameters
    ----------
    position_sigma, orientation_sigma : float
        Standard deviations, >= 0 [m], [rad].
    seed : int
        Seed of the generator: the same seed gives the same noise sequence.
    """

    def __init__(self, position_sigma: float, orientation_sigma: float, seed: int) -> None:
        for name, value in (('position_sigma', position_sigma),
                            ('orientation_sigma', orientation_sigma)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} = {value!r} is not allowed: it must be >= 0')
        self.position_sigma = float(position_sigma)
        self.orientation_sigma = float(orientation_sigma)
        self._rng = np.random.default_rng(seed)

    @classmethod
    def from_settings(cls, settings: TrackerSettings) -> 'TrackerNoise':
        """Return the noise of ``settings`` (``tracker.*``: the two noises and ``seed``)."""
        return cls(settings.position_noise, settings.orientation_noise, settings.seed)

    def apply(self, transform: np.ndarray) -> np.ndarray:
        """Return a noisy copy of one transform, shape (4, 4)."""
        out = np.array(transform, dtype=float)
        if self.orientation_sigma > 0.0:
            rotvec = self._rng.normal(0.0, self.orientation_sigma, 3)
            out[:3, :3] = rotation_from_vector(rotvec) @ out[:3, :3]
        if self.position_sigma > 0.0:
            out[:3, 3] += self._rng.normal(0.0, self.position_sigma, 3)
        return out


T = TypeVar('T')


class LatencyQueue(Generic[T]):
    """Values that became true at given times, handed out ``latency`` later.

    :meth:`push` adds a value true from time ``t`` on (until the next one); :meth:`due` at a
    time ``now`` returns the value that was true at ``now - latency``, with that time. So a
    measurement taken at ``t`` is published at ``t + latency`` and stamped ``t``. Times are
    integer nanoseconds (a ROS clock's).

    Parameters
    ----------
    latency : float
        [s], >= 0.
    max_len : int
        Most values kept (older ones go first): bounds the memory if the times pushed run
        ahead of the times asked for.
    known_within : float, optional
        [s], > 0. With it, while the newest value pushed is older than this at the time
        asked for, values true then may still be on their way (late motor states on a
        loaded machine): rather than hand the newest one out with a time it was not known
        for, :meth:`due` hands each value out once, with its own time, and never behind a
        time already handed out. None: always ``now - latency``.
    still_after : float
        [s], >= ``known_within``. Once nothing newer has come for this long, the newest
        value is taken to hold on (a robot at rest whose states stopped): it is handed out
        at ``now - latency`` again.
    """

    def __init__(self, latency: float, max_len: int = 100_000,
                 known_within: Optional[float] = None, still_after: float = 1.0) -> None:
        if not (math.isfinite(latency) and latency >= 0.0):
            raise ValueError(f'latency = {latency!r} s is not allowed: it must be >= 0')
        if known_within is not None and not (
                math.isfinite(known_within) and 0.0 < known_within <= still_after):
            raise ValueError(f'known_within = {known_within!r} s is not allowed: it must be '
                             f'> 0 and <= still_after ({still_after!r} s)')
        self.latency_ns = int(round(latency * 1e9))
        self._known_ns = None if known_within is None else int(round(known_within * 1e9))
        self._still_ns = int(round(still_after * 1e9))
        self._items: Deque[Tuple[int, T]] = deque(maxlen=max_len)
        self._last_ns = -1              # the latest time handed out

    def __len__(self) -> int:
        return len(self._items)

    def push(self, t_ns: int, value: T) -> None:
        """Add ``value``, true from ``t_ns`` on.

        A time earlier than the last one pushed (the clock went back: a bag replayed again,
        sim time reset) empties the queue first, as a tf buffer does on a jump back.
        """
        if self._items and t_ns < self._items[-1][0]:
            self._items.clear()
            self._last_ns = -1
        self._items.append((int(t_ns), value))

    def due(self, now_ns: int) -> Optional[Tuple[int, T]]:
        """Return ``(now_ns - latency, the value true then)``, or None if none was yet.

        Values superseded by then are dropped. With ``known_within``, a value older than
        that and the newest pushed comes with its own time, once (None after that; see the
        class).
        """
        t = int(now_ns) - self.latency_ns
        items = self._items
        while len(items) >= 2 and items[1][0] <= t:
            items.popleft()
        if not items or items[0][0] > t or t < 0:
            return None
        stamp, value = items[0]
        if self._known_ns is not None and len(items) == 1 \
                and self._known_ns < t - stamp < self._still_ns:
            if stamp <= self._last_ns:      # handed out already (or behind what was)
                return None
            t = stamp
        self._last_ns = t
        return t, value


#: The parameters in which a twin usually differs from the configured model, and how
#: :func:`differences` shows each (relative in %, or in degrees).
_COMPARED = (('robot.cable_offset', '%'), ('robot.cable_angles', 'deg'),
             ('actuation.rest_length', '%'), ('actuation.spool_radius', '%'),
             ('actuation.zero_angle', 'deg'))


def differences(true_params: Mapping[str, Any],
                configured_params: Mapping[str, Any]) -> Dict[str, list]:
    """How far the true robot's parameters are from the configured ones.

    Parameters
    ----------
    true_params, configured_params : mapping
        Flat parameters (missing names: the tables' defaults).

    Returns
    -------
    dict
        ``'robot.cable_offset [%]'`` and the like -> a list per element: relative
        differences in percent for lengths, differences in degrees for angles; only the
        parameters that differ and have the same length in both.
    """
    out: Dict[str, list] = {}
    for name, unit in _COMPARED:
        spec = ROBOT if name in ROBOT else ACTUATION
        true = np.asarray(true_params.get(name, spec[name].value), dtype=float)
        configured = np.asarray(configured_params.get(name, spec[name].value), dtype=float)
        # Equal to rounding (a params file may write pi / 2 with one more digit) is equal.
        if true.shape != configured.shape or np.allclose(true, configured, rtol=1e-12,
                                                         atol=1e-15):
            continue
        if unit == '%':
            delta = 100.0 * (true - configured) / np.where(configured == 0, 1.0, configured)
        else:
            delta = np.degrees(true - configured)
        out[f'{name} [{unit}]'] = [round(float(v), 3) for v in delta]
    return out


def closed_loop_params(settings: TrackerSettings) -> Dict[str, Any]:
    """Return the tip controller's closed-loop parameters that follow a twin's tracker.

    The tip controller then reads the twin's measurements: ``tip_measured_topic`` is the
    tracker's topic, ``measured_frame`` its frame, and ``base_in_measured_frame`` the
    tracker's ``base_to_tracker`` (the pose of the robot base in the tracker frame).
    """
    return {'tip_measured_topic': settings.topic, 'measured_frame': settings.frame_id,
            'base_in_measured_frame': [float(v) for v in
                                       matrix_to_pose(settings.base_to_tracker)]}
