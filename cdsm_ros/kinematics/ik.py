"""Inverse kinematics of the PCC model: a tip target -> arc parameters or cable lengths.

Two problems, one solver:

- :func:`solve_arc_ik` (robot-independent): arc parameters of N sections, each arc length
  fixed (inextensible) or free in [l_min, l_max], with an optional bend-angle limit;
- :func:`solve_cable_ik` (the cable-driven robot of :mod:`~cdsm_ros.kinematics.cables`):
  cable lengths inside a per-cable box [lower, upper] (the caller composes the box, e.g.
  from motor-angle limits), keeping every section real (l > 0, kappa d <= ``kappa_d_max``).

Targets are a tip position (3,) or a pose: a position with an orientation (a rotation matrix
(3, 3) or a unit quaternion (x, y, z, w)), or a 4x4 transform.

Method
------
One section with a position target has a closed form (exact, unique for bend angles below
pi): theta = 2 atan2(r, z), phi = atan2(y, x), l = |p| (theta / 2) / sin(theta / 2); it is
used when its result satisfies the bounds. Otherwise (several sections, a pose target, a
closed form out of bounds) a bounded Levenberg-Marquardt iteration runs in the solver's
variables x: the cable lengths themselves (``q = A u`` is linear, see
:mod:`~cdsm_ros.kinematics.jacobians`), or the section parameters u = (a, b, l) with the
bends scaled by the section length (all variables in metres). Per step:

- the residual is (tip position - target [m], w log(R_tip R_target^T) [rad] times
  w = the robot's length [m]), its Jacobian the analytic geometric Jacobian (times the
  inverse left Jacobian of the rotation error);
- variables at a bound that the gradient pushes outward are held (active set); the step on
  the others is the damped least-squares step ``-J^T (J J^T + lambda I)^-1 r``, the
  minimum-norm step when the problem is redundant (a 3-section pose, any position target
  with 2+ sections), so the solution stays near the start;
- the step is projected onto the box, then kept inside the convex per-section constraints
  (bend limit, kappa d) by pulling the bend back onto them or shortening the step;
- lambda follows the gain ratio (Nielsen's rule).

A stall above the tolerance (a local minimum, or the limits) restarts from a random feasible
point (seeded, reproducible), within bounded iterations, restarts and time; the best point
is returned. The result says whether the target was reached and, if not, names what binds.

Reached means ``position_residual <= position_tolerance`` and, for a pose target,
``orientation_residual <= orientation_tolerance``; for a position target the orientation
residual is NaN (not asked).
"""

from __future__ import annotations

from dataclasses import dataclass
from math import atan2, cos, hypot, isfinite, sin, sqrt
import time
from typing import List, Optional, Sequence, Tuple, Union

import numpy as np

from cdsm_ros.kinematics.cables import CableGeometry
from cdsm_ros.kinematics.ik_solver import binding, evaluate, EYES, Outcome, Problem, reached
from cdsm_ros.kinematics.ik_solver import solve
from cdsm_ros.kinematics.jacobians import cable_matrix, cable_matrix_inverse
from cdsm_ros.kinematics.jacobians import configuration_from_params, params_from_configuration
from cdsm_ros.kinematics.pcc import Configuration

#: Default tolerances: tip position [m] and orientation [rad].
POSITION_TOLERANCE = 1e-6
ORIENTATION_TOLERANCE = 1e-6
#: Default largest kappa * d of any cable (1 would put a cable on the backbone).
KAPPA_D_MAX = 0.99
#: Shortest section a cable solution may have [m] (kappa d needs l > 0).
LENGTH_FLOOR = 1e-6
#: A rotation matrix target must be orthonormal to this (max |R R^T - I|).
_ORTHONORMAL = 1e-6

ArrayLike = Union[float, Sequence[float], np.ndarray]


