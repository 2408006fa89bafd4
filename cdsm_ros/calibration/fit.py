"""The fit: bounded nonlinear least squares of the tip residual, and what it can tell.

Residual: per sample, model tip minus tracked tip in the tracker frame [m] (3 rows), and,
with ``orientation_weight`` w > 0 [m/rad], w times the rotation vector of
``R_model R_measured^T`` (3 rows more: a tracker whose tip frame is the model's tip frame).
Solver: :func:`scipy.optimize.least_squares` (trust region reflective, bounds of
:mod:`~cdsm_ros.calibration.model`, the analytic Jacobian, ``x_scale='jac'``).

Identifiability
---------------
- rest_length and zero_angle of one motor enter only through ``rest + s r zero`` (the
  motor angle is measured): fitting both is refused. A direct cable-length reference
  (a homing against a stop at a known length) would separate them.
- A common rotation of a section's cables and the tracker's rotation about the base z axis
  move the tip positions alike: with base_to_tracker fitted, the cable rotation needs the
  orientation residual (``orientation_weight``), or a tracker pose taken from the params.
- Any other combination the trial does not excite (too few holds, a plane never visited) is
  found before the fit from the singular values of the column-normalised Jacobian at the
  start (below :data:`RANK_TOLERANCE` of the largest: refused, naming the combination), and
  after it from the correlations (above :data:`CORRELATION_WARN`: reported, with the trial
  that would separate the pair).

Statistics at the solution x: ``sigma^2 = |r|^2 / (rows - P)``, covariance
``sigma^2 (J^T J)^-1``, standard errors its diagonal's square roots, correlations
``cov_ij / (se_i se_j)``.

"Before" is the configured robot; where base_to_tracker is fitted, seen through the best
rigid transform of its tips onto the tracked ones (Kabsch; the start of the fit), so that the
residual before measures the model, not the unknown tracker mount.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import time
from typing import Any, Dict, List, Mapping, Sequence, Tuple, Union

import numpy as np

from cdsm_ros.calibration.model import best_rigid_transform, CalibrationModel, Configured
from cdsm_ros.calibration.model import DEFAULT_FIT, Parameter, parameters, parse_fit
from cdsm_ros.calibration.model import quaternions_to_matrices, rotation_vector
from cdsm_ros.calibration.samples import CalibrationError, Samples

#: Singular values of the column-normalised Jacobian below this fraction of the largest
#: are a combination of parameters the trial does not determine.
RANK_TOLERANCE = 1e-6
#: |correlation| above which a pair is reported as poorly separated by the trial.
CORRELATION_WARN = 0.95


@dataclass
class Residuals:
    """Tip position errors |model - measured| [m] of one parameter set.

    ``rms`` is the root mean square of the coordinates (comparable with a tracker's noise
    per coordinate), ``rms_distance`` and ``max_distance`` of the 3D distances,
    ``per_hold`` the RMS distance per hold.
    """

    rms: float
    rms_distance: float
    max_distance: float
    per_hold: List[float]
    orientation_rms: float

    @classmethod
    def of(cls, error: np.ndarray, orientation: np.ndarray, hold: np.ndarray,
           n_holds: int) -> 'Residuals':
        """Build from errors (N, 3) [m], orientation errors (N, 3) [rad] and hold indices."""
        dist = np.linalg.norm(error, axis=1)
        per = [float(np.sqrt(np.mean(dist[hold == k] ** 2))) if np.any(hold == k) else
               float('nan') for k in range(n_holds)]
        return cls(float(np.sqrt(np.mean(error ** 2))), float(np.sqrt(np.mean(dist ** 2))),
                   float(dist.max()), per, float(np.sqrt(np.mean(orientation ** 2))))

    def as_dict(self) -> Dict[str, Any]:
        """JSON form, in metres and radians."""
        return {'rms_m': self.rms, 'rms_distance_m': self.rms_distance,
                'max_distance_m': self.max_distance, 'per_hold_rms_distance_m': self.per_hold,
                'orientation_rms_rad': self.orientation_rms}


@dataclass
class Calibration:
    """The result of :func:`calibrate`.

    Attributes
    ----------
    parameters : list of Parameter
        The fitted parameters.
    values, standard_errors : numpy.ndarray, shape (P,)
        Fitted values and their standard errors (the parameters' units).
    correlation : numpy.ndarray, shape (P, P)
    before, after : Residuals
    params : dict
        The fitted flat parameters (robot.*, actuation.*, tracker.base_to_tracker) with
        every other value of the configured ones unchanged.
    warnings : list of str
        Poorly separated pairs, parameters at a bound, and what trial would help.
    """

    parameters: List[Parameter]
    values: np.ndarray
    standard_errors: np.ndarray
    correlation: np.ndarray
    before: Residuals
    after: Residuals
    params: Dict[str, Any]
    sigma: float
    samples: Samples
    model_before: np.ndarray
    model_after: np.ndarray
    warnings: List[str] = field(default_factory=list)
    solver: Dict[str, Any] = field(default_factory=dict)

    def summary(self) -> Dict[str, Any]:
        """JSON summary: parameters with standard errors, residuals, warnings, notes."""
        return {
            'bag': self.samples.bag, 'samples': len(self.samples),
            'holds': len(self.samples.windows), 'times_from': self.samples.time_source,
            'notes': list(self.samples.notes),
            'parameters': [{'name': p.name, 'unit': p.unit, 'start': p.initial,
                            'fitted': float(v), 'standard_error': float(s)}
                           for p, v, s in zip(self.parameters, self.values,
                                              self.standard_errors)],
            'sigma_m': self.sigma,
            'residual_before': self.before.as_dict(), 'residual_after': self.after.as_dict(),
            'correlations_above': {
                f'{a.name} ~ {b.name}': float(self.correlation[i, j])
                for i, a in enumerate(self.parameters) for j, b in enumerate(self.parameters)
                if j > i and abs(self.correlation[i, j]) > CORRELATION_WARN},
            'warnings': list(self.warnings), 'solver': dict(self.solver),
            'params': {k: v for k, v in self.params.items() if k in _WRITTEN},
        }


#: The flat parameters a calibration changes (and writes).
_WRITTEN = ('robot.cable_offset', 'robot.cable_angles', 'actuation.rest_length',
            'actuation.spool_radius', 'actuation.zero_angle', 'tracker.base_to_tracker')


def _refuse_pairs(chosen: Sequence[Tuple[str, int]], configured: Configured,
                  orientation: bool) -> None:
    names = configured.motor_names
    both = sorted({i for g, i in chosen if g == 'rest_length'}
                  & {i for g, i in chosen if g == 'zero_angle'})
    if both:
        motors = ', '.join(names[i] for i in both)
        raise CalibrationError(
            f'--fit has rest_length and zero_angle of {motors}: with the motor angles '
            'measured, L = rest - s r (angle - zero) depends on them only through '
            'rest + s r zero, so no trial of motor angles and tip poses can separate them '
            '(a perfectly correlated pair). Fit one (the other keeps its configured value; '
            'rest_length is the usual choice), or measure a cable length directly (a '
            'homing against a stop at a known length) and set the other from it')
    rot = {i for g, i in chosen if g == 'cable_rotation'}
    each = {i // 3 for g, i in chosen if g == 'cable_angles'}
    if rot & each:
        raise CalibrationError(
            f'--fit has cable_rotation and cable_angles of section(s) '
            f'{sorted(k + 1 for k in rot & each)}: the rotation is the common part of the '
            'three angles (a perfectly correlated set): fit one or the other')
    tracker_rz = any(g == 'base_to_tracker' and i >= 3 for g, i in chosen)
    if (rot or each) and tracker_rz and not orientation:
        raise CalibrationError(
            '--fit has cable_rotation/cable_angles and the rotation of base_to_tracker with '
            'tip positions only: a rotation of the cables and a rotation of the tracker about '
            'the base z axis move the tip alike (positions alone cannot tell them apart). '
            'Add the orientation (--orientation-weight, a tracker whose tip frame is the '
            "model's), or take base_to_tracker from --params (a measured tracker mount) and "
            'leave it out of --fit')


def _pair_hint(a: Parameter, b: Parameter) -> str:
    groups = {a.group, b.group}
    if groups == {'cable_offset', 'spool_radius'} or groups == {'cable_offset'} \
            or groups == {'spool_radius'}:
        return ('the bend follows r / d: a trial that also changes the arc length (bends at '
                'several arc_length, as config/trials/calibration.yaml) separates them')
    lengths = {'rest_length', 'spool_radius', 'cable_offset'}
    if 'base_to_tracker' in groups and groups & lengths:
        return ('a tracker offset and a longer or shorter robot move the tip alike near '
                'straight: larger bends in several planes separate them')
    if 'base_to_tracker' in groups and groups & {'cable_rotation', 'cable_angles'}:
        return ('separable only through the orientation (--orientation-weight) or a '
                'measured tracker mount')
    return ('a trial with more bend angles, bending planes and arc lengths '
            '(config/trials/calibration.yaml) separates them')


def _residual_parts(model: CalibrationModel, x: np.ndarray, samples: Samples,
                    measured_rot: np.ndarray, jacobian: bool):
    pred = model.predict(x, samples.angles, jacobian)
    error = pred.position - samples.positions
    orientation = rotation_vector(pred.rotation @ np.swapaxes(measured_rot, -1, -2))
    return pred, error, orientation


def calibrate(samples: Samples, params: Mapping[str, Any],
              fit: Union[str, Sequence[str]] = DEFAULT_FIT,
              orientation_weight: float = 0.0) -> Calibration:
    """Fit the chosen parameters to the samples.

    Parameters
    ----------
    samples : Samples
        From :func:`~cdsm_ros.calibration.samples.read_samples`.
    params : mapping
        Flat configured parameters (robot.*, actuation.*, tracker.base_to_tracker).
    fit : str or sequence of str
        ``--fit``: groups of :data:`~cdsm_ros.calibration.model.GROUPS`, ``NAME[i]``.
    orientation_weight : float
        Weight of the orientation residual [m/rad], >= 0 (0: positions only).

    Raises
    ------
    CalibrationError
        A pair that cannot be separated, too few samples or holds, a combination the trial
        does not determine, or a fit that does not improve the residual.
    """
    if not (np.isfinite(orientation_weight) and orientation_weight >= 0):
        raise CalibrationError(f'--orientation-weight {orientation_weight!r} is not allowed: '
                               'it must be >= 0 m/rad')
    configured = Configured.from_params(params)
    text = fit if isinstance(fit, str) else ','.join(fit)
    chosen = parse_fit(text, configured)
    _refuse_pairs(chosen, configured, orientation_weight > 0)
    n_par = len(chosen)
    rows_per = 6 if orientation_weight > 0 else 3
    n_holds = len(samples.windows)
    if rows_per * n_holds < n_par:
        raise CalibrationError(
            f'bag {samples.bag} is too short to identify {n_par} parameters: its '
            f'{n_holds} hold(s) give at most {rows_per * n_holds} independent equations '
            f'({rows_per} per pose held); record a longer trial '
            '(config/trials/calibration.yaml) or fit fewer parameters (--fit)')
    measured_rot = quaternions_to_matrices(samples.quaternions)
    if any(group == 'base_to_tracker' for group, _ in chosen):
        # Start (and "before"): the best rigid transform of the configured tips.
        base_model = CalibrationModel(replace(configured, base_to_tracker=np.eye(4)), [])
        tips = base_model.predict(np.zeros(0), samples.angles, jacobian=False).position
        configured = replace(configured,
                             base_to_tracker=best_rigid_transform(tips, samples.positions))
    fitted = parameters(chosen, configured)
    model = CalibrationModel(configured, fitted)
    x0 = model.x0
    weight = float(orientation_weight)

    def fun(x):
        _, error, orientation = _residual_parts(model, x, samples, measured_rot, False)
        parts = [error.reshape(-1)]
        if weight > 0:
            parts.append(weight * orientation.reshape(-1))
        return np.concatenate(parts)

    def jac(x):
        pred = model.predict(x, samples.angles, True)
        parts = [pred.d_position.reshape(-1, n_par)]
        if weight > 0:
            parts.append(weight * pred.d_angle.reshape(-1, n_par))
        return np.concatenate(parts)

    j0 = jac(x0)
    _check_rank(j0, fitted, samples)
    from scipy.optimize import least_squares
    lower, upper = model.bounds
    started = time.perf_counter()
    result = least_squares(fun, x0, jac=jac, bounds=(lower, upper), method='trf',
                           x_scale='jac', ftol=1e-12, xtol=1e-12, gtol=1e-12, max_nfev=200)
    elapsed = time.perf_counter() - started
    x = result.x
    j = result.jac
    residual = result.fun
    dof = residual.size - n_par
    sigma2 = float(residual @ residual) / dof if dof > 0 else float('nan')
    cov = sigma2 * np.linalg.pinv(j.T @ j)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    corr = cov / np.outer(np.where(se > 0, se, 1.0), np.where(se > 0, se, 1.0))
    pred0, err0, ori0 = _residual_parts(model, x0, samples, measured_rot, False)
    pred1, err1, ori1 = _residual_parts(model, x, samples, measured_rot, False)
    before = Residuals.of(err0, ori0, samples.hold, n_holds)
    after = Residuals.of(err1, ori1, samples.hold, n_holds)
    cost0 = float(fun(x0) @ fun(x0))
    if not 2 * result.cost < cost0:
        raise CalibrationError(
            f'the fit does not improve the residual (RMS {before.rms * 1e3:.4g} mm before, '
            f'{after.rms * 1e3:.4g} mm after; solver: {result.message}): nothing written')
    warnings = []
    for i, a in enumerate(fitted):
        for k in range(i + 1, n_par):
            if abs(corr[i, k]) > CORRELATION_WARN:
                b = fitted[k]
                warnings.append(f'{a.name} and {b.name} are correlated {corr[i, k]:+.3f} in '
                                f'this trial: {_pair_hint(a, b)}')
        span = a.upper - a.lower
        if np.isfinite(span) and min(x[i] - a.lower, a.upper - x[i]) < 1e-6 * span:
            warnings.append(f'{a.name} = {x[i]:.6g} {a.unit} is at its bound [{a.lower:.6g}, '
                            f'{a.upper:.6g}]: the configured value is far off, or the trial '
                            'cannot decide it')
    values = model.values(x)
    out = dict(params)
    out['robot.cable_offset'] = [float(v) for v in values['offset']]
    out['robot.cable_angles'] = [float(v) for v in values['angles'].reshape(-1)]
    out['actuation.rest_length'] = [float(v) for v in values['rest']]
    out['actuation.spool_radius'] = [float(v) for v in values['radius']]
    out['actuation.zero_angle'] = [float(v) for v in values['zero']]
    from cdsm_ros.twin import matrix_to_pose
    out['tracker.base_to_tracker'] = [float(v) for v in matrix_to_pose(
        values['base_to_tracker'])]
    return Calibration(fitted, x, se, corr, before, after, out, float(np.sqrt(sigma2)),
                       samples, pred0.position, pred1.position, warnings,
                       {'message': str(result.message), 'evaluations': int(result.nfev),
                        'seconds': elapsed, 'orientation_weight_m_per_rad': weight})


def _check_rank(j: np.ndarray, fitted: Sequence[Parameter], samples: Samples) -> None:
    norms = np.linalg.norm(j, axis=0)
    dead = [p.name for p, n in zip(fitted, norms) if not n > 0]
    if dead:
        raise CalibrationError(f'bag {samples.bag}: the trial does not move the tip with '
                               f'{", ".join(dead)} at all: it cannot be identified from this '
                               'trial (fit it from a trial that excites it)')
    _, s, vt = np.linalg.svd(j / norms, full_matrices=False)
    if s[-1] < RANK_TOLERANCE * s[0]:
        v = vt[-1]
        parts = [f'{v[i]:+.2f} {fitted[i].name}' for i in np.argsort(-np.abs(v))
                 if abs(v[i]) > 0.2]
        raise CalibrationError(
            f'bag {samples.bag} cannot identify the chosen parameters: the combination '
            f'{" ".join(parts)} (normalised) does not change the tip over its '
            f'{len(samples.windows)} hold(s) (condition {s[0] / max(s[-1], 1e-300):.3g}). '
            'Record a trial with more bend angles, bending planes and arc lengths '
            '(config/trials/calibration.yaml), or fit fewer parameters (--fit)')
