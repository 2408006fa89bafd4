"""The calibrated model: its parameter vector, bounds, tip prediction and analytic Jacobian.

The tip the tracker sees for measured motor angles theta (one sample, m motors):

    L = rest - s r (theta - zero)                 spool mapping, per motor
    u = A(d, beta)^-1 L                           (a, b, l) per section (jacobians.py)
    p_tracker = R p_tip(u) + t,  R = exp([w]_x) R0   base_to_tracker

Every parameter's column of d p_tracker / d x is analytic: d p_tip / d u is
:func:`~cdsm_ros.kinematics.jacobians.tip_jacobian`; ``du/dL = A^-1``; for a geometry
parameter g (an offset d_k or a cable angle beta_c) ``du/dg = -A^-1 (dA/dg) u`` with dA/dg
from the rows ``(-d cos beta, -d sin beta, 1)`` of
:func:`~cdsm_ros.kinematics.jacobians.cable_matrix`; the rotation correction w has
``d (exp(w) x) / dw = -[exp(w) x]_x J_l(w)`` (J_l the left Jacobian of SO(3)). The optional
orientation residual, ``log(R_model R_measured^T)``, takes the derivative of the log map as
the identity (exact to first order in the residual, which is a few mrad at the solution).
"""

from __future__ import annotations

from dataclasses import dataclass
import re
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from cdsm_ros.kinematics.cables import CableGeometry
from cdsm_ros.kinematics.jacobians import bend_functions, cable_matrix, tip_jacobian
from cdsm_ros.kinematics.rotations import matrix_to_quaternion, quaternion_to_matrix
from cdsm_ros.params import ACTUATION, ROBOT, TRACKER
from cdsm_ros.params.robot import CABLE_OFFSET_MAX, CABLE_OFFSET_MIN

#: The groups ``--fit`` names, in the order of the parameter vector.
GROUPS = ('cable_offset', 'cable_rotation', 'cable_angles', 'rest_length', 'spool_radius',
          'zero_angle', 'base_to_tracker')
#: The default ``--fit``: what a trial of motor angles and tip positions identifies.
DEFAULT_FIT = ('cable_offset', 'rest_length', 'spool_radius', 'base_to_tracker')
#: Relative window of the bounds of the lengths (offset, rest lengths, radii): [0.5, 1.5] x.
LENGTH_WINDOW = 0.5
#: Half-width [rad] of the bounds of the angles (zero angles, cable angles and rotation).
ANGLE_WINDOW = 0.5
_TRACKER_AXES = ('x', 'y', 'z', 'rx', 'ry', 'rz')


@dataclass(frozen=True)
class Parameter:
    """One fitted scalar.

    Attributes
    ----------
    name : str
        ``robot.cable_offset[0]``, ``actuation.rest_length[1]``, ``tracker.base_to_tracker.rx``.
    group : str
        One of :data:`GROUPS`.
    index : int
        Element of its group (section, cable, motor or tracker axis).
    unit : str
        ``m`` or ``rad``.
    initial : float
        Start value: the configured one; 0 for a cable rotation and the tracker's
        rotation correction (``rx, ry, rz``: ``R = exp([w]_x) R0``, R0 the start).
    lower, upper : float
        Bounds.
    """

    name: str
    group: str
    index: int
    unit: str
    initial: float
    lower: float
    upper: float


def _vector(params: Mapping[str, Any], name: str) -> np.ndarray:
    spec = ROBOT if name in ROBOT else ACTUATION
    return np.array(params.get(name, spec[name].value), dtype=float).reshape(-1)