@dataclass(frozen=True, eq=False)
class IkResult:
    """The outcome of one inverse-kinematics solve; never silent about a miss.

    Attributes
    ----------
    reachable : bool
        True if the residuals are within the tolerances (position, and orientation for a pose
        target).
    params : numpy.ndarray, shape (3 n_sections,)
        Section-major (a, b, l) of the returned configuration (see
        :mod:`~cdsm_ros.kinematics.jacobians`).
    configuration : Configuration
        The same as arc parameters, fields of shape (n_sections,).
    tip : numpy.ndarray, shape (4, 4)
        Tip transform of the returned configuration, base frame. When not reachable, the
        nearest reachable tip the solver found (best of its restarts; locally nearest).
    position_residual : float
        |tip position - target| [m].
    orientation_residual : float
        Angle of R_tip R_target^T [rad]; NaN for a position target.
    iterations : int
        Levenberg-Marquardt iterations over all restarts (0 for the closed form).
    restarts : int
        Restarts from random feasible points.
    method : str
        ``'closed form'`` or ``'levenberg-marquardt'``.
    limit : str
        Empty when reachable; otherwise a sentence naming what binds at the returned point
        (e.g. ``'cable 2 (section 1) at its lower bound 0.0700 m'``), or that none does (a
        local minimum).
    bound : tuple of int
        Empty when reachable; otherwise the variables held at a bound, in ``limit``'s
        order: cable indices for :func:`solve_cable_ik`, indices into ``params`` for
        :func:`solve_arc_ik`.
    cable_lengths : numpy.ndarray, shape (n_cables,) or None
        Cable lengths [m] for :func:`solve_cable_ik`, None for :func:`solve_arc_ik`.
    elapsed : float
        Wall time of the solve [s].
    """

    reachable: bool
    params: np.ndarray
    configuration: Configuration
    tip: np.ndarray
    position_residual: float
    orientation_residual: float
    iterations: int
    restarts: int
    method: str
    limit: str = ''
    bound: Tuple[int, ...] = ()
    cable_lengths: Optional[np.ndarray] = None
    elapsed: float = 0.0

    @property
    def distance(self) -> float:
        """Distance [m] from the returned (nearest reachable) tip to the target position."""
        return self.position_residual


# --------------------------------------------------------------------------- targets

