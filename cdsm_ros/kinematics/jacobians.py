"""Analytic Jacobians of the PCC model, in a parameterisation that is regular when straight.

Parameterisation
----------------
The arc parameters (kappa, phi, l) of :class:`~cdsm_ros.kinematics.pcc.Configuration` are
singular at zero curvature: there phi is undefined and the tip does not depend on it, so a
Jacobian in (kappa, phi, l) loses rank exactly where the robot usually starts (straight).
Here each section k is described by

    u_k = (a_k, b_k, l_k),   (a_k, b_k) = theta_k (cos phi_k, sin phi_k) [rad],  l_k [m]

the bending vector (bend angle theta = kappa l along the bending-plane direction) and the
arc length. The cable lengths are linear in these (see :mod:`cdsm_ros.kinematics.cables`),
and the section's end frame is an analytic function of them:

    R_k = exp([w]_x),  w = (-b, a, 0)     (axis-angle vector: bend about the axis normal
                                          to the bending plane)
    p_k = l (a f(s), b f(s), g(s)),  s = a^2 + b^2 = theta^2
    f(s) = (1 - cos theta) / theta^2,  g(s) = sin theta / theta

``R_k = I + g K + f K^2`` with ``K = [w]_x``, the no-twist frame Rz(phi) Ry(theta) Rz(-phi)
of :mod:`~cdsm_ros.kinematics.pcc`. f, g and the derivatives used below are power series in
s evaluated by Horner's rule below :data:`SERIES_BELOW`, closed forms above, so every value
and derivative is exact to rounding and smooth through theta = 0.

Parameter vectors are section-major: ``u`` has shape (..., 3 n_sections) ordered
(a_1, b_1, l_1, a_2, ...). The conversion back gives phi = 0 at theta = 0, the convention
of the rest of the model.

Jacobians
---------
:func:`tip_jacobian` returns the *geometric (spatial-frame) Jacobian of the tip*: rows 0-2
are the linear velocity of the tip point, rows 3-5 the angular velocity of the tip frame,
both in base-frame coordinates, per unit rate of each parameter:

    d p_tip / dt = J[..., :3, :] du/dt
    omega = J[..., 3:, :] du/dt,   [omega]_x = (dR_tip / dt) R_tip^T

(so the first three rows are exactly d p_tip / du). The cable lengths are ``q = A u``
(:func:`cable_matrix`, constant and invertible), hence ``d u / d q = A^-1`` and
:func:`tip_jacobian_cables` returns ``J A^-1``.
"""

from __future__ import annotations

from math import cos, factorial, sin, sqrt
from typing import List, Sequence, Tuple

import numpy as np

from cdsm_ros.kinematics.cables import CableGeometry
from cdsm_ros.kinematics.pcc import Configuration

#: Below this s = theta^2 [rad^2] the series are used (theta < 0.5 rad); 12 terms leave a
#: truncation error below 1e-20 there, and above it the closed forms lose at most a few ulps
#: to cancellation (t sin t - 2 (1 - cos t) ~ t^4 / 12 is 4e-3 at t = 0.5).
SERIES_BELOW = 0.25
_TERMS = 12
# Taylor coefficients in s of f, g, h = (1 - g) / s = (theta - sin theta) / theta^3, f', g'.
_F = np.array([(-1) ** n / factorial(2 * n + 2) for n in range(_TERMS)])
_G = np.array([(-1) ** n / factorial(2 * n + 1) for n in range(_TERMS)])
_H = np.array([(-1) ** n / factorial(2 * n + 3) for n in range(_TERMS)])
_DF = np.array([(n + 1) * (-1) ** (n + 1) / factorial(2 * n + 4) for n in range(_TERMS)])
_DG = np.array([(n + 1) * (-1) ** (n + 1) / factorial(2 * n + 3) for n in range(_TERMS)])


def _horner(coefficients: np.ndarray, s: np.ndarray) -> np.ndarray:
    out = np.full_like(s, coefficients[-1])
    for c in coefficients[-2::-1]:
        out *= s
        out += c
    return out


