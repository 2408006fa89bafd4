"""Minimum-volume enclosing ellipsoid (MVEE) of points, by Khachiyan's algorithm (numpy only).

The ellipsoid is ``{x : (x - c)^T A (x - c) <= 1}``. Khachiyan's algorithm with the
Wolfe-Atwood away steps of Todd and Yildirim ("On Khachiyan's algorithm for the computation
of minimum-volume enclosing ellipsoids", 2007; linear convergence, far fewer iterations than
the plain algorithm on the thousands of hull vertices of a workspace) finds weights ``u`` on
the points, ``c = P u`` and ``A = (P diag(u) P^T - c c^T)^-1 / n`` (``n`` the dimension,
the columns of ``P`` the points); it stops when every point
satisfies ``(x - c)^T A (x - c) <= 1 + tol``, and the result is then scaled so that every
point is inside (``<= 1``): an enclosing ellipsoid whose volume is within a factor
``(1 + tol)^(n/2)`` of the minimum. Only the convex hull's vertices matter (the MVEE of a set
is that of its hull), so callers pass those.
"""

from __future__ import annotations

from math import gamma
from typing import Any, Dict

import numpy as np

#: Default tolerance: points end inside ``(x - c)^T A (x - c) <= 1 + TOLERANCE`` before the
#: final scaling (volume within 0.015 % of the minimum in 3D).
TOLERANCE = 1e-4
#: Default bound on the iterations (each costs O(n_points * dim^2)).
MAX_ITERATIONS = 100_000


def mvee(points: np.ndarray, tol: float = TOLERANCE,
         max_iterations: int = MAX_ITERATIONS) -> Dict[str, Any]:
    """Return the minimum-volume enclosing ellipsoid of ``points``.

    Parameters
    ----------
    points : numpy.ndarray, shape (n_points, dim)
        The points (e.g. convex hull vertices [m]); at least ``dim + 1`` affinely
        independent.
    tol : float
        Stopping tolerance, > 0 (see the module docstring).
    max_iterations : int
        Most iterations; the result is enclosing even when they run out (then
        ``converged`` is False and the volume may exceed the minimum by more).

    Returns
    -------
    dict
        ``center`` numpy.ndarray (dim,) [m]; ``matrix`` A numpy.ndarray (dim, dim) [1/m^2];
        ``semi_axes`` numpy.ndarray (dim,) [m], descending; ``rotation`` numpy.ndarray
        (dim, dim), columns the directions of the semi-axes (a proper rotation);
        ``volume`` float [m^dim]; ``iterations`` int; ``converged`` bool.

    Raises
    ------
    ValueError
        For points that span less than ``dim`` dimensions, or a bad ``tol``.
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[0] < p.shape[1] + 1:
        raise ValueError(f'the MVEE needs at least dim + 1 points of shape (n, dim), got shape '
                         f'{p.shape}')
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f'tol = {tol!r} is not allowed: it must be > 0')
    n_points, dim = p.shape
    shift = p.mean(axis=0)                       # conditioning only: centred coordinates
    x = p - shift
    q = np.hstack([x, np.ones((n_points, 1))]).T          # (dim + 1, n_points)
    if np.linalg.matrix_rank(q) < dim + 1:
        raise ValueError('the points span less than their dimension: no ellipsoid of '
                         'non-zero volume encloses them')
    u = np.full(n_points, 1.0 / n_points)
    # (x - c)^T A (x - c) = (M_j - 1) / dim, so <= 1 + tol  <=>  M_j <= 1 + dim (1 + tol).
    bound = 1.0 + dim * (1.0 + tol)
    converged = False
    iterations = 0
    for iterations in range(1, int(max_iterations) + 1):
        xq = (q * u) @ q.T
        m = np.einsum('ij,ji->i', q.T, np.linalg.solve(xq, q))
        j = int(np.argmax(m))
        if m[j] <= bound:
            converged = True
            break
        # Wolfe-Atwood away step (Todd and Yildirim): move weight off the point of smallest
        # M among those with weight when that gains more than adding to the largest.
        support = np.flatnonzero(u > 0)
        k = int(support[np.argmin(m[support])])
        if dim + 1.0 - m[k] > m[j] - dim - 1.0 and u[k] < 1.0:
            j = k
        step = (m[j] - dim - 1.0) / ((dim + 1.0) * (m[j] - 1.0))
        step = max(step, -u[j] / (1.0 - u[j]))      # away: at most all of u_j
        u *= 1.0 - step
        u[j] += step
        u[j] = max(u[j], 0.0)
    c = x.T @ u
    cov = (x.T * u) @ x - np.outer(c, c)
    a = np.linalg.inv(cov) / dim
    d = x - c
    worst = float(np.max(np.einsum('ij,jk,ik->i', d, a, d)))
    a = a / max(worst, 1e-300)                   # every point inside: <= 1
    a = (a + a.T) / 2
    eigvals, vectors = np.linalg.eigh(a)         # ascending 1/semi^2: semi-axes descending
    semi = 1.0 / np.sqrt(eigvals)
    if np.linalg.det(vectors) < 0:
        vectors[:, -1] *= -1
    unit_ball = np.pi ** (dim / 2) / gamma(dim / 2 + 1)
    return {
        'center': c + shift,
        'matrix': a,
        'semi_axes': semi,
        'rotation': vectors,
        'volume': float(unit_ball * np.prod(semi)),
        'iterations': iterations,
        'converged': converged,
    }