def _target(target, orientation) -> Tuple[np.ndarray, Optional[Tuple[float, ...]]]:
    """Return the target position (3,) and rotation (9 floats, row-major) or None, checked."""
    t = np.array(target, dtype=float)
    if t.shape == (4, 4):
        if orientation is not None:
            raise ValueError('target is a 4x4 transform: do not also give an orientation')
        if t[3].tolist() != [0.0, 0.0, 0.0, 1.0]:
            raise ValueError(f'target transform must have last row [0, 0, 0, 1], got '
                             f'{t[3].tolist()}')
        orientation, t = t[:3, :3], t[:3, 3]
    if t.shape != (3,):
        raise ValueError(f'target must be a position of shape (3,) [m] or a 4x4 transform, '
                         f'got shape {t.shape}')
    if not isfinite(float(t.sum())) and not np.all(np.isfinite(t)):
        raise ValueError(f'target position must be finite, got {t.tolist()} m')
    if orientation is None:
        return t, None
    o = np.asarray(orientation, dtype=float)
    if not isfinite(float(o.sum())):
        raise ValueError(f'target orientation must be finite, got {o.tolist()}')
    if o.shape == (4,):
        norm = float(np.linalg.norm(o))
        if not norm > 1e-9:
            raise ValueError(f'target quaternion (x, y, z, w) = {o.tolist()} has zero norm')
        x, y, z, w = o / norm
        o = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                      [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                      [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    elif o.shape == (3, 3):
        error = float(np.abs(o @ o.T - EYES[3]).max())
        (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = o.tolist()
        det = (a1 * b2 - a2 * b1) * c0 + (a2 * b0 - a0 * b2) * c1 + (a0 * b1 - a1 * b0) * c2
        if error > _ORTHONORMAL or det < 0:
            raise ValueError(f'target rotation matrix is not a rotation (max |R R^T - I| = '
                             f'{error:.3g}, det = {det:.6g}): {o.tolist()}')
    else:
        raise ValueError(f'target orientation must be a rotation matrix (3, 3) or a quaternion '
                         f'(x, y, z, w) of shape (4,), got shape {o.shape}')
    return t, tuple(o.reshape(-1).tolist())


def _per_section(value, n: int, name: str, unit: str) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.ndim == 0:
        v = np.full(n, float(v))
    if v.shape != (n,):
        raise ValueError(f'{name} must be one value or {n} (one per section) [{unit}], got '
                         f'shape {v.shape}')
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise ValueError(f'{name} = {v.tolist()} {unit} is not allowed: each must be finite '
                         'and > 0')
    return v


# --------------------------------------------------------------------------- closed form

def single_section_arc(position: ArrayLike) -> Tuple[float, float, float]:
    """Return (theta, phi, l) of the one arc from the origin (tangent z) through a point.

    Exact: theta = 2 atan2(r, z), phi = atan2(y, x) (0 when r = 0), l = |p| (theta / 2) /
    sin(theta / 2); unique for theta < pi (z > 0). Raises ValueError at the origin.
    """
    x, y, z = (float(v) for v in np.asarray(position, dtype=float).reshape(3))
    r = hypot(x, y)
    chord = sqrt(r * r + z * z)
    if not chord > 0:
        raise ValueError('target position (0, 0, 0) is the base itself: no arc ends there')
    half = atan2(r, z)
    length = chord * (half / sin(half) if half > 1e-8 else 1.0 + half * half / 6.0)
    return 2.0 * half, (atan2(y, x) if r > 0 else 0.0), length


# --------------------------------------------------------------------------- results

def _result(problem: Problem, outcome: Outcome, method: str, started: float,
            cables: bool) -> IkResult:
    point = outcome.point
    limit, bound = ('', ()) if outcome.reached else binding(problem, point)
    u = np.array(problem.params(point.x))
    tip = np.eye(4)
    tip[:3, :3] = np.array(point.rot).reshape(3, 3)
    tip[:3, 3] = point.pos
    return IkResult(
        reachable=outcome.reached, params=u, configuration=configuration_from_params(u),
        tip=tip, position_residual=point.position_residual,
        orientation_residual=point.orientation_residual, iterations=outcome.iterations,
        restarts=outcome.restarts, method=method,
        limit=limit, bound=bound,
        cable_lengths=point.x.copy() if cables else None,
        elapsed=time.perf_counter() - started)


def _check_solver_options(tol_p, tol_o, max_iterations, max_restarts, time_limit) -> None:
    for name, value in (('position_tolerance', tol_p), ('orientation_tolerance', tol_o),
                        ('time_limit', time_limit)):
        if not (isinstance(value, (int, float)) and value > 0 and isfinite(value)):
            raise ValueError(f'{name} = {value!r} is not allowed: it must be finite and > 0')
    for name, value in (('max_iterations', max_iterations), ('max_restarts', max_restarts)):
        if isinstance(value, bool) or not isinstance(value, int) or value < (name[4] == 'i'):
            raise ValueError(f'{name} = {value!r} is not allowed: it must be an integer '
                             f'>= {int(name[4] == "i")}')


# --------------------------------------------------------------------------- arc IK

def solve_arc_ik(target, n_sections: int, arc_length: Optional[ArrayLike] = None,
                 arc_length_bounds: Optional[Tuple[ArrayLike, ArrayLike]] = None,
                 bend_limit: Optional[ArrayLike] = None, start: Optional[Configuration] = None,
                 orientation=None, position_tolerance: float = POSITION_TOLERANCE,
                 orientation_tolerance: float = ORIENTATION_TOLERANCE,
                 max_iterations: int = 100, max_restarts: int = 10, time_limit: float = 0.1,
                 seed: int = 0) -> IkResult:
    """Find arc parameters of ``n_sections`` sections whose tip reaches a target.

    Parameters
    ----------
    target : array-like, shape (3,) or (4, 4)
        Tip position [m] in the base frame, or a tip transform (then no ``orientation``).
    n_sections : int
        Number of sections, >= 1.
    arc_length : float or array-like, shape (n_sections,), optional
        Fixed arc lengths [m] (inextensible sections), each > 0.
    arc_length_bounds : (lower, upper), each float or shape (n_sections,), optional
        Free arc lengths within [lower, upper] [m], 0 < lower <= upper. Exactly one of
        ``arc_length`` and ``arc_length_bounds`` must be given.
    bend_limit : float or array-like, shape (n_sections,), optional
        Largest bend angle theta = kappa l of each section [rad], > 0; None: unlimited.
    start : Configuration, optional
        Starting configuration (fields (n_sections,)), e.g. the current one for smooth
        motion; brought into the limits if outside (arc lengths clipped, bends scaled down
        to the limit). Default: straight, mid-length.
    orientation : array-like, shape (3, 3) or (4,), optional
        Target tip rotation (matrix, or quaternion x, y, z, w); None: position only.
    position_tolerance, orientation_tolerance : float
        [m] and [rad], > 0.
    max_iterations, max_restarts, time_limit, seed
        Iterations per start, restarts from random feasible points, wall-time budget [s],
        and the seed of the restarts.

    Returns
    -------
    IkResult
        ``cable_lengths`` is None.

    Raises
    ------
    ValueError
        Non-finite or wrongly shaped targets, a non-rotation orientation, bad lengths, bounds,
        limits or options (the message names the value).
    """
    started = time.perf_counter()
    if isinstance(n_sections, bool) or not isinstance(n_sections, (int, np.integer)) \
            or n_sections < 1:
        raise ValueError(f'n_sections = {n_sections!r} is not allowed: it must be an integer '
                         '>= 1')
    n = int(n_sections)
    position, rotation = _target(target, orientation)
    _check_solver_options(position_tolerance, orientation_tolerance, max_iterations,
                          max_restarts, time_limit)
    if (arc_length is None) == (arc_length_bounds is None):
        raise ValueError('give exactly one of arc_length (fixed, inextensible sections) and '
                         'arc_length_bounds (lower, upper)')
    if arc_length is not None:
        lo = hi = _per_section(arc_length, n, 'arc_length', 'm')
    else:
        assert arc_length_bounds is not None
        if len(arc_length_bounds) != 2:
            raise ValueError(f'arc_length_bounds must be (lower, upper), got '
                             f'{arc_length_bounds!r}')
        lo = _per_section(arc_length_bounds[0], n, 'arc_length_bounds lower', 'm')
        hi = _per_section(arc_length_bounds[1], n, 'arc_length_bounds upper', 'm')
        if np.any(lo > hi):
            k = int(np.argmax(lo > hi))
            raise ValueError(f'arc_length_bounds of section {k + 1} are empty: lower '
                             f'{lo[k]!r} m > upper {hi[k]!r} m')
    limit = np.full(n, np.inf) if bend_limit is None else _per_section(
        bend_limit, n, 'bend_limit', 'rad')
    mid = 0.5 * (lo + hi)
    # x = (a l_mid, b l_mid, l): every variable in metres, bends weighted by their lever.
    scale = np.ones(3 * n)
    scale[0::3] = mid
    scale[1::3] = mid
    lower = np.full(3 * n, -np.inf)
    upper = np.full(3 * n, np.inf)
    lower[2::3], upper[2::3] = lo, hi

    def bound_text(i: int, side: str) -> str:
        k = i // 3
        if side == 'fixed':
            return f'arc length of section {k + 1} (fixed at {lo[k]:.4f} m)'
        value = lo[k] if side == 'lower' else hi[k]
        return f'arc length bound: section {k + 1} at its {side} bound {value:.4f} m'

    def bend_text(k: int) -> str:
        return f'bend angle limit of section {k + 1} ({limit[k]:.4f} rad)'

    def sample(rng: np.random.Generator) -> np.ndarray:
        theta = rng.uniform(0.0, np.minimum(limit, 0.9 * np.pi))
        phi = rng.uniform(-np.pi, np.pi, n)
        u = np.stack([theta * np.cos(phi), theta * np.sin(phi), rng.uniform(lo, hi)], -1)
        return u.reshape(-1) * scale

    problem = Problem(n, np.diag(1.0 / scale), np.diag(scale), lower, upper,
                      [float(v) for v in limit], [0.0] * n, 0.0, float(np.sum(mid)),
                      bound_text, bend_text, sample)
    if start is None:
        u0 = np.zeros(3 * n)
        u0[2::3] = mid
    else:
        u0 = _start_params(start, n)
        u0[2::3] = np.clip(u0[2::3], lo, hi)
    x0 = problem.pull_in(u0 * scale)
    if n == 1 and rotation is None:
        theta, phi, length = single_section_arc(position)
        if lo[0] <= length <= hi[0] and theta <= limit[0] and theta < np.pi:
            x = np.array([theta * cos(phi), theta * sin(phi), length]) * scale
            point = evaluate(problem, x, position, None)
            if reached(point, position_tolerance, orientation_tolerance, False):
                return _result(problem, Outcome(point, 0, 0, True), 'closed form', started,
                               False)
    outcome = solve(problem, x0, position, rotation, position_tolerance,
                    orientation_tolerance, max_iterations, max_restarts, time_limit, seed)
    return _result(problem, outcome, 'levenberg-marquardt', started, False)


def _start_params(start: Configuration, n: int) -> np.ndarray:
    if not isinstance(start, Configuration):
        raise ValueError(f'start must be a Configuration, got {type(start).__name__}')
    fields = [np.asarray(v, dtype=float) for v in start]
    if any(f.shape != (n,) for f in fields):
        raise ValueError(f'start must have fields of shape ({n},), got '
                         f'{[f.shape for f in fields]}')
    if not all(np.all(np.isfinite(f)) for f in fields):
        raise ValueError(f'start must be finite, got {start!r}')
    return params_from_configuration(Configuration(*fields)).astype(float)


# --------------------------------------------------------------------------- cable IK

@dataclass(frozen=True, eq=False)
class _CableSetup:
    """Everything of a cable problem that does not depend on the target."""

    geometry: CableGeometry
    problem: Problem
    straight: Optional[np.ndarray]      # a feasible straight point of the box, if any


def _cable_setup(geometry: CableGeometry, lower, upper, kappa_d_max: float) -> _CableSetup:
    if not isinstance(geometry, CableGeometry):
        raise ValueError(f'geometry must be a CableGeometry, got {type(geometry).__name__}')
    c = geometry.n_cables
    lo = np.asarray(lower, dtype=float)
    hi = np.asarray(upper, dtype=float)
    for name, v in (('lower', lo), ('upper', hi)):
        if v.shape != (c,):
            raise ValueError(f'{name} must have {c} cable lengths (shape ({c},)) [m], got '
                             f'shape {v.shape}')
        if not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise ValueError(f'{name} = {v.tolist()} m is not allowed: every bound must be '
                             'finite and > 0')
    if np.any(lo > hi):
        i = int(np.argmax(lo > hi))
        raise ValueError(f'the box of cable {i + 1} is empty: lower {lo[i]!r} m > upper '
                         f'{hi[i]!r} m')
    if not (isinstance(kappa_d_max, (int, float)) and 0 < kappa_d_max < 1):
        raise ValueError(f'kappa_d_max = {kappa_d_max!r} is not allowed: it must be in (0, 1)')
    n = geometry.n_sections
    d_max = np.maximum.accumulate(geometry.cable_offset[::-1])[::-1]
    section = geometry.cable_section

    def bound_text(i: int, side: str) -> str:
        value = lo[i] if side == 'lower' else hi[i]
        return f'cable {i + 1} (section {section[i] + 1}) at its {side} bound {value:.4f} m'

    def bend_text(k: int) -> str:
        return (f'curvature limit of section {k + 1} (kappa * d = {kappa_d_max:g}: a cable '
                'would cross the backbone)')

    straight = _straight_point(lo, hi, n)

    def sample(rng: np.random.Generator) -> np.ndarray:
        x = rng.uniform(lo, hi)
        if problem.feasible(x) or straight is None:
            return x
        step = x - straight
        return straight + problem.longest_step(straight, step) * (1 - 1e-9) * step

    to_params = cable_matrix_inverse(geometry)
    problem = Problem(n, to_params, cable_matrix(geometry), lo, hi, [0.0] * n,
                      [float(kappa_d_max / d) for d in d_max], LENGTH_FLOOR,
                      # The robot's length: the mean of the last section's cables.
                      float(np.mean(0.5 * (lo + hi)[-3:])), bound_text, bend_text, sample)
    return _CableSetup(geometry, problem, straight)


_LAST_SETUP: List[Tuple[tuple, _CableSetup]] = []


def _cached_setup(geometry: CableGeometry, lower, upper, kappa_d_max: float) -> _CableSetup:
    """Return :func:`_cable_setup`, reusing the last one for the same geometry and box.

    Repeated solves for one robot (the usual case) then skip the matrix inverse and checks.
    The key holds the geometry object itself (it is frozen) and the bounds' values.
    """
    lo = np.asarray(lower, dtype=float)
    hi = np.asarray(upper, dtype=float)
    key = (geometry, lo.shape, lo.tobytes(), hi.shape, hi.tobytes(), kappa_d_max)
    if _LAST_SETUP and _LAST_SETUP[0][0][0] is geometry and _LAST_SETUP[0][0][1:] == key[1:]:
        return _LAST_SETUP[0][1]
    setup = _cable_setup(geometry, lo, hi, kappa_d_max)
    _LAST_SETUP[:] = [(key, setup)]
    return setup


def _straight_point(lo: np.ndarray, hi: np.ndarray, n: int) -> Optional[np.ndarray]:
    """Return cable lengths of a straight robot inside the box, or None if there is none.

    Straight, every cable of section j measures the total length L_j of sections 1..j, which
    must increase by at least LENGTH_FLOOR per section; the middle of each feasible range.
    """
    low = lo.reshape(n, 3).max(axis=1)
    high = hi.reshape(n, 3).min(axis=1)
    total = np.empty(n)
    previous = 0.0
    for j in range(n):
        first = max(low[j], previous + 2 * LENGTH_FLOOR)
        if first > high[j]:
            return None
        # Leave room for the sections above: the middle of what is left.
        total[j] = first + 0.5 * (high[j] - first) / (n - j)
        previous = total[j]
    return np.repeat(total, 3)


def _cable_start(setup: _CableSetup, start_lengths) -> np.ndarray:
    problem = setup.problem
    if start_lengths is None:
        if setup.straight is None:
            raise ValueError('no straight robot fits the cable box: give start_lengths inside '
                             'it (a configuration with l > 0 and kappa d below the limit)')
        return setup.straight.copy()
    q = np.asarray(start_lengths, dtype=float)
    if q.shape != problem.lower.shape:
        raise ValueError(f'start_lengths must have shape {problem.lower.shape} [m], got '
                         f'{q.shape}')
    if not np.all(np.isfinite(q)):
        raise ValueError(f'start_lengths must be finite, got {q.tolist()} m')
    q = np.clip(q, problem.lower, problem.upper)
    if problem.feasible(q):
        return q
    if setup.straight is None:
        raise ValueError(f'start_lengths {q.tolist()} m (clipped to the box) describe no real '
                         'robot (l <= 0 or kappa d above the limit) and no straight robot fits '
                         'the box')
    step = q - setup.straight
    return setup.straight + problem.longest_step(setup.straight, step) * (1 - 1e-9) * step


def solve_cable_ik(geometry: CableGeometry, target_position, lower, upper, orientation=None,
                   start_lengths=None, position_tolerance: float = POSITION_TOLERANCE,
                   orientation_tolerance: float = ORIENTATION_TOLERANCE,
                   kappa_d_max: float = KAPPA_D_MAX, max_iterations: int = 100,
                   max_restarts: int = 10, time_limit: float = 0.1, seed: int = 0) -> IkResult:
    """Find cable lengths inside a box whose tip reaches a target.

    Parameters
    ----------
    geometry : CableGeometry
        Offsets and angles of the cables.
    target_position : array-like, shape (3,) or (4, 4)
        Tip position [m] in the base frame, or a tip transform (then no ``orientation``).
    lower, upper : array-like, shape (n_cables,)
        Per-cable box [m], section-major, 0 < lower <= upper (lower == upper holds a cable).
    orientation : array-like, shape (3, 3) or (4,), optional
        Target tip rotation (matrix, or quaternion x, y, z, w); None: position only.
    start_lengths : array-like, shape (n_cables,), optional
        Starting cable lengths [m], e.g. the current ones for smooth motion; clipped into the
        box, then (if they describe no real robot) moved toward the straight robot until they
        do. Default: a straight robot inside the box.
    position_tolerance, orientation_tolerance : float
        [m] and [rad], > 0.
    kappa_d_max : float
        Largest kappa d of any cable through any section, in (0, 1).
    max_iterations, max_restarts, time_limit, seed
        Iterations per start, restarts, wall-time budget [s], seed of the restarts.

    Returns
    -------
    IkResult
        With ``cable_lengths``; ``limit`` names bound cables as ``'cable i (section k) at its
        lower bound ... m'`` (1-based).

    Raises
    ------
    ValueError
        Bad target or orientation, wrong shapes, an empty or non-positive box, a start that
        cannot be brought into the box, or bad options (the message names the value).
    """
    started = time.perf_counter()
    position, rotation = _target(target_position, orientation)
    _check_solver_options(position_tolerance, orientation_tolerance, max_iterations,
                          max_restarts, time_limit)
    setup = _cached_setup(geometry, lower, upper, kappa_d_max)
    return _solve_cable(setup, position, rotation, start_lengths, position_tolerance,
                        orientation_tolerance, max_iterations, max_restarts, time_limit, seed,
                        started)


def _solve_cable(setup: _CableSetup, position, rotation, start_lengths, tol_p, tol_o,
                 max_iterations, max_restarts, time_limit, seed, started) -> IkResult:
    problem = setup.problem
    x0 = _cable_start(setup, start_lengths)
    if problem.n == 1 and rotation is None:
        theta, phi, length = single_section_arc(position)
        if theta < np.pi:
            x = problem.from_params @ np.array([theta * cos(phi), theta * sin(phi), length])
            if problem.feasible(x):
                point = evaluate(problem, x, position, None)
                if reached(point, tol_p, tol_o, False):
                    return _result(problem, Outcome(point, 0, 0, True), 'closed form',
                                   started, True)
    outcome = solve(problem, x0, position, rotation, tol_p, tol_o, max_iterations,
                    max_restarts, time_limit, seed)
    return _result(problem, outcome, 'levenberg-marquardt', started, True)


def solve_cable_ik_batch(geometry: CableGeometry, target_positions, lower, upper,
                         orientations=None, start_lengths=None, follow: bool = False,
                         **options) -> List[IkResult]:
    """Solve :func:`solve_cable_ik` for many targets (one box, one geometry).

    Parameters
    ----------
    geometry : CableGeometry
    target_positions : array-like, shape (M, 3) or (M, 4, 4)
    lower, upper : array-like, shape (n_cables,)
    orientations : array-like, shape (M, 3, 3) or (M, 4), optional
    start_lengths : array-like, shape (n_cables,) or (M, n_cables), optional
        One start for all, or one per target.
    follow : bool
        Start each target from the previous solution (a path: smooth motion); then
        ``start_lengths`` must be one start (or None) and is used for the first target.
    **options
        The keyword options of :func:`solve_cable_ik`.

    Returns
    -------
    list of IkResult, length M
        In target order. The box and geometry are checked once; each target is solved by
        the same code as :func:`solve_cable_ik` (the iteration is sequential per target:
        its small fixed-size steps run faster in scalar math than in numpy batches).
    """
    targets = np.asarray(target_positions, dtype=float)
    if targets.ndim not in (2, 3) or targets.shape[1:] not in ((3,), (4, 4)):
        raise ValueError(f'target_positions must have shape (M, 3) or (M, 4, 4), got '
                         f'{targets.shape}')
    count = targets.shape[0]
    if orientations is not None:
        orientations = np.asarray(orientations, dtype=float)
        if orientations.shape[0] != count:
            raise ValueError(f'orientations must have one entry per target ({count}), got '
                             f'shape {orientations.shape}')
    starts = None if start_lengths is None else np.asarray(start_lengths, dtype=float)
    per_target = starts is not None and starts.ndim == 2
    if per_target:
        assert starts is not None
        if follow:
            raise ValueError('follow=True takes one start (shape (n_cables,)), not one per '
                             'target')
        if starts.shape[0] != count:
            raise ValueError(f'start_lengths must have shape (n_cables,) or ({count}, '
                             f'n_cables), got {starts.shape}')
    tol_p = options.pop('position_tolerance', POSITION_TOLERANCE)
    tol_o = options.pop('orientation_tolerance', ORIENTATION_TOLERANCE)
    kappa_d_max = options.pop('kappa_d_max', KAPPA_D_MAX)
    max_iterations = options.pop('max_iterations', 100)
    max_restarts = options.pop('max_restarts', 10)
    time_limit = options.pop('time_limit', 0.1)
    seed = options.pop('seed', 0)
    if options:
        raise ValueError(f'unknown options {sorted(options)}')
    _check_solver_options(tol_p, tol_o, max_iterations, max_restarts, time_limit)
    setup = _cable_setup(geometry, lower, upper, kappa_d_max)
    results: List[IkResult] = []
    previous = starts
    for i in range(count):
        started = time.perf_counter()
        try:
            position, rotation = _target(targets[i], None if orientations is None
                                         else orientations[i])
        except ValueError as error:
            raise ValueError(f'target {i}: {error}') from None
        start = starts[i] if per_target and starts is not None else previous
        result = _solve_cable(setup, position, rotation, start, tol_p, tol_o, max_iterations,
                              max_restarts, time_limit, seed, started)
        results.append(result)
        if follow:
            previous = result.cable_lengths
    return results