def bend_functions(s) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return f, g, h, df/ds and dg/ds of s = theta^2, exact through s = 0.

    Parameters
    ----------
    s : array-like, shape (...)
        Squared bend angle [rad^2], >= 0.

    Returns
    -------
    f, g, h, df, dg : numpy.ndarray, shape (...)
        ``f = (1 - cos t) / t^2``, ``g = sin t / t``, ``h = (t - sin t) / t^3``,
        ``df = d f / d s = (t sin t - 2 (1 - cos t)) / (2 t^4)`` and
        ``dg = d g / d s = (t cos t - sin t) / (2 t^3)``, with ``t = sqrt(s)``.
    """
    s = np.asarray(s, dtype=float)
    small = s < SERIES_BELOW
    if np.all(small):
        return (_horner(_F, s), _horner(_G, s), _horner(_H, s), _horner(_DF, s),
                _horner(_DG, s))
    big = np.where(small, 1.0, s)
    t = np.sqrt(big)
    sin, cos = np.sin(t), np.cos(t)
    g = sin / t
    f = (1.0 - cos) / big
    h = (1.0 - g) / big
    df = (t * sin - 2.0 * (1.0 - cos)) / (2.0 * big * big)
    dg = (cos - g) / (2.0 * big)
    if not np.any(small):
        return f, g, h, df, dg
    tiny = np.where(small, s, 0.0)
    return tuple(np.where(small, _horner(c, tiny), v)        # type: ignore[return-value]
                 for c, v in ((_F, f), (_G, g), (_H, h), (_DF, df), (_DG, dg)))


def params_from_configuration(config: Configuration) -> np.ndarray:
    """Convert arc parameters to ``u`` = (a, b, l) per section.

    Parameters
    ----------
    config : Configuration
        Fields of shape (..., n_sections).

    Returns
    -------
    numpy.ndarray, shape (..., 3 n_sections)
        (a_1, b_1, l_1, a_2, ...) with (a, b) = kappa l (cos phi, sin phi) [rad], l [m].
    """
    kappa, phi, length = np.broadcast_arrays(
        np.asarray(config.curvature, float), np.asarray(config.bending_plane, float),
        np.asarray(config.arc_length, float))
    theta = kappa * length
    u = np.stack([theta * np.cos(phi), theta * np.sin(phi), length], axis=-1)
    return u.reshape(u.shape[:-2] + (-1,))


def configuration_from_params(u) -> Configuration:
    """Convert ``u`` = (a, b, l) per section to arc parameters.

    Parameters
    ----------
    u : array-like, shape (..., 3 n_sections)
        Section-major (a, b, l); l > 0 (not checked).

    Returns
    -------
    Configuration
        kappa = hypot(a, b) / l >= 0, phi = atan2(b, a) (0 where a = b = 0), l; each of shape
        (..., n_sections).
    """
    a, b, length = _split(u)
    theta = np.hypot(a, b)
    return Configuration(theta / length, np.arctan2(b, a), length.copy())


def _split(u) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    u = np.asarray(u, dtype=float)
    if u.ndim == 0 or u.shape[-1] % 3 or u.shape[-1] == 0:
        raise ValueError(f'expected section parameters (a, b, l) per section in the last axis '
                         f'(a multiple of 3), got shape {u.shape}')
    v = u.reshape(u.shape[:-1] + (-1, 3))
    return v[..., 0], v[..., 1], v[..., 2]


def section_frames(u) -> Tuple[np.ndarray, np.ndarray]:
    """Return each section's end frame relative to its base.

    Parameters
    ----------
    u : array-like, shape (..., 3 n_sections)
        Section-major (a, b, l).

    Returns
    -------
    rotation : numpy.ndarray, shape (..., n_sections, 3, 3)
    position : numpy.ndarray, shape (..., n_sections, 3)
        [m].
    """
    a, b, length = _split(u)
    f, g, _, _, _ = bend_functions(a * a + b * b)
    return _rotation(a, b, f, g), _position(a, b, length, f, g)


def _rotation(a, b, f, g) -> np.ndarray:
    """R = I + g K + f K^2, K = [[0, 0, a], [0, 0, b], [-a, -b, 0]]."""
    rot = np.empty(a.shape + (3, 3))
    fa, fb = f * a, f * b
    rot[..., 0, 0] = 1.0 - fa * a
    rot[..., 0, 1] = -fa * b
    rot[..., 1, 0] = rot[..., 0, 1]
    rot[..., 1, 1] = 1.0 - fb * b
    rot[..., 2, 2] = 1.0 - fa * a - fb * b
    rot[..., 0, 2] = g * a
    rot[..., 1, 2] = g * b
    rot[..., 2, 0] = -rot[..., 0, 2]
    rot[..., 2, 1] = -rot[..., 1, 2]
    return rot


def _position(a, b, length, f, g) -> np.ndarray:
    return np.stack([length * a * f, length * b * f, length * g], axis=-1)


def tip_transform(u) -> np.ndarray:
    """Forward kinematics in (a, b, l): the tip transform in the base frame.

    Parameters
    ----------
    u : array-like, shape (..., 3 n_sections)
        Section-major (a, b, l).

    Returns
    -------
    numpy.ndarray, shape (..., 4, 4)
        Equal to :func:`cdsm_ros.kinematics.pcc.tip_transform` of
        :func:`configuration_from_params` (u) to rounding.
    """
    rot, pos = section_frames(u)
    return _chain(rot, pos)[-1]


def _chain(rot: np.ndarray, pos: np.ndarray) -> list:
    """Return the end frames of every section in the base frame (list of (..., 4, 4))."""
    n = rot.shape[-3]
    out = []
    frame = np.zeros(rot.shape[:-3] + (4, 4))
    frame[..., :3, :3] = rot[..., 0, :, :]
    frame[..., :3, 3] = pos[..., 0, :]
    frame[..., 3, 3] = 1.0
    out.append(frame)
    for k in range(1, n):
        nxt = np.empty_like(frame)
        r0 = frame[..., :3, :3]
        nxt[..., :3, :3] = r0 @ rot[..., k, :, :]
        nxt[..., :3, 3] = frame[..., :3, 3] + np.einsum('...ij,...j->...i', r0, pos[..., k, :])
        nxt[..., 3, :] = frame[..., 3, :]
        out.append(nxt)
        frame = nxt
    return out


def section_jacobians(u) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return each section's frame and its local derivatives.

    Parameters
    ----------
    u : array-like, shape (..., 3 n_sections)
        Section-major (a, b, l).

    Returns
    -------
    rotation : numpy.ndarray, shape (..., n_sections, 3, 3)
    position : numpy.ndarray, shape (..., n_sections, 3)
        End frame of each section relative to its base [m].
    d_position : numpy.ndarray, shape (..., n_sections, 3, 3)
        ``d_position[..., k, :, j] = d p_k / d (a_k, b_k, l_k)[j]`` [m / rad, m / rad, 1].
    d_angle : numpy.ndarray, shape (..., n_sections, 3, 3)
        Angular velocity of the section's end frame in its base frame per unit rate of
        (a_k, b_k, l_k) (columns), ``[omega]_x = dR_k R_k^T``; the third column is 0.
    """
    a, b, length = _split(u)
    f, g, h, df, dg = bend_functions(a * a + b * b)
    rot = _rotation(a, b, f, g)
    pos = _position(a, b, length, f, g)
    d_pos = np.empty(a.shape + (3, 3))
    two_l = 2.0 * length
    d_pos[..., 0, 0] = length * f + two_l * a * a * df
    d_pos[..., 0, 1] = two_l * a * b * df
    d_pos[..., 1, 0] = d_pos[..., 0, 1]
    d_pos[..., 1, 1] = length * f + two_l * b * b * df
    d_pos[..., 2, 0] = two_l * a * dg
    d_pos[..., 2, 1] = two_l * b * dg
    d_pos[..., 0, 2] = a * f
    d_pos[..., 1, 2] = b * f
    d_pos[..., 2, 2] = g
    # Left Jacobian of exp, J_l = I + f K + h K^2, times dw/du: dw/da = e_y, dw/db = -e_x.
    d_ang = np.zeros(a.shape + (3, 3))
    hab = h * a * b
    d_ang[..., 0, 0] = -hab
    d_ang[..., 1, 0] = 1.0 - h * b * b
    d_ang[..., 2, 0] = -f * b
    d_ang[..., 0, 1] = h * a * a - 1.0
    d_ang[..., 1, 1] = hab
    d_ang[..., 2, 1] = f * a
    return rot, pos, d_pos, d_ang


