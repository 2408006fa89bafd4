"""Benchmark the inverse kinematics against a plain damped-least-squares loop (same run).

Random reachable pose targets (the tip of random cable lengths inside the box) for 2- and
3-section robots of paper-like geometry (d = 0.02 m, sections of 0.08 m, every cable in a box
of +-10 mm around its straight length), solved by
:func:`cdsm_ros.kinematics.ik.solve_cable_ik` from two kinds of start: uniform random in the
box, and the target's own lengths perturbed by N(0, 1 mm) (clipped into the box: the smooth
motion case). Reported per case: success rate at 1e-6 m / 1e-6 rad, median and p90 wall time
per solve (one core, one solve at a time), median and p90 iterations.

The baseline, written here: damped least squares ``x -= J^T (J J^T + mu^2 I)^-1 r`` with a
fixed mu, the Jacobian by central differences of the vectorised forward model (one batched
call per iteration), the step clipped into the box, the same residual and tolerances, at most
200 iterations. ``speedup`` is its median time over ours (measured on the same targets and
starts, interleaved).

Goals (issue 13): success 100 %, median < 1 ms (2 sections), < 3 ms (3 sections); a
``goal_met`` flag per case says whether the numbers meet them (the time goals are absolute, so
they depend on this machine; the ratio does not).

Run: ``.venv/bin/python bench/bench_ik.py [--targets N] [--quick]``. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from typing import Dict, List

import numpy as np

from cdsm_ros.kinematics.cables import CableGeometry
from cdsm_ros.kinematics.ik import solve_cable_ik
from cdsm_ros.kinematics.jacobians import cable_matrix_inverse, tip_transform

SECTION = 0.08
OFFSET = 0.02
HALF_BOX = 0.010
TOL = 1e-6
#: The issue's median-time goals [s] per section count.
GOAL_MEDIAN_S = {2: 1e-3, 3: 3e-3}


def _box(n: int):
    straight = np.repeat(SECTION * np.arange(1, n + 1), 3)
    return straight - HALF_BOX, straight + HALF_BOX


def _rotvec(m: np.ndarray) -> np.ndarray:
    """Rotation vector of a rotation matrix (angles below pi)."""
    angle = np.arccos(np.clip((np.trace(m) - 1.0) / 2.0, -1.0, 1.0))
    axis = np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])
    return axis * (0.5 if angle < 1e-8 else angle / (2.0 * np.sin(angle)))


def baseline_dls(geometry: CableGeometry, target: np.ndarray, lower, upper, start,
                 mu: float = 1e-4, step: float = 1e-7, max_iterations: int = 200):
    """Plain DLS with central-difference Jacobians; return (reached, iterations)."""
    inverse = cable_matrix_inverse(geometry)
    weight = float(np.mean(0.5 * (lower + upper)[-3:]))
    n = start.size
    offsets = np.vstack([np.zeros(n), step * np.eye(n), -step * np.eye(n)])
    x = start.copy()
    for it in range(max_iterations + 1):
        tips = tip_transform((x + offsets) @ inverse.T)           # (1 + 2n, 4, 4)
        residuals = np.array([np.r_[t[:3, 3] - target[:3, 3],
                                    weight * _rotvec(t[:3, :3] @ target[:3, :3].T)]
                              for t in tips])
        r = residuals[0]
        if np.linalg.norm(r[:3]) <= TOL and np.linalg.norm(r[3:]) / weight <= TOL:
            return True, it
        if it == max_iterations:
            break
        jac = ((residuals[1:n + 1] - residuals[n + 1:]) / (2 * step)).T      # (6, n)
        x = np.clip(x - jac.T @ np.linalg.solve(jac @ jac.T + mu * mu * np.eye(6), r),
                    lower, upper)
    return False, max_iterations


def _summary(times: List[float], iterations: List[int], ok: List[bool]) -> Dict[str, float]:
    return {'success_rate': sum(ok) / len(ok), 'failures': len(ok) - sum(ok),
            'median_s': statistics.median(times), 'p90_s': float(np.percentile(times, 90)),
            'iterations_median': statistics.median(iterations),
            'iterations_p90': float(np.percentile(iterations, 90))}


def run_case(n: int, starts: str, targets: int, baseline_targets: int, seed: int) -> dict:
    """Solve ``targets`` pose targets of an n-section robot; the baseline on the first few."""
    geometry = CableGeometry.uniform(n, OFFSET)
    lower, upper = _box(n)
    inverse = cable_matrix_inverse(geometry)
    rng = np.random.default_rng(seed)
    goal_q = rng.uniform(lower, upper, (targets, 3 * n))
    poses = tip_transform(goal_q @ inverse.T)
    if starts == 'uniform':
        start_q = rng.uniform(lower, upper, (targets, 3 * n))
    else:
        start_q = np.clip(goal_q + rng.normal(0.0, 1e-3, goal_q.shape), lower, upper)
    solve_cable_ik(geometry, poses[0], lower, upper, start_lengths=start_q[0])     # warm
    ours: Dict[str, list] = {'t': [], 'it': [], 'ok': []}
    base: Dict[str, list] = {'t': [], 'it': [], 'ok': []}
    for i in range(targets):
        begin = time.perf_counter()
        result = solve_cable_ik(geometry, poses[i], lower, upper, start_lengths=start_q[i])
        ours['t'].append(time.perf_counter() - begin)
        ours['it'].append(result.iterations)
        ours['ok'].append(bool(result.reachable and result.position_residual <= TOL
                               and result.orientation_residual <= TOL))
        if i < baseline_targets:           # interleaved: the same load for both
            begin = time.perf_counter()
            reached, used = baseline_dls(geometry, poses[i], lower, upper, start_q[i])
            base['t'].append(time.perf_counter() - begin)
            base['it'].append(used)
            base['ok'].append(reached)
    mine = _summary(ours['t'], ours['it'], ours['ok'])
    theirs = _summary(base['t'], base['it'], base['ok'])
    mine_same = statistics.median(ours['t'][:baseline_targets])
    goal = GOAL_MEDIAN_S[n]
    return {
        'sections': n, 'starts': starts, 'targets': targets, 'ik': mine,
        'baseline_dls_fd': dict(theirs, targets=baseline_targets),
        'speedup': theirs['median_s'] / mine_same,
        'goal': f'success 100 %, median < {goal * 1e3:g} ms',
        'goal_met': bool(mine['success_rate'] == 1.0 and mine['median_s'] < goal),
    }


def main(argv=None) -> dict:
    """Run the benchmark and print the JSON result."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--targets', type=int, default=1000)
    parser.add_argument('--baseline-targets', type=int, default=100)
    parser.add_argument('--quick', action='store_true', help='100 targets, 20 for the baseline')
    args = parser.parse_args(argv)
    targets, baseline = (100, 20) if args.quick else (args.targets, args.baseline_targets)
    cases = [run_case(n, starts, targets, min(baseline, targets), seed=10 * n + i)
             for n in (2, 3) for i, starts in enumerate(('uniform', 'perturbed'))]
    result = {'geometry': f'CableGeometry.uniform(n, {OFFSET}), sections {SECTION} m, box '
                          f'+-{HALF_BOX * 1e3:g} mm around the straight lengths',
              'tolerances': f'{TOL:g} m, {TOL:g} rad', 'cases': cases,
              'goal_met': all(c['goal_met'] for c in cases)}
    print(json.dumps(result, indent=2))
    for case in cases:
        if not case['goal_met']:
            print(f'bench_ik: goal missed for {case["sections"]} sections, {case["starts"]} '
                  f'starts: success {case["ik"]["success_rate"]:.3%}, median '
                  f'{case["ik"]["median_s"] * 1e3:.3f} ms ({case["goal"]})', file=sys.stderr)
    return result


if __name__ == '__main__':
    main()
