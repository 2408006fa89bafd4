"""Calibration from a recorded trial (no rclpy): motor angles + tracked tip -> fitted params.

Modules
-------
samples
    The bag's motor angles (``motor_states``) and tracked tip (geometry_msgs/PoseStamped)
    matched in time, one sample per tracker pose inside a hold.
model
    The parameter vector (``--fit`` groups), its bounds, the model tip in the tracker frame
    and its analytic Jacobian.
fit
    Bounded nonlinear least squares (scipy), identifiability checks, standard errors,
    correlations and the residuals before and after.
output
    The fitted params file (loads as is with ``--params``).
"""

from __future__ import annotations

import datetime
from pathlib import Path
from typing import Any, Dict, Mapping, Optional, Sequence, Union

from cdsm_ros.calibration.fit import calibrate, Calibration
from cdsm_ros.calibration.model import DEFAULT_FIT, GROUPS
from cdsm_ros.calibration.samples import CalibrationError, read_samples, Samples
from cdsm_ros.topics import TIP_MEASURED

__all__ = ['Calibration', 'CalibrationError', 'DEFAULT_FIT', 'GROUPS', 'Samples',
           'calibrate', 'calibrate_bag', 'read_samples']


def calibrate_bag(bag_path: Union[str, Path], params: Mapping[str, Any],
                  fit: Union[str, Sequence[str]] = DEFAULT_FIT,
                  tracker_topic: str = TIP_MEASURED, output: Optional[Union[str, Path]] = None,
                  plot_dir: Optional[Union[str, Path]] = None,
                  orientation_weight: float = 0.0,
                  **matching: float) -> Dict[str, Any]:
    """Read a bag, fit, and write the params file and plots; return the JSON summary.

    Nothing is written unless the fit succeeds and improves the residual.

    Parameters
    ----------
    bag_path : str or pathlib.Path
        The bag directory.
    params : mapping
        Flat configured parameters.
    fit : str or sequence of str
        The ``--fit`` groups.
    tracker_topic : str
        Topic of the tracked tip.
    output : str or pathlib.Path, optional
        Params file to write.
    plot_dir : str or pathlib.Path, optional
        Directory of the plots (created).
    orientation_weight : float
        [m/rad], 0: positions only.
    **matching : float
        ``max_gap``, ``settle``, ``max_speed``, ``min_hold`` of
        :func:`~cdsm_ros.calibration.samples.read_samples`.

    Raises
    ------
    ValueError
        A bad bag, bad parameters or a fit that cannot be made (CalibrationError).
    """
    from cdsm_ros.report.bag import read_bag
    when = datetime.datetime.now(datetime.timezone.utc).astimezone()
    bag = read_bag(bag_path)
    samples = read_samples(bag, params, tracker_topic, **matching)
    result = calibrate(samples, params, fit, orientation_weight)
    summary = result.summary()
    if output is not None:
        from cdsm_ros.calibration.output import write_params
        summary['output'] = str(write_params(output, result, str(bag.path), when))
    if plot_dir is not None:
        from cdsm_ros.report import plots
        out = Path(plot_dir)
        out.mkdir(parents=True, exist_ok=True)
        summary['plots'] = {
            'residual_per_hold': str(plots.calibration_residuals(
                out / 'calibration_residual_per_hold.png', result.before.per_hold,
                result.after.per_hold)),
            'tips': str(plots.calibration_tips(
                out / 'calibration_tips.png', samples.positions, result.model_before,
                result.model_after))}
    return summary
