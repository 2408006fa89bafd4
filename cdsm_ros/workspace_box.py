"""The cable length box of the ``workspace.*`` parameters, and a computation checked from them.

Shared by ``workspace_node`` and ``cdsm workspace``, so both compute the same thing from
the same params file (the parameters, their defaults and ranges are in
:data:`cdsm_ros.params.WORKSPACE`). The box comes either from the motor angle limits through
the spool mapping (``workspace.length_source: motor_limits``, the default: what the
actuators can really do) or from explicit cable length ranges (``cable_ranges``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping, Optional, Tuple

import numpy as np

from cdsm_ros.actuation.spool import SpoolMapping
from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.kinematics.workspace import check_boundary_grid, compute_workspace
from cdsm_ros.kinematics.workspace import WorkspaceResult
from cdsm_ros.params.actuation import ACTUATION
# SAMPLES_MAX: the most workspace.samples, the spec's maximum (the measurement is there).
from cdsm_ros.params.workspace import SAMPLES_MAX, WORKSPACE

#: Defaults of the ``workspace.*`` parameters, from the spec.
WORKSPACE_DEFAULTS = WORKSPACE.defaults()
#: The spool parameters the box depends on (declared by the nodes that need them).
SPOOL_PARAMS = ('spool_radius', 'winding_sign', 'rest_length', 'zero_angle', 'angle_min',
                'angle_max')


@dataclass(frozen=True)
class WorkspaceSetup:
    """Everything one workspace computation needs, checked (:func:`prepare`).

    Attributes
    ----------
    model : RobotModel
        The robot (``robot.*``).
    lower, upper : numpy.ndarray, shape (n_cables,)
        Cable length range of every cable [m], ``0 < lower <= upper``.
    source : str
        Where the ranges come from (reported in the statistics).
    samples : int
        Interior samples, ``1..SAMPLES_MAX``.
    seed : int
        RNG seed, >= 0.
    voxel_size : float
        Voxel edge [m], > 0.
    boundary_grid : int
        Boundary grid points per edge, 0 or >= 2.
    """

    model: RobotModel
    lower: np.ndarray
    upper: np.ndarray
    source: str
    samples: int
    seed: int
    voxel_size: float
    boundary_grid: int


def _integer(p: Mapping[str, Any], name: str, allowed: str) -> int:
    """Return ``p[name]`` if it is an integer in its spec's range, else raise ValueError."""
    value = p[name]
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
            or not WORKSPACE[name].in_range(value):
        raise ValueError(f'{name} = {value!r} is not allowed: {allowed}')
    return int(value)


def _spool(p: Mapping[str, Any]) -> SpoolMapping:
    from cdsm_ros.actuation.errors import ConfigError
    values = [p[f'actuation.{k}'] for k in SPOOL_PARAMS]
    try:
        return SpoolMapping(*values)
    except ConfigError as exc:
        # Its messages start with the name of the offending list (spool_radius: ...).
        raise ValueError(f'actuation.{exc}') from None
    except (TypeError, ValueError) as exc:
        raise ValueError(f'actuation.{"/".join(SPOOL_PARAMS)}: lists of numbers (one per '
                         f'motor) are needed: {exc}') from None


def _named_ranges(p: Mapping[str, Any], n_cables: int) -> Tuple[np.ndarray, np.ndarray]:
    ends = []
    for name in ('workspace.cable_length_min', 'workspace.cable_length_max'):
        try:
            arr = np.asarray(p[name], dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(f'{name} = {p[name]!r} is not allowed: a list of lengths [m], one '
                             'per cable') from None
        if arr.size != n_cables:
            raise ValueError(f'{name} has {arr.size} value(s) {arr.tolist()}; the robot has '
                             f'{n_cables} cable(s): one length [m] per cable is needed')
        for i, v in enumerate(arr):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f'{name}[{i}] = {float(v)!r} m is not allowed: a cable length '
                                 'must be finite and > 0')
        ends.append(arr)
    lo, hi = ends
    for i, (a, b) in enumerate(zip(lo, hi)):
        if a > b:
            raise ValueError(f'workspace.cable_length_min[{i}] = {float(a)!r} m is more than '
                             f'workspace.cable_length_max[{i}] = {float(b)!r} m: each minimum '
                             'must be <= its maximum')
    return lo, hi