@dataclass(frozen=True, eq=False)
class Configured:
    """The configured robot and tracker transform the fit starts from.

    Built by :meth:`from_params` from flat ``robot.*``, ``actuation.*`` and
    ``tracker.base_to_tracker`` values (missing: the tables' defaults).
    """

    offset: np.ndarray            # (n_sections,) [m]
    angles: np.ndarray            # (n_sections, 3) [rad]
    motor_names: Tuple[str, ...]
    radius: np.ndarray            # (m,) [m]
    sign: np.ndarray              # (m,)
    rest: np.ndarray              # (m,) [m]
    zero: np.ndarray              # (m,) [rad]
    base_to_tracker: np.ndarray   # (4, 4)

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> 'Configured':
        """Read and check the values (ValueError naming the parameter)."""
        from cdsm_ros.twin import pose_to_matrix
        geometry = CableGeometry(_vector(params, 'robot.cable_offset'),
                                 _vector(params, 'robot.cable_angles'))
        names = tuple(params.get('actuation.motor_names',
                                 ACTUATION['actuation.motor_names'].value))
        m = geometry.n_cables
        if len(names) != m:
            raise ValueError(f'actuation.motor_names = {list(names)} has {len(names)} motor(s) '
                             f'but the robot has {m} cables: one motor per cable is needed')
        values = {}
        for key in ('spool_radius', 'winding_sign', 'rest_length', 'zero_angle'):
            v = _vector(params, f'actuation.{key}')
            if v.shape != (m,) or not np.all(np.isfinite(v)):
                raise ValueError(f'actuation.{key} = {v.tolist()} is not allowed: {m} finite '
                                 'values (one per motor) are needed')
            values[key] = v
        if np.any(values['spool_radius'] <= 0) or np.any(values['rest_length'] <= 0):
            raise ValueError('actuation.spool_radius and actuation.rest_length must be > 0 m')
        pose = params.get('tracker.base_to_tracker', TRACKER['tracker.base_to_tracker'].value)
        return cls(geometry.cable_offset, geometry.cable_angles, names,
                   values['spool_radius'], values['winding_sign'], values['rest_length'],
                   values['zero_angle'], pose_to_matrix(pose))

    @property
    def n_sections(self) -> int:
        """Number of sections."""
        return int(self.offset.size)

    @property
    def n_motors(self) -> int:
        """Number of motors (= cables)."""
        return int(self.radius.size)

    def group_size(self, group: str) -> int:
        """Return the number of scalars of ``group``."""
        return {'cable_offset': self.n_sections, 'cable_rotation': self.n_sections,
                'cable_angles': 3 * self.n_sections, 'base_to_tracker': 6}.get(
                    group, self.n_motors)


def parse_fit(text: str, configured: Configured) -> List[Tuple[str, int]]:
    """Turn ``--fit`` (comma-separated groups, optionally indexed) into (group, index) pairs.

    ``cable_offset,rest_length,spool_radius[0],base_to_tracker``: a group name (its
    ``robot.``/``actuation.``/``tracker.`` prefix optional) fits all its elements, ``NAME[i]``
    element i only (0-based: motor, section, cable or x, y, z, rx, ry, rz).

    Raises
    ------
    ValueError
        An unknown name or index (naming it and what is allowed), or nothing chosen.
    """
    chosen: List[Tuple[str, int]] = []
    for item in (t.strip() for t in text.split(',')):
        if not item:
            continue
        match = re.fullmatch(r'(?:robot\.|actuation\.|tracker\.)?(\w+)(?:\[(\d+)\])?', item)
        group = match.group(1) if match else ''
        if group not in GROUPS:
            raise ValueError(f'--fit {item!r} is not allowed: the names are '
                             f'{", ".join(GROUPS)} (each optionally NAME[i], 0-based)')
        size = configured.group_size(group)
        if match and match.group(2) is not None:
            index = int(match.group(2))
            if index >= size:
                raise ValueError(f'--fit {item!r}: {group} has {size} element(s), indices '
                                 f'0..{size - 1}')
            pairs = [(group, index)]
        else:
            pairs = [(group, i) for i in range(size)]
        chosen.extend(p for p in pairs if p not in chosen)
    if not chosen:
        raise ValueError(f'--fit {text!r} chooses no parameter: name at least one of '
                         f'{", ".join(GROUPS)}')
    return sorted(chosen, key=lambda p: (GROUPS.index(p[0]), p[1]))


def parameters(chosen: Sequence[Tuple[str, int]], configured: Configured) -> List[Parameter]:
    """Return the fitted parameters with their start values and bounds."""
    c = configured
    out = []
    for group, i in chosen:
        if group == 'cable_offset':
            d = float(c.offset[i])
            out.append(Parameter(f'robot.cable_offset[{i}]', group, i, 'm', d,
                                 max(CABLE_OFFSET_MIN, (1 - LENGTH_WINDOW) * d),
                                 min(CABLE_OFFSET_MAX, (1 + LENGTH_WINDOW) * d)))
        elif group == 'cable_rotation':
            out.append(Parameter(f'robot.cable_rotation[{i}]', group, i, 'rad', 0.0,
                                 -ANGLE_WINDOW, ANGLE_WINDOW))
        elif group == 'cable_angles':
            beta = float(c.angles.reshape(-1)[i])
            out.append(Parameter(f'robot.cable_angles[{i}]', group, i, 'rad', beta,
                                 beta - ANGLE_WINDOW, beta + ANGLE_WINDOW))
        elif group in ('rest_length', 'spool_radius'):
            v = float((c.rest if group == 'rest_length' else c.radius)[i])
            out.append(Parameter(f'actuation.{group}[{i}]', group, i, 'm', v,
                                 (1 - LENGTH_WINDOW) * v, (1 + LENGTH_WINDOW) * v))
        elif group == 'zero_angle':
            z = float(c.zero[i])
            out.append(Parameter(f'actuation.zero_angle[{i}]', group, i, 'rad', z,
                                 z - ANGLE_WINDOW, z + ANGLE_WINDOW))
        else:
            # Translation: absolute [m]; rotation: the correction w of R = exp([w]_x) R0.
            start = float(c.base_to_tracker[i, 3]) if i < 3 else 0.0
            out.append(Parameter(f'tracker.base_to_tracker.{_TRACKER_AXES[i]}', group, i,
                                 'm' if i < 3 else 'rad', start, -np.inf, np.inf))
    return out