def tip_jacobian(u) -> Tuple[np.ndarray, np.ndarray]:
    """Return the tip transform and the geometric Jacobian of the tip in the base frame.

    Parameters
    ----------
    u : array-like, shape (..., 3 n_sections)
        Section-major (a, b, l).

    Returns
    -------
    tip : numpy.ndarray, shape (..., 4, 4)
        Tip transform in the base frame.
    jacobian : numpy.ndarray, shape (..., 6, 3 n_sections)
        Rows 0-2: d p_tip / d u [m per unit of u]; rows 3-5: the tip frame's angular
        velocity in base coordinates per unit rate of u ([omega]_x = dR_tip R_tip^T).
        Column 3k + j belongs to parameter j of section k.
    """
    rot, pos, d_pos, d_ang = section_jacobians(u)
    ends = _chain(rot, pos)
    n = rot.shape[-3]
    tip = ends[-1]
    p_tip = tip[..., :3, 3]
    jac = np.empty(rot.shape[:-3] + (6, 3 * n))
    for k in range(n):
        cols = slice(3 * k, 3 * k + 3)
        if k == 0:
            lin, ang = d_pos[..., 0, :, :], d_ang[..., 0, :, :]
        else:
            base = ends[k - 1][..., :3, :3]
            lin, ang = base @ d_pos[..., k, :, :], base @ d_ang[..., k, :, :]
        # Velocity of the tip point: the section's own motion plus omega x (tip - its end).
        lever = p_tip - ends[k][..., :3, 3]
        jac[..., :3, cols] = lin + np.cross(ang, lever[..., :, None], axis=-2)
        jac[..., 3:, cols] = ang
    return tip, jac