def cable_length_box(params: Mapping[str, Any], n_cables: int
                     ) -> Tuple[np.ndarray, np.ndarray, str]:
    """Return ``(lower, upper, source)``: the cable length range of every cable [m].

    Parameters
    ----------
    params : mapping
        Flat parameters (``workspace.*`` and ``actuation.*`` spool lists); missing names
        take their defaults.
    n_cables : int
        Cables of the robot (one motor per cable, same order).

    Returns
    -------
    lower, upper : numpy.ndarray, shape (n_cables,)
        Shortest and longest length of each cable [m], ``0 < lower <= upper``.
    source : str
        Where they come from.

    Raises
    ------
    ValueError
        Naming the parameter, its value and what is allowed. The spool mapping is checked
        whatever the source (it is the robot's), its motor count only for ``motor_limits``.
    """
    p = dict(WORKSPACE_DEFAULTS)
    p.update({f'actuation.{k}': ACTUATION[f'actuation.{k}'].value for k in SPOOL_PARAMS})
    p.update(params)
    source = p['workspace.length_source']
    if source not in ('motor_limits', 'cable_ranges'):
        raise ValueError(f'workspace.length_source = {source!r} is not allowed: use '
                         "'motor_limits' or 'cable_ranges'")
    spool = _spool(p)
    if source == 'cable_ranges':
        return (*_named_ranges(p, n_cables), 'workspace.cable_length_min/max')
    if spool.n_motors != n_cables:
        raise ValueError(f'actuation.spool_radius (and the other actuation.* spool lists) '
                         f'describe {spool.n_motors} motor(s) but the robot has {n_cables} '
                         'cable(s): one motor per cable is needed (or use '
                         'workspace.length_source: cable_ranges)')
    lo, hi = spool.length_range()
    for i, (a, b) in enumerate(zip(lo, hi)):
        if not a > 0:
            raise ValueError(f'actuation.angle_min/max through the spool mapping give cable '
                             f'{i + 1} lengths [{float(a):.6g}, {float(b):.6g}] m: a cable '
                             'length must be > 0 (narrow the angle range or change '
                             'actuation.rest_length)')
    return lo, hi, 'actuation.angle_min/max through the spool mapping'


def prepare(params: Mapping[str, Any]) -> WorkspaceSetup:
    """Check flat ``params`` and build what a computation needs, without sampling anything.

    Builds the same objects :func:`compute_from_params` uses (the model, the spool mapping,
    the cable length box) and checks every ``workspace.*`` value, so a parameter set that
    passes here computes (barring memory); the nodes call it when parameters are set.

    Parameters
    ----------
    params : mapping
        Flat parameters (``robot.*``, ``workspace.*``, ``actuation.*``); missing names take
        their defaults.

    Returns
    -------
    WorkspaceSetup

    Raises
    ------
    ValueError
        For the first value refused, naming the parameter, its value and what is allowed.
    """
    p = dict(WORKSPACE_DEFAULTS)
    p.update(params)
    model = RobotModel.from_params(p)
    n = model.geometry.n_cables
    lo, hi, source = cable_length_box(p, n)
    spec = WORKSPACE['workspace.samples']
    samples = _integer(p, spec.name, f'an integer in {spec.minimum}..{spec.maximum} (see '
                                     'SAMPLES_MAX: time and memory)')
    spec = WORKSPACE['workspace.seed']
    seed = _integer(p, spec.name, f'an integer >= {spec.minimum}')
    try:
        voxel = float(p['workspace.voxel_size'])
    except (TypeError, ValueError):
        voxel = float('nan')
    if not (np.isfinite(voxel) and voxel > 0):
        raise ValueError(f"workspace.voxel_size = {p['workspace.voxel_size']!r} m is not "
                         'allowed: it must be finite and > 0')
    grid = p['workspace.boundary_grid']
    if isinstance(grid, bool) or not isinstance(grid, (int, np.integer)):
        raise ValueError(f'workspace.boundary_grid = {grid!r} is not allowed: 0 (no boundary '
                         'grid) or an integer >= 2')
    try:
        check_boundary_grid(int(grid), n, limit=SAMPLES_MAX)
    except ValueError as exc:
        raise ValueError(f'workspace.{exc}') from None
    return WorkspaceSetup(model, lo, hi, source, samples, seed, voxel, int(grid))


def compute_from_params(params: Mapping[str, Any],
                        progress: Optional[Callable[[int, int], None]] = None
                        ) -> WorkspaceResult:
    """Compute the workspace of the robot described by flat ``params``.

    Parameters
    ----------
    params : mapping
        Flat parameters, as for :func:`prepare`.
    progress : callable, optional
        Called as ``progress(done, total)`` after each chunk of samples.

    Returns
    -------
    WorkspaceResult
        See :func:`cdsm_ros.kinematics.workspace.compute_workspace`.

    Raises
    ------
    ValueError
        For any parameter :func:`prepare` refuses, or when no sample is possible.
    """
    s = prepare(params)
    return compute_workspace(
        s.model, s.lower, s.upper, samples=s.samples, seed=s.seed, voxel_size=s.voxel_size,
        boundary_grid=s.boundary_grid, progress=progress, source=s.source)