def rotation_jacobian(w: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Return ``exp([w]_x)`` and the left Jacobian ``J_l(w)``, each (3, 3)."""
    f, g, h, _, _ = (float(v) for v in bend_functions(np.array(w @ w)))
    k = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    k2 = k @ k
    return np.eye(3) + g * k + f * k2, np.eye(3) + f * k + h * k2


def rotation_vector(rotation: np.ndarray) -> np.ndarray:
    """Return the rotation vectors (axis times angle [rad]) of rotations (..., 3, 3)."""
    q = matrix_to_quaternion(rotation)                     # w >= 0: angle in [0, pi]
    v = q[..., :3]
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    # angle / |v| = 2 atan2(|v|, w) / |v|, which tends to 2 / w at small angles.
    tiny = norm < 1e-12
    scale = np.where(tiny, 2.0 / np.maximum(q[..., 3:], 0.5),
                     2.0 * np.arctan2(norm, q[..., 3:]) / np.where(tiny, 1.0, norm))
    return v * scale


@dataclass(frozen=True, eq=False)
class Prediction:
    """Model tips for the samples and their Jacobians.

    Attributes
    ----------
    position : numpy.ndarray, shape (N, 3)
        Tip position in the tracker frame [m].
    rotation : numpy.ndarray, shape (N, 3, 3)
        Tip orientation in the tracker frame.
    d_position, d_angle : numpy.ndarray, shape (N, 3, P) or None
        Per fitted parameter: d position / dx [m per unit], and the tip frame's angular
        velocity in the tracker frame per unit rate of x [rad per unit].
    """

    position: np.ndarray
    rotation: np.ndarray
    d_position: Optional[np.ndarray]
    d_angle: Optional[np.ndarray]


class CalibrationModel:
    """The tip of the configured robot as a function of the fitted parameters.

    Parameters
    ----------
    configured : Configured
        Where the parameters not fitted stay, and the start of those fitted.
    fitted : list of Parameter
        The parameter vector's elements, in order.
    """

    def __init__(self, configured: Configured, fitted: Sequence[Parameter]) -> None:
        self.configured = configured
        self.fitted = list(fitted)
        self.n_sections = configured.n_sections
        self.section_of_cable = np.repeat(np.arange(self.n_sections), 3)

    @property
    def x0(self) -> np.ndarray:
        """Start values, shape (P,)."""
        return np.array([p.initial for p in self.fitted])

    @property
    def bounds(self) -> Tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds, each (P,)."""
        return (np.array([p.lower for p in self.fitted]),
                np.array([p.upper for p in self.fitted]))

    def values(self, x: np.ndarray) -> Dict[str, np.ndarray]:
        """Return the full parameter arrays of ``x``.

        Keys: ``offset`` (n_sections,), ``angles`` (n_sections, 3), ``radius``, ``rest``,
        ``zero`` (m,), ``w`` (3,) the rotation correction, ``t`` (3,) [m] and
        ``base_to_tracker`` (4, 4).
        """
        c = self.configured
        v = {'offset': c.offset.copy(), 'angles': c.angles.copy(), 'radius': c.radius.copy(),
             'rest': c.rest.copy(), 'zero': c.zero.copy(), 'w': np.zeros(3),
             't': c.base_to_tracker[:3, 3].copy()}
        rotation = np.zeros(self.n_sections)
        for p, value in zip(self.fitted, x):
            if p.group == 'cable_offset':
                v['offset'][p.index] = value
            elif p.group == 'cable_rotation':
                rotation[p.index] = value
            elif p.group == 'cable_angles':
                v['angles'].reshape(-1)[p.index] = value
            elif p.group in ('rest_length', 'spool_radius', 'zero_angle'):
                key = {'rest_length': 'rest', 'spool_radius': 'radius', 'zero_angle': 'zero'}
                v[key[p.group]][p.index] = value
            elif p.index < 3:
                v['t'][p.index] = value
            else:
                v['w'][p.index - 3] = value
        v['angles'] = v['angles'] + rotation[:, None]
        transform = np.eye(4)
        transform[:3, :3] = rotation_jacobian(v['w'])[0] @ c.base_to_tracker[:3, :3]
        transform[:3, 3] = v['t']
        v['base_to_tracker'] = transform
        return v

    def predict(self, x: np.ndarray, angles: np.ndarray, jacobian: bool = True) -> Prediction:
        """Return the model tips for motor angles (N, m) [rad] at ``x`` (and the Jacobians)."""
        v = self.values(x)
        c = self.configured
        geometry = CableGeometry(v['offset'], v['angles'])
        a_mat = cable_matrix(geometry)
        a_inv = np.linalg.inv(a_mat)
        delta = np.asarray(angles, dtype=float) - v['zero']
        lengths = v['rest'] - c.sign * v['radius'] * delta
        u = lengths @ a_inv.T
        tip, jac = tip_jacobian(u)
        left = rotation_jacobian(v['w'])[1]
        transform = v['base_to_tracker']
        r_bt = transform[:3, :3]
        p_base = tip[:, :3, 3]
        position = p_base @ r_bt.T + v['t']
        rotation = r_bt @ tip[:, :3, :3]
        if not jacobian:
            return Prediction(position, rotation, None, None)
        n, n_par = len(u), len(self.fitted)
        d_pos = np.zeros((n, 3, n_par))
        d_ang = np.zeros((n, 3, n_par))
        lin_u = np.einsum('ij,njk->nik', r_bt, jac[:, :3, :])       # (N, 3, 3 n_s)
        ang_u = np.einsum('ij,njk->nik', r_bt, jac[:, 3:, :])
        lin_l, ang_l = lin_u @ a_inv, ang_u @ a_inv                 # per metre of cable
        for k, p in enumerate(self.fitted):
            if p.group in ('rest_length', 'spool_radius', 'zero_angle'):
                i = p.index
                scale = {'rest_length': np.ones(n), 'spool_radius': -c.sign[i] * delta[:, i],
                         'zero_angle': np.full(n, c.sign[i] * v['radius'][i])}[p.group]
                d_pos[:, :, k] = lin_l[:, :, i] * scale[:, None]
                d_ang[:, :, k] = ang_l[:, :, i] * scale[:, None]
            elif p.group in ('cable_offset', 'cable_rotation', 'cable_angles'):
                du = -(u @ self._d_cable_matrix(p, v).T) @ a_inv.T   # (N, 3 n_s)
                d_pos[:, :, k] = np.einsum('nij,nj->ni', lin_u, du)
                d_ang[:, :, k] = np.einsum('nij,nj->ni', ang_u, du)
            elif p.index < 3:
                d_pos[:, p.index, k] = 1.0
            else:
                # d (exp(w) R0 x) / dw = -[exp(w) R0 x]_x J_l(w): column j of -[y]_x J_l.
                e = left[:, p.index - 3]
                d_pos[:, :, k] = np.cross(e, position - v['t'])
                d_ang[:, :, k] = e
        return Prediction(position, rotation, d_pos, d_ang)

    def _d_cable_matrix(self, p: Parameter, v: Dict[str, np.ndarray]) -> np.ndarray:
        """Return dA/dx of a geometry parameter, shape (m, 3 n_sections)."""
        beta = v['angles'].reshape(-1)
        d = v['offset'][self.section_of_cable]
        if p.group == 'cable_rotation' or p.group == 'cable_offset':
            cables = [int(c) for c in np.flatnonzero(self.section_of_cable == p.index)]
        else:
            cables = [p.index]
        out = np.zeros((len(beta), 3 * self.n_sections))
        for c in cables:
            if p.group == 'cable_offset':
                coefficients = (-np.cos(beta[c]), -np.sin(beta[c]))
            else:                                   # d/d beta of (-d cos beta, -d sin beta)
                coefficients = (d[c] * np.sin(beta[c]), -d[c] * np.cos(beta[c]))
            # A cable of section j has the same (a, b) coefficients in every section k <= j.
            for k in range(int(self.section_of_cable[c]) + 1):
                out[c, 3 * k:3 * k + 2] = coefficients
        return out


def best_rigid_transform(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Return the 4x4 rigid transform T minimising sum |T source_i - target_i|^2 (Kabsch).

    Parameters
    ----------
    source, target : numpy.ndarray, shape (N, 3)
        Corresponding points [m].
    """
    cs, ct = source.mean(axis=0), target.mean(axis=0)
    h = (source - cs).T @ (target - ct)
    u, _, vt = np.linalg.svd(h)
    fix = np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T)) or 1.0])
    rot = vt.T @ fix @ u.T
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = ct - rot @ cs
    return out


def quaternions_to_matrices(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) of quaternions (N, 4) (x, y, z, w; normalised here)."""
    q = np.asarray(q, dtype=float)
    return quaternion_to_matrix(q / np.linalg.norm(q, axis=-1, keepdims=True))
