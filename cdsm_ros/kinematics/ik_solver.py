"""The bounded Levenberg-Marquardt core of :mod:`~cdsm_ros.kinematics.ik`.

One :class:`Problem` (the solver's variables x in metres, their box, the map to the section
parameters u = (a, b, l) and the convex per-section limits) serves both inverse problems;
:func:`solve` runs the damped, active-set iteration with seeded restarts from a start and
returns the best :class:`Point`; :func:`binding` names the constraints that hold it away
from the target. The method is described in :mod:`~cdsm_ros.kinematics.ik`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from math import atan2, cos, hypot, isfinite, sin, sqrt
import time
from typing import Callable, List, Optional, Sequence, Tuple

import numpy as np

from cdsm_ros.kinematics.jacobians import tip_jacobian_floats


def rotation_log(m: Sequence[float]) -> Tuple[float, float, float, float]:
    """Return the rotation vector (x, y, z) [rad] and angle of a row-major 3x3 rotation.

    Through a quaternion (Shepperd's pivot): accurate at every angle, 180 degrees included.
    """
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m
    trace = m00 + m11 + m22
    if trace >= max(m00, m11, m22):
        w4 = 2.0 * sqrt(max(1.0 + trace, 0.0))
        x, y, z, w = (m21 - m12) / w4, (m02 - m20) / w4, (m10 - m01) / w4, 0.25 * w4
    elif m00 >= m11 and m00 >= m22:
        x4 = 2.0 * sqrt(max(1.0 + m00 - m11 - m22, 0.0))
        x, y, z, w = 0.25 * x4, (m01 + m10) / x4, (m02 + m20) / x4, (m21 - m12) / x4
    elif m11 >= m22:
        y4 = 2.0 * sqrt(max(1.0 + m11 - m00 - m22, 0.0))
        x, y, z, w = (m01 + m10) / y4, 0.25 * y4, (m12 + m21) / y4, (m02 - m20) / y4
    else:
        z4 = 2.0 * sqrt(max(1.0 + m22 - m00 - m11, 0.0))
        x, y, z, w = (m02 + m20) / z4, (m12 + m21) / z4, 0.25 * z4, (m10 - m01) / z4
    if w < 0:
        x, y, z, w = -x, -y, -z, -w
    s = sqrt(x * x + y * y + z * z)
    angle = 2.0 * atan2(s, w)
    scale = angle / s if s > 1e-12 else 2.0 / w
    return x * scale, y * scale, z * scale, angle


# --------------------------------------------------------------------------- the problem

@dataclass(eq=False)
class Problem:
    """A bounded least-squares problem in the solver's variables x (all in metres).

    ``u = to_params @ x``; box ``lower <= x <= upper``; per section k the convex constraints
    ``hypot(a_k, b_k) <= bend_offset[k] + bend_slope[k] l_k`` and ``l_k >= length_floor``.
    """

    n: int
    to_params: np.ndarray
    from_params: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    bend_offset: List[float]
    bend_slope: List[float]
    length_floor: float
    weight: float
    describe_bound: Callable[[int, str], str]
    describe_bend: Callable[[int], str]
    sample: Callable[[np.random.Generator], np.ndarray]
    fixed: np.ndarray = field(init=False)
    any_fixed: bool = field(init=False)

    def __post_init__(self) -> None:
        self.fixed = self.lower >= self.upper
        self.any_fixed = bool(self.fixed.any())

    def params(self, x: np.ndarray) -> List[float]:
        return (self.to_params @ x).tolist()

    def violation(self, u: Sequence[float]) -> float:
        """Return the largest violation of the section constraints (<= 0: feasible)."""
        worst = -np.inf
        for k in range(self.n):
            a, b, length = u[3 * k], u[3 * k + 1], u[3 * k + 2]
            worst = max(worst, hypot(a, b) - self.bend_offset[k] - self.bend_slope[k] * length,
                        self.length_floor - length)
        return float(worst)

    def feasible(self, x: np.ndarray) -> bool:
        return bool(np.all(x >= self.lower) and np.all(x <= self.upper)
                    and self.violation(self.params(x)) <= 0)

    def pull_in(self, x: np.ndarray) -> np.ndarray:
        """Scale violating bends back onto their constraint (x may then leave the box)."""
        u = self.to_params @ x
        for k in range(self.n):
            a, b, length = u[3 * k:3 * k + 3]
            limit = self.bend_offset[k] + self.bend_slope[k] * length
            theta = hypot(a, b)
            if theta > limit and length >= self.length_floor:
                u[3 * k:3 * k + 2] *= max(limit, 0.0) / theta * (1.0 - 1e-12)
        return self.from_params @ u

    def longest_step(self, x: np.ndarray, step: np.ndarray) -> float:
        """Return the largest t in [0, 1] with x + t step satisfying the section constraints.

        Exact (each constraint is a quadratic or linear inequality along the segment).
        """
        u0, du = self.to_params @ x, self.to_params @ step
        best = 1.0
        for k in range(self.n):
            a, b, length = u0[3 * k:3 * k + 3]
            da, db, dl = du[3 * k:3 * k + 3]
            if dl < 0:
                best = min(best, max((length - self.length_floor) / -dl, 0.0))
            c, r0 = self.bend_slope[k], self.bend_offset[k] + self.bend_slope[k] * length
            qa = da * da + db * db - c * c * dl * dl
            qb = 2.0 * (a * da + b * db - c * dl * r0)
            qc = a * a + b * b - r0 * r0
            if c > 0 and dl < 0:        # the radius must also stay >= 0
                best = min(best, max(r0 / (-c * dl), 0.0))
            if qc > 0:
                return 0.0
            roots = _positive_roots(qa, qb, qc)
            if roots:
                best = min(best, roots[0])
        return max(best, 0.0)


def _positive_roots(qa: float, qb: float, qc: float) -> List[float]:
    """Positive roots of qa t^2 + qb t + qc where the quadratic becomes positive."""
    if abs(qa) < 1e-300:
        return [-qc / qb] if qb > 0 else []
    disc = qb * qb - 4.0 * qa * qc
    if disc < 0:
        return []
    root = sqrt(disc)
    # Stable roots; the one where the value turns positive after t = 0 (qc <= 0).
    q = -0.5 * (qb + (root if qb >= 0 else -root))
    ts = sorted(t for t in ((q / qa) if qa else np.inf, (qc / q) if q else np.inf)
                if t > 0 and isfinite(t))
    for t in ts:
        if 2.0 * qa * t + qb > 0:
            return [t]
    return []


#: Initial damping relative to the largest diagonal entry of J^T J (Nielsen's tau).
_LAMBDA_START = 1e-3
#: Identity matrices by size (np.eye costs more than the small solves it feeds).
EYES = [np.eye(m) for m in range(64)]


@dataclass
class Point:
    x: np.ndarray
    rot: List[float]
    pos: List[float]
    r: np.ndarray
    jac: np.ndarray
    cost: float
    position_residual: float
    orientation_residual: float


def evaluate(problem: Problem, x: np.ndarray, target: np.ndarray,
             target_rot: Optional[Tuple[float, ...]]) -> Point:
    """Return the tip, residual, Jacobian and cost at x (a position target: target_rot None)."""
    rot, pos, rows = tip_jacobian_floats(problem.params(x))
    dp = [pos[0] - target[0], pos[1] - target[1], pos[2] - target[2]]
    position_residual = sqrt(dp[0] * dp[0] + dp[1] * dp[1] + dp[2] * dp[2])
    if target_rot is None:
        jac = np.array(rows[:3]) @ problem.to_params
        r = np.array(dp)
        return Point(x, rot, pos, r, jac, 0.5 * position_residual ** 2, position_residual,
                     float('nan'))
    t = target_rot
    # E = R R_t^T, row-major (target_rot is a tuple of 9 floats, row-major).
    e = [rot[i] * t[j] + rot[i + 1] * t[j + 1] + rot[i + 2] * t[j + 2]
         for i in (0, 3, 6) for j in (0, 3, 6)]
    ex, ey, ez, angle = rotation_log(e)
    w = problem.weight
    r = np.array(dp + [w * ex, w * ey, w * ez])
    ang = rows[3:]
    if angle > 1e-8:
        # d log(E) = J_l^-1(e) omega, J_l^-1 = I - K / 2 + c K^2 (K = [e]_x): the inverse left
        # Jacobian of the rotation error, applied in floats (3 x 3n: cheaper than numpy).
        if angle < 1e-2:    # the series: the closed form cancels
            c = 1.0 / 12.0 + angle * angle / 720.0
        elif angle < 3.0:
            c = (1.0 - angle * sin(angle) / (2.0 * (1.0 - cos(angle)))) / angle ** 2
        else:   # near pi the factor grows without bound: keep the first-order part
            c = 0.0
        xx, yy, zz = ex * ex, ey * ey, ez * ez
        m00, m11, m22 = 1.0 - c * (yy + zz), 1.0 - c * (xx + zz), 1.0 - c * (xx + yy)
        m01, m10 = 0.5 * ez + c * ex * ey, -0.5 * ez + c * ex * ey
        m02, m20 = -0.5 * ey + c * ex * ez, 0.5 * ey + c * ex * ez
        m12, m21 = 0.5 * ex + c * ey * ez, -0.5 * ex + c * ey * ez
        wx, wy, wz = ang
        ang = [[w * (m00 * a + m01 * b + m02 * d) for a, b, d in zip(wx, wy, wz)],
               [w * (m10 * a + m11 * b + m12 * d) for a, b, d in zip(wx, wy, wz)],
               [w * (m20 * a + m21 * b + m22 * d) for a, b, d in zip(wx, wy, wz)]]
    else:
        ang = [[w * v for v in row] for row in ang]
    jac = np.array(rows[:3] + ang) @ problem.to_params
    cost = 0.5 * float(r @ r)
    return Point(x, rot, pos, r, jac, cost, position_residual, angle)


def reached(point: Point, tol_p: float, tol_o: float, pose: bool) -> bool:
    return point.position_residual <= tol_p and (not pose or point.orientation_residual <= tol_o)


@dataclass
class Outcome:
    point: Point
    iterations: int
    restarts: int
    reached: bool


def solve(problem: Problem, x0: np.ndarray, target: np.ndarray,
          target_rot: Optional[Tuple[float, ...]], tol_p: float, tol_o: float,
          max_iterations: int, max_restarts: int, time_limit: float, seed: int) -> Outcome:
    """Run bounded Levenberg-Marquardt from x0 (feasible), with restarts; return the best."""
    deadline = time.perf_counter() + time_limit
    pose = target_rot is not None
    rng: Optional[np.random.Generator] = None
    best: Optional[Point] = None
    iterations = 0
    restarts = 0
    x = x0
    tiny = 1e-12 * np.maximum(np.abs(x0), 1e-3)
    while True:
        point = evaluate(problem, x, target, target_rot)
        if best is None or point.cost < best.cost:
            best = point
        if reached(point, tol_p, tol_o, pose):
            return Outcome(point, iterations, restarts, True)
        point, used, done = _descend(problem, point, target, target_rot, tol_p, tol_o, pose,
                                     max_iterations, deadline, tiny)
        iterations += used
        if point.cost < best.cost:
            best = point
        if done:
            return Outcome(point, iterations, restarts, True)
        if restarts >= max_restarts or time.perf_counter() > deadline:
            return Outcome(best, iterations, restarts, False)
        restarts += 1
        if rng is None:
            rng = np.random.default_rng(seed)
        x = problem.sample(rng)


def _descend(problem: Problem, point: Point, target, target_rot, tol_p, tol_o, pose,
             max_iterations: int, deadline: float, tiny: np.ndarray
             ) -> Tuple[Point, int, bool]:
    """Levenberg-Marquardt iterations from a feasible point until reached or stalled."""
    lower, upper = problem.lower, problem.upper
    lower_in, upper_in = lower + tiny, upper - tiny
    m = point.r.size
    eye_m = EYES[m]
    jtj_diag = np.einsum('ij,ij->j', point.jac, point.jac)
    lam = _LAMBDA_START * max(float(jtj_diag.max()), 1e-12)
    nu = 2.0
    stalls = 0
    for it in range(1, max_iterations + 1):
        x, jac, r = point.x, point.jac, point.r
        if not problem.any_fixed and float((x - lower_in).min()) > 0 \
                and float((upper_in - x).min()) > 0:
            # Inside the box (the usual case): every variable is free.
            if x.size >= m:
                step = -jac.T @ np.linalg.solve(jac @ jac.T + lam * eye_m, r)
            else:
                step = -np.linalg.solve(jac.T @ jac + lam * EYES[x.size], jac.T @ r)
        else:
            grad = jac.T @ r
            held = problem.fixed | ((x <= lower + tiny) & (grad > 0)) | \
                ((x >= upper - tiny) & (grad < 0))
            free = ~held
            jf = jac[:, free]
            if jf.shape[1] >= m:
                step_f = -jf.T @ np.linalg.solve(jf @ jf.T + lam * eye_m, r)
            else:
                step_f = -np.linalg.solve(jf.T @ jf + lam * EYES[jf.shape[1]], jf.T @ r)
            step = np.zeros_like(x)
            step[free] = step_f
        cand = np.clip(x + step, lower, upper)
        u = problem.params(cand)
        if problem.violation(u) > 0:
            pulled = problem.pull_in(cand)
            if np.all(pulled >= lower) and np.all(pulled <= upper) \
                    and problem.violation(problem.params(pulled)) <= 0:
                cand = pulled
            else:
                cand = x + problem.longest_step(x, cand - x) * (1.0 - 1e-9) * (cand - x)
        taken = cand - x
        if not float((np.abs(taken) - tiny).max()) > 0:
            stalls += 1
            lam *= nu
            nu *= 2.0
            if stalls > 3 or lam > 1e20:
                return point, it, False
            continue
        new = evaluate(problem, cand, target, target_rot)
        model = r + jac @ taken
        predicted = point.cost - 0.5 * float(model @ model)
        actual = point.cost - new.cost
        if actual > 0 and predicted > 0:
            rho = actual / predicted
            lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
            # A step that gains almost nothing relative to the cost is a stall.
            stalls = stalls + 1 if actual < 1e-12 * point.cost else 0
            point = new
            if reached(point, tol_p, tol_o, pose):
                return point, it, True
            if stalls > 3:
                return point, it, False
        else:
            lam *= nu
            nu *= 2.0
            stalls += 1 if lam > 1e10 else 0
            if lam > 1e20 or stalls > 3:
                return point, it, False
        if time.perf_counter() > deadline:
            return point, it, False
    return point, max_iterations, False


def binding(problem: Problem, point: Point) -> Tuple[str, Tuple[int, ...]]:
    """Name the constraints that hold the returned point away from the target.

    Returns
    -------
    sentence : str
        Every binding constraint, strongest first (or that none binds: a local minimum).
    bound : tuple of int
        Indices into ``point.x`` of the variables held at a box bound or fixed, in the
        sentence's order (the bend limits, on several variables, are named only).
    """
    x, grad = point.x, point.jac.T @ point.r
    scale = 1e-6 * float(np.linalg.norm(grad)) + 1e-300
    near = 1e-9 * np.maximum(np.abs(x), 1e-3)
    parts: List[Tuple[float, str, int]] = []
    for i in range(x.size):
        if problem.fixed[i]:
            if abs(grad[i]) > scale:
                parts.append((abs(grad[i]), problem.describe_bound(i, 'fixed'), i))
        elif x[i] <= problem.lower[i] + near[i] and grad[i] > scale:
            parts.append((grad[i], problem.describe_bound(i, 'lower'), i))
        elif x[i] >= problem.upper[i] - near[i] and grad[i] < -scale:
            parts.append((-grad[i], problem.describe_bound(i, 'upper'), i))
    u = problem.params(x)
    for k in range(problem.n):
        a, b, length = u[3 * k:3 * k + 3]
        theta = hypot(a, b)
        limit = problem.bend_offset[k] + problem.bend_slope[k] * length
        if theta > 0 and theta >= limit - 1e-9 * max(limit, 1e-3):
            normal_u = np.zeros(3 * problem.n)
            normal_u[3 * k:3 * k + 3] = (a / theta, b / theta, -problem.bend_slope[k])
            normal = problem.to_params.T @ normal_u
            push = -float(grad @ normal) / (float(np.linalg.norm(normal)) + 1e-300)
            if push > scale:
                parts.append((push, problem.describe_bend(k), -1))
    if not parts:
        return ('no limit binds at the returned point: the solver stopped at a local minimum '
                'of the residual (try another start)', ())
    parts.sort(key=lambda p: -p[0])
    return '; '.join(p[1] for p in parts), tuple(p[2] for p in parts if p[2] >= 0)
