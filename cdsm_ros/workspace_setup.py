"""The ``workspace.*`` parameters and the cable length box they describe.

Shared by ``workspace_node`` and ``cdsm workspace``, so both compute the same thing from
the same params file. The box comes either from the motor angle limits through the spool
mapping (``workspace.length_source: motor_limits``, the default: what the actuators can
really do) or from explicit cable length ranges (``cable_ranges``).
"""

from __future__ import annotations

from typing import Any, Callable, Dict, Mapping, Optional, Tuple

import numpy as np

from cdsm_ros.actuation.spool import SpoolMapping
from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.kinematics.workspace import compute_workspace, WorkspaceResult

#: Defaults of the ``workspace.*`` parameters, with descriptions (units) and ranges.
WORKSPACE_SPEC: Dict[str, Tuple[Any, str, Optional[float], Optional[float]]] = {
    'workspace.samples': (200_000, 'uniform random samples of the actuator box', 1, 50_000_000),
    'workspace.seed': (0, 'seed of the sampling RNG (numpy PCG64)', 0, 2 ** 63 - 1),
    'workspace.voxel_size': (0.002, 'voxel edge of the occupancy volume estimate [m]',
                             1e-5, 1.0),
    'workspace.boundary_grid': (9, 'grid points per edge on each face of the actuator box '
                                   '(0: none)', 0, 64),
    'workspace.length_source': ('motor_limits', 'motor_limits: cable ranges from '
                                'actuation.angle_min/max through the spool mapping; '
                                'cable_ranges: workspace.cable_length_min/max', None, None),
    'workspace.cable_length_min': ([0.065, 0.065, 0.065],
                                   'lower cable length per cable for cable_ranges [m]',
                                   None, None),
    'workspace.cable_length_max': ([0.105, 0.105, 0.105],
                                   'upper cable length per cable for cable_ranges [m]',
                                   None, None),
    'workspace.cloud_max_points': (50_000, 'most tip points published on workspace/points',
                                   1, 10_000_000),
    'workspace.compute_on_start': (True, 'compute once at start-up (and publish the cloud)',
                                   None, None),
}
WORKSPACE_DEFAULTS = {name: spec[0] for name, spec in WORKSPACE_SPEC.items()}
#: The spool parameters the box depends on (declared by the nodes that need them).
SPOOL_PARAMS = ('spool_radius', 'winding_sign', 'rest_length', 'zero_angle', 'angle_min',
                'angle_max')


def cable_length_box(params: Mapping[str, Any], n_cables: int
                     ) -> Tuple[np.ndarray, np.ndarray, str]:
    """Return ``(lower, upper, source)``: the cable length range of every cable [m].

    Parameters
    ----------
    params : mapping
        Flat parameters (``workspace.*`` and, for motor limits, ``actuation.*``); missing
        names take their defaults.
    n_cables : int
        Cables of the robot (one motor per cable, same order).
    """
    from cdsm_ros.actuation.config import DEFAULTS as ACTUATION_DEFAULTS
    source = params.get('workspace.length_source',
                        WORKSPACE_DEFAULTS['workspace.length_source'])
    if source == 'cable_ranges':
        lo = np.asarray(params.get('workspace.cable_length_min',
                                   WORKSPACE_DEFAULTS['workspace.cable_length_min']), float)
        hi = np.asarray(params.get('workspace.cable_length_max',
                                   WORKSPACE_DEFAULTS['workspace.cable_length_max']), float)
        return lo, hi, 'workspace.cable_length_min/max'
    if source != 'motor_limits':
        raise ValueError(f'workspace.length_source = {source!r} is not allowed: use '
                         "'motor_limits' or 'cable_ranges'")
    spool_values = {k: params.get(f'actuation.{k}', ACTUATION_DEFAULTS[k])
                    for k in SPOOL_PARAMS}
    spool = SpoolMapping(spool_values['spool_radius'], spool_values['winding_sign'],
                         spool_values['rest_length'], spool_values['zero_angle'],
                         spool_values['angle_min'], spool_values['angle_max'])
    if spool.n_motors != n_cables:
        raise ValueError(f'the spool mapping has {spool.n_motors} motor(s) but the robot has '
                         f'{n_cables} cable(s): one motor per cable is needed')
    return (*spool.length_range(), 'actuation.angle_min/max through the spool mapping')


def compute_from_params(params: Mapping[str, Any],
                        progress: Optional[Callable[[int, int], None]] = None
                        ) -> WorkspaceResult:
    """Compute the workspace of the robot described by flat ``params``.

    Raises
    ------
    ValueError
        For any parameter the model, the spool mapping or the sampler refuses.
    """
    p = dict(WORKSPACE_DEFAULTS)
    p.update(params)
    model = RobotModel.from_params(p)
    lo, hi, source = cable_length_box(p, model.geometry.n_cables)
    return compute_workspace(
        model, lo, hi, samples=int(p['workspace.samples']), seed=int(p['workspace.seed']),
        voxel_size=float(p['workspace.voxel_size']),
        boundary_grid=int(p['workspace.boundary_grid']), progress=progress, source=source)