def cable_matrix(geometry: CableGeometry) -> np.ndarray:
    """Return A with ``q = A u``: cable lengths from section parameters.

    Parameters
    ----------
    geometry : CableGeometry
        Offsets and angles of the cables.

    Returns
    -------
    numpy.ndarray, shape (n_cables, 3 n_sections)
        Square (3 cables per section) and invertible; block lower triangular: the cable of
        section j has the piece ``l_k - d_j (a_k cos beta + b_k sin beta)`` in every section
        k <= j. Units: m per rad in the a, b columns, 1 in the l columns.
    """
    n = geometry.n_sections
    beta = geometry.cable_angles.reshape(-1)
    d = geometry.cable_offset[geometry.cable_section]
    mat = np.zeros((geometry.n_cables, 3 * n))
    for c, j in enumerate(geometry.cable_section):
        for k in range(j + 1):
            mat[c, 3 * k:3 * k + 3] = (-d[c] * np.cos(beta[c]), -d[c] * np.sin(beta[c]), 1.0)
    return mat


def cable_matrix_inverse(geometry: CableGeometry) -> np.ndarray:
    """Return ``A^-1 = d u / d q``, shape (3 n_sections, n_cables) (see :func:`cable_matrix`)."""
    return np.linalg.inv(cable_matrix(geometry))


def params_from_lengths(lengths, geometry: CableGeometry) -> np.ndarray:
    """Return ``u = A^-1 q``, shape (..., 3 n_sections), from cable lengths (..., n_cables).

    Linear and unchecked: whether the lengths describe a real robot (l > 0, kappa d < 1) is
    :func:`~cdsm_ros.kinematics.cables.configuration_with_validity`'s business.
    """
    q = np.asarray(lengths, dtype=float)
    if q.ndim == 0 or q.shape[-1] != geometry.n_cables:
        raise ValueError(f'expected {geometry.n_cables} cable lengths in the last axis, got '
                         f'shape {q.shape}')
    return q @ cable_matrix_inverse(geometry).T


def tip_jacobian_cables(lengths, geometry: CableGeometry) -> Tuple[np.ndarray, np.ndarray]:
    """Return the tip transform and ``d tip / d q = J_tip(u) A^-1``.

    Parameters
    ----------
    lengths : array-like, shape (..., n_cables)
        Cable lengths [m], section-major.
    geometry : CableGeometry
        Offsets and angles of the cables.

    Returns
    -------
    tip : numpy.ndarray, shape (..., 4, 4)
    jacobian : numpy.ndarray, shape (..., 6, n_cables)
        The geometric Jacobian of :func:`tip_jacobian` per metre of each cable: rows 0-2 [m/m],
        rows 3-5 [rad/m].
    """
    inverse = cable_matrix_inverse(geometry)
    u = np.asarray(lengths, dtype=float) @ inverse.T
    tip, jac = tip_jacobian(u)
    return tip, jac @ inverse


# One sample in plain floats: numpy's cost per call (about 1 us) dominates arrays of a few
# entries, so the iterative inverse kinematics evaluates its model with scalar math.
_SERIES_TERMS_ONE = 9      # below SERIES_BELOW the 10th term is under 1e-19 of the sum


def _bend_one(s: float) -> Tuple[float, float, float, float, float]:
    """Scalar :func:`bend_functions`."""
    if s < SERIES_BELOW:
        f, g, h, df, dg = _F1[-1], _G1[-1], _H1[-1], _DF1[-1], _DG1[-1]
        for i in range(_SERIES_TERMS_ONE - 2, -1, -1):
            f = f * s + _F1[i]
            g = g * s + _G1[i]
            h = h * s + _H1[i]
            df = df * s + _DF1[i]
            dg = dg * s + _DG1[i]
        return f, g, h, df, dg
    t = sqrt(s)
    sin_t, cos_t = sin(t), cos(t)
    g = sin_t / t
    vers = 1.0 - cos_t
    return (vers / s, g, (1.0 - g) / s, (t * sin_t - 2.0 * vers) / (2.0 * s * s),
            (cos_t - g) / (2.0 * s))


