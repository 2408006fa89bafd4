"""Rotation helpers: the one place where quaternion order is decided.

geometry_msgs uses (x, y, z, w); every quaternion in cdsm_ros is in that order.
"""

from __future__ import annotations

from math import sqrt
from typing import Sequence, Tuple

import numpy as np


def _one_quaternion(r: Sequence[Sequence[float]]) -> Tuple[float, float, float, float]:
    """Shepperd's method for one rotation matrix in floats (a message's tip: 3 us, not 90)."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = r
    trace = m00 + m11 + m22
    cand = (1 + 2 * m00 - trace, 1 + 2 * m11 - trace, 1 + 2 * m22 - trace, 1 + trace)
    pivot = max(range(4), key=cand.__getitem__)
    s = sqrt(max(cand[pivot], 1e-300))
    d21, d02, d10 = m21 - m12, m02 - m20, m10 - m01
    s01, s02, s12 = m01 + m10, m02 + m20, m12 + m21
    q = ((s, s01 / s, s02 / s, d21 / s), (s01 / s, s, s12 / s, d02 / s),
         (s02 / s, s12 / s, s, d10 / s), (d21 / s, d02 / s, d10 / s, s))[pivot]
    sign = -0.5 if q[3] < 0 else 0.5
    x, y, z, w = (sign * c for c in q)
    norm = sqrt(x * x + y * y + z * z + w * w)
    return x / norm, y / norm, z / norm, w / norm


def matrix_to_quaternion(rotation: np.ndarray) -> np.ndarray:
    """Convert rotation matrices to unit quaternions (x, y, z, w), vectorised.

    Uses Shepperd's method (the largest of the four candidates as pivot), so it is accurate
    for every rotation, including 180 degrees. The sign is fixed so that ``w >= 0``.

    Parameters
    ----------
    rotation : array-like, shape (..., 3, 3)
        Rotation matrices (orthonormal, det +1).

    Returns
    -------
    numpy.ndarray, shape (..., 4)
        Quaternions (x, y, z, w), unit norm, ``w >= 0``.
    """
    r = np.asarray(rotation, dtype=float)
    if r.shape[-2:] != (3, 3):
        raise ValueError(f'Expected rotation matrices with shape (..., 3, 3), got {r.shape}')
    if r.ndim == 2:         # one matrix (a message): plain floats are 30x faster than arrays
        return np.array(_one_quaternion(r.tolist()))
    m00, m11, m22 = r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]
    trace = m00 + m11 + m22
    # Four candidates for 4*q_i^2; pick the largest per matrix to avoid cancellation.
    cand = np.stack([1 + 2 * m00 - trace, 1 + 2 * m11 - trace, 1 + 2 * m22 - trace, 1 + trace],
                    axis=-1)
    pivot = np.argmax(cand, axis=-1)
    q = np.empty(r.shape[:-2] + (4,))
    s = np.sqrt(np.maximum(np.take_along_axis(cand, pivot[..., None], -1)[..., 0], 1e-300))
    # Off-diagonal sums and differences.
    d21 = r[..., 2, 1] - r[..., 1, 2]
    d02 = r[..., 0, 2] - r[..., 2, 0]
    d10 = r[..., 1, 0] - r[..., 0, 1]
    s01 = r[..., 0, 1] + r[..., 1, 0]
    s02 = r[..., 0, 2] + r[..., 2, 0]
    s12 = r[..., 1, 2] + r[..., 2, 1]
    rows = {
        0: (s, s01 / s, s02 / s, d21 / s),
        1: (s01 / s, s, s12 / s, d02 / s),
        2: (s02 / s, s12 / s, s, d10 / s),
        3: (d21 / s, d02 / s, d10 / s, s),
    }
    for k, comps in rows.items():
        sel = pivot == k
        if np.any(sel):
            q[sel] = np.stack([c[sel] for c in comps], axis=-1) * 0.5
    q *= np.where(q[..., 3:4] < 0, -1.0, 1.0)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quaternion_to_matrix(quaternion: np.ndarray) -> np.ndarray:
    """Convert unit quaternions (x, y, z, w) to rotation matrices, vectorised.

    Parameters
    ----------
    quaternion : array-like, shape (..., 4)
        Quaternions (x, y, z, w); normalised here.

    Returns
    -------
    numpy.ndarray, shape (..., 3, 3)
        Rotation matrices.
    """
    q = np.asarray(quaternion, dtype=float)
    if q.shape[-1:] != (4,):
        raise ValueError(f'Expected quaternions with shape (..., 4), got {q.shape}')
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)