_F1, _G1, _H1, _DF1, _DG1 = (tuple(float(x) for x in c[:_SERIES_TERMS_ONE])
                             for c in (_F, _G, _H, _DF, _DG))


def tip_jacobian_floats(u: Sequence[float]) -> Tuple[List[float], List[float], List[List[float]]]:
    """Return the tip frame and :func:`tip_jacobian` of one sample, in plain floats.

    The same model for one parameter vector without numpy (a few times faster for one to a
    few sections, where numpy's cost per call dominates).

    Parameters
    ----------
    u : sequence of float, length 3 n_sections
        Section-major (a, b, l).

    Returns
    -------
    rotation : list of 9 float
        Tip rotation, row-major.
    position : list of 3 float
        Tip position [m].
    jacobian : list of 6 lists of 3 n_sections float
        Rows of the geometric Jacobian (see :func:`tip_jacobian`).
    """
    n = len(u) // 3
    r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]      # base of the current section
    p = [0.0, 0.0, 0.0]
    columns: List[Tuple[float, ...]] = []                 # (lin x3, ang x3) per parameter
    ends: List[List[float]] = []
    for k in range(n):
        a, b, length = float(u[3 * k]), float(u[3 * k + 1]), float(u[3 * k + 2])
        f, g, h, df, dg = _bend_one(a * a + b * b)
        fa, fb = f * a, f * b
        ga, gb = g * a, g * b
        # Local frame: R = I + g K + f K^2 (row-major), p = l (a f, b f, g).
        r00, r01, r02 = 1.0 - fa * a, -fa * b, ga
        r11, r12 = 1.0 - fb * b, gb
        r22 = 1.0 - fa * a - fb * b
        lx, ly, lz = length * fa, length * fb, length * g
        two_l = 2.0 * length
        # Local derivatives: (dp/da, dp/db, dp/dl) and angular velocities per a and b.
        local = (
            (length * f + two_l * a * a * df, two_l * a * b * df, two_l * a * dg,
             -h * a * b, 1.0 - h * b * b, -fb),
            (two_l * a * b * df, length * f + two_l * b * b * df, two_l * b * dg,
             h * a * a - 1.0, h * a * b, fa),
            (fa, fb, g, 0.0, 0.0, 0.0),
        )
        for c in local:
            columns.append((
                r[0] * c[0] + r[1] * c[1] + r[2] * c[2],
                r[3] * c[0] + r[4] * c[1] + r[5] * c[2],
                r[6] * c[0] + r[7] * c[1] + r[8] * c[2],
                r[0] * c[3] + r[1] * c[4] + r[2] * c[5],
                r[3] * c[3] + r[4] * c[4] + r[5] * c[5],
                r[6] * c[3] + r[7] * c[4] + r[8] * c[5]))
        p = [p[0] + r[0] * lx + r[1] * ly + r[2] * lz,
             p[1] + r[3] * lx + r[4] * ly + r[5] * lz,
             p[2] + r[6] * lx + r[7] * ly + r[8] * lz]
        ends.append(p)
        # r = r @ R_local (R_local symmetric off-diagonals: r10 = r01, r20 = -r02, r21 = -r12).
        r = [r[0] * r00 + r[1] * r01 - r[2] * r02, r[0] * r01 + r[1] * r11 - r[2] * r12,
             r[0] * r02 + r[1] * r12 + r[2] * r22,
             r[3] * r00 + r[4] * r01 - r[5] * r02, r[3] * r01 + r[4] * r11 - r[5] * r12,
             r[3] * r02 + r[4] * r12 + r[5] * r22,
             r[6] * r00 + r[7] * r01 - r[8] * r02, r[6] * r01 + r[7] * r11 - r[8] * r12,
             r[6] * r02 + r[7] * r12 + r[8] * r22]
    rows: List[List[float]] = [[], [], [], [], [], []]
    for i, (vx, vy, vz, wx, wy, wz) in enumerate(columns):
        e = ends[i // 3]
        dx, dy, dz = p[0] - e[0], p[1] - e[1], p[2] - e[2]
        rows[0].append(vx + wy * dz - wz * dy)
        rows[1].append(vy + wz * dx - wx * dz)
        rows[2].append(vz + wx * dy - wy * dx)
        rows[3].append(wx)
        rows[4].append(wy)
        rows[5].append(wz)
    return r, p, rows
