"""Workspace of the tip: sampling of the actuator space, reach and volume statistics.

Sampling (the paper does not describe its own): the box of allowed cable lengths (from the
motor angle limits through the spool mapping, or given ranges) is sampled with ``samples``
seeded uniform random points in its interior plus a grid on its boundary
(``boundary_grid`` points per edge on each face, corners included). The boundary matters:
the extremes of the workspace, the maximum reach among them, are reached at the boundary of
the actuator box (for one section the reach is the straight pose with every cable at its
maximum, a corner), where interior sampling alone converges slowly. Samples that no robot
of this geometry can have (``kappa * d >= 1``) are dropped and counted.

Statistics
----------
reach
    Maximum distance of the tip from the base origin [m].
ellipsoid
    The axis-aligned ellipsoid whose semi-axes are half the extents of the tip points along
    x, y and z, centred on their bounding box: ``V = 4/3 pi a b c`` [m^3]. (This is the usual
    reading of "workspace approximated as an ellipsoid"; it is an approximation, larger than
    the hull for a bowl-shaped workspace, and it need not enclose the points: a bowl's rim
    reaches beyond it. Kept as the paper's figure 9 kind of ellipsoid.)
mvee
    The minimum-volume enclosing ellipsoid of the tip points (of the convex hull's
    vertices, which have the same one), by Khachiyan's algorithm
    (:func:`cdsm_ros.kinematics.ellipsoid.mvee`): centre, shape matrix ``A`` of
    ``(x - c)^T A (x - c) <= 1``, semi-axes and their directions, volume [m^3], the
    tolerance and the iterations. Every tip point is inside it.
convex_hull
    Volume of the convex hull of the tip points (scipy / qhull) [m^3].
voxels
    Number of occupied cubic voxels of edge ``voxel_size`` times their volume [m^3]: an
    estimate of the volume actually covered, which depends on the sample density.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
import time
from typing import Any, Callable, ClassVar, Dict, get_type_hints, List, Mapping, Optional
from typing import Tuple, Type, TypeVar

import numpy as np

from cdsm_ros.kinematics.cables import configuration_with_validity
from cdsm_ros.kinematics.ellipsoid import mvee, TOLERANCE
from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.kinematics.pcc import section_transforms

#: Samples processed per chunk: bounds the memory of one call (about 200 MB per million
#: samples for a three-section robot) and sets the granularity of progress reports.
CHUNK = 200_000


R = TypeVar('R', bound='JsonRecord')


class JsonRecord:
    """A dataclass whose JSON form is an object of its fields, in field order.

    Nested records become nested objects; other values (numbers, strings, lists, None) are
    taken as they are. :meth:`from_json` refuses a missing or unknown key, naming it: a key
    renamed on one side fails at once instead of reading as absent.
    """

    __dataclass_fields__: ClassVar[Dict[str, Any]]      # set by @dataclass on each record

    def to_json(self) -> Dict[str, Any]:
        """Return the JSON-ready dict (json.dumps writes the keys in field order)."""
        return {f.name: value.to_json() if isinstance(value, JsonRecord) else value
                for f in fields(self) for value in (getattr(self, f.name),)}

    @classmethod
    def from_json(cls: Type[R], data: Mapping[str, Any]) -> R:
        """Build from the dict :meth:`to_json` makes (or ``json.loads`` of it).

        Raises
        ------
        ValueError
            A key missing or unknown (named, with the record's name).
        """
        names = [f.name for f in fields(cls)]
        unknown, missing = set(data) - set(names), set(names) - set(data)
        if unknown or missing:
            raise ValueError(f'{cls.__name__}: unknown keys {sorted(unknown)}, missing keys '
                             f'{sorted(missing)}')
        hints = get_type_hints(cls)
        return cls(**{name: hints[name].from_json(data[name])
                      if isinstance(hints[name], type) and issubclass(hints[name], JsonRecord)
                      else data[name] for name in names})


@dataclass(frozen=True)
class SampleCounts(JsonRecord):
    """Samples: random interior, boundary grid, total, valid, geometrically impossible."""

    interior: int
    boundary: int
    total: int
    valid: int
    impossible: int


@dataclass(frozen=True)
class Sampling(JsonRecord):
    """How the actuator box was sampled; ``cable_length_min``/``_max`` [m] per cable."""

    method: str
    rng: str
    seed: int
    boundary_grid: int
    source: str
    cable_length_min: List[float]
    cable_length_max: List[float]


@dataclass(frozen=True)
class Units(JsonRecord):
    """The units of the statistics."""

    length: str = 'm'
    volume: str = 'm^3'


@dataclass(frozen=True)
class AxisAlignedEllipsoid(JsonRecord):
    """:func:`ellipsoid_of`: centre (3,) [m], semi-axes (3,) [m], volume [m^3]."""

    definition: str
    center: List[float]
    semi_axes: List[float]
    volume: float


@dataclass(frozen=True)
class EnclosingEllipsoid(JsonRecord):
    """:func:`mvee_of`: centre [m], matrix [1/m^2], semi-axes [m], rotation (None: flat)."""

    definition: str
    tolerance: float
    hull_vertices: int
    center: Optional[List[float]]
    matrix: Optional[List[List[float]]]
    semi_axes: Optional[List[float]]
    rotation: Optional[List[List[float]]]
    volume: float
    iterations: int
    converged: bool


@dataclass(frozen=True)
class HullStats(JsonRecord):
    """Convex hull: volume [m^3] and number of faces."""

    volume: float
    faces: int


@dataclass(frozen=True)
class VoxelStats(JsonRecord):
    """:func:`voxel_volume`: voxel edge [m], occupied voxels, their volume [m^3]."""

    voxel_size: float
    occupied: int
    volume: float


@dataclass(frozen=True)
class Bounds(JsonRecord):
    """Bounding box of the tip points: lowest and highest x, y, z [m]."""

    min: List[float]  # noqa: A003 - the JSON key
    max: List[float]  # noqa: A003 - the JSON key


@dataclass(frozen=True)
class WorkspaceStats(JsonRecord):
    """The statistics of one workspace computation, typed (SI units).

    :meth:`to_json` is the JSON of ``workspace_node``'s ``~/compute`` answer and of
    ``cdsm workspace``; :meth:`from_json` reads it back.
    """

    samples: SampleCounts
    sampling: Sampling
    units: Units
    reach: float
    reach_point: List[float]
    ellipsoid: AxisAlignedEllipsoid
    mvee: EnclosingEllipsoid
    convex_hull: HullStats
    voxels: VoxelStats
    bounds: Bounds
    elapsed_s: float


@dataclass(frozen=True)
class WorkspaceResult:
    """Tip points and statistics of one workspace computation.

    Attributes
    ----------
    points : numpy.ndarray, shape (n_valid, 3)
        Tip positions [m] of the valid samples.
    stats : dict
        The statistics in their JSON form (:meth:`WorkspaceStats.to_json`), SI units; what
        the worker process sends and the service answers. :attr:`statistics` reads it typed.
    hull_triangles : numpy.ndarray, shape (n_faces, 3, 3)
        Corner points [m] of the convex hull's faces (empty when the points are flat).
    """

    points: np.ndarray
    stats: Dict[str, Any]         # JSON-ready: str, float, int, bool, None, lists, dicts
    hull_triangles: np.ndarray

    @property
    def statistics(self) -> WorkspaceStats:
        """The statistics, typed (ValueError for a dict of another shape)."""
        return WorkspaceStats.from_json(self.stats)


def _check_ranges(lower, upper, n_cables: int):
    lo = np.asarray(lower, dtype=float).reshape(-1)
    hi = np.asarray(upper, dtype=float).reshape(-1)
    if lo.size != n_cables or hi.size != n_cables:
        raise ValueError(f'cable length ranges need {n_cables} lower and upper values, got '
                         f'{lo.size} and {hi.size}')
    for i, (a, b) in enumerate(zip(lo, hi)):
        if not (np.isfinite(a) and np.isfinite(b) and 0 < a <= b):
            raise ValueError(f'cable {i + 1} length range [{float(a)!r}, {float(b)!r}] m is not '
                             'allowed: it '
                             'must be finite with 0 < min <= max')
    return lo, hi


def boundary_point_count(n_cables: int, boundary_grid: int) -> int:
    """Return the number of boundary grid points :func:`sample_actuator_box` adds.

    Parameters
    ----------
    n_cables : int
        Dimension of the actuator box (cables).
    boundary_grid : int
        Grid points per edge (0: none, else >= 2; see :func:`check_boundary_grid`).

    Returns
    -------
    int
        ``k^n - (k - 2)^n`` (the grid points on the surface of a ``k^n`` grid), 0 without
        a grid or for more than 6 cables.
    """
    if boundary_grid == 0 or n_cables > 6:
        return 0
    k = int(boundary_grid)
    return k ** n_cables - (k - 2) ** n_cables


def check_boundary_grid(boundary_grid: int, n_cables: int, limit: Optional[int] = None) -> int:
    """Check a boundary grid size and return its point count (before any sampling).

    Parameters
    ----------
    boundary_grid : int
        Grid points per edge on each face of the box: 0 disables the grid; otherwise >= 2,
        since an edge with corners included has at least its two ends (1 would be a single
        point per face, not a grid).
    n_cables : int
        Dimension of the box.
    limit : int, optional
        Most boundary points allowed (the count grows as ``2 n k^(n-1)``).

    Returns
    -------
    int
        The number of boundary points (:func:`boundary_point_count`).

    Raises
    ------
    ValueError
        Naming the value and what is allowed.
    """
    if isinstance(boundary_grid, bool) or int(boundary_grid) != boundary_grid \
            or boundary_grid < 0 or boundary_grid == 1:
        raise ValueError(f'boundary_grid = {boundary_grid!r} is not allowed: 0 (no boundary '
                         'grid) or an integer >= 2 (grid points per edge, corners included)')
    count = boundary_point_count(n_cables, int(boundary_grid))
    if limit is not None and count > limit:
        raise ValueError(f'boundary_grid = {boundary_grid!r} is not allowed for {n_cables} '
                         f'cables: it gives {count} boundary points, more than {limit} (use a '
                         'smaller grid, or 0)')
    return count


def sample_actuator_box(lower, upper, samples: int, seed: int,
                        boundary_grid: int = 9) -> np.ndarray:
    """Sample cable lengths: seeded uniform interior plus a grid on the box boundary.

    Parameters
    ----------
    lower, upper : array-like, shape (n_cables,)
        Range of each cable length [m].
    samples : int
        Uniform random samples of the interior, >= 1.
    seed : int
        Seed of numpy's default generator (PCG64).
    boundary_grid : int
        Grid points per edge on each face of the box, >= 2 (0 disables the boundary grid).
        Only for up to 6 cables: the face count grows as ``2 n k^(n-1)``.

    Returns
    -------
    numpy.ndarray, shape (samples + n_boundary, n_cables)
        Cable lengths [m].
    """
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    if int(samples) != samples or samples < 1:
        raise ValueError(f'samples = {samples!r} is not allowed: it must be an integer >= 1')
    n = lo.size
    check_boundary_grid(boundary_grid, n)        # before drawing the interior samples
    rng = np.random.default_rng(int(seed))
    interior = lo + (hi - lo) * rng.random((int(samples), n))
    if boundary_grid == 0 or n > 6:
        return interior
    axes = np.linspace(0.0, 1.0, int(boundary_grid))
    grid = np.stack(np.meshgrid(*([axes] * (n - 1)), indexing='ij'), -1).reshape(-1, n - 1)
    faces = []
    for i in range(n):                   # fix coordinate i at its min or max
        for edge in (0.0, 1.0):
            face = np.insert(grid, i, edge, axis=1)
            faces.append(face)
    boundary = np.unique(np.concatenate(faces), axis=0)
    return np.concatenate([interior, lo + (hi - lo) * boundary])


def even_subset(points: np.ndarray, cap: int) -> np.ndarray:
    """Return at most ``cap`` rows of ``points``, evenly spread and deterministic.

    Parameters
    ----------
    points : numpy.ndarray, shape (n, ...)
        Rows to choose from (e.g. tip points [m], shape (n, 3)).
    cap : int
        Most rows returned, >= 1.

    Returns
    -------
    numpy.ndarray, shape (min(n, cap), ...)
        ``points`` itself when ``n <= cap``, else the rows at ``linspace(0, n - 1, cap)``
        (first and last included).
    """
    if points.shape[0] <= cap:
        return points
    return points[np.linspace(0, points.shape[0] - 1, int(cap)).astype(int)]


def ellipsoid_of(points: np.ndarray) -> Dict[str, object]:
    """Axis-aligned ellipsoid with semi-axes = half the extents of ``points`` (shape (n, 3))."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    semi = (hi - lo) / 2
    return {
        'definition': 'axis-aligned ellipsoid, semi-axes = half the extent of the tip points '
                      'along x, y, z, centred on their bounding box; V = 4/3 pi a b c',
        'center': ((lo + hi) / 2).tolist(),
        'semi_axes': semi.tolist(),
        'volume': float(4.0 / 3.0 * np.pi * np.prod(semi)),
    }


MVEE_DEFINITION = ("minimum-volume enclosing ellipsoid of the tip points (Khachiyan's "
                   'algorithm on the convex hull vertices): (x - c)^T A (x - c) <= 1 for '
                   'every tip point, volume within a factor (1 + tolerance)^1.5 of the '
                   'minimum; V = 4/3 pi a b c, semi-axes a >= b >= c along the columns of '
                   'rotation')


def mvee_of(hull_triangles: np.ndarray, tol: float = TOLERANCE) -> Dict[str, object]:
    """Minimum-volume enclosing ellipsoid of the hull vertices, as JSON-ready statistics.

    Parameters
    ----------
    hull_triangles : numpy.ndarray, shape (n_faces, 3, 3)
        Corner points of the convex hull's faces [m] (:func:`convex_hull`).
    tol : float
        Tolerance of :func:`cdsm_ros.kinematics.ellipsoid.mvee`.

    Returns
    -------
    dict
        ``definition``, ``tolerance``, ``center`` (3,) [m], ``matrix`` (3, 3) [1/m^2],
        ``semi_axes`` (3,) [m], ``rotation`` (3, 3), ``volume`` [m^3], ``iterations``,
        ``converged``, ``hull_vertices``; without a hull (flat points) the arrays are None
        and the volume 0.
    """
    vertices = np.unique(np.asarray(hull_triangles, float).reshape(-1, 3), axis=0)
    out: Dict[str, object] = {'definition': MVEE_DEFINITION, 'tolerance': float(tol),
                              'hull_vertices': int(vertices.shape[0])}
    if hull_triangles.shape[0] == 0:
        out.update({'center': None, 'matrix': None, 'semi_axes': None, 'rotation': None,
                    'volume': 0.0, 'iterations': 0, 'converged': False})
        return out
    e = mvee(vertices, tol)
    out.update({'center': e['center'].tolist(), 'matrix': e['matrix'].tolist(),
                'semi_axes': e['semi_axes'].tolist(), 'rotation': e['rotation'].tolist(),
                'volume': e['volume'], 'iterations': e['iterations'],
                'converged': e['converged']})
    return out


def convex_hull(points: np.ndarray) -> Tuple[float, np.ndarray]:
    """Return the convex hull of ``points`` (shape (n, 3)): volume [m^3] and faces.

    Returns
    -------
    volume : float
        0 when the points are flat or fewer than 4.
    triangles : numpy.ndarray, shape (n_faces, 3, 3)
        Corner points of each face [m].
    """
    from scipy.spatial import ConvexHull, QhullError    # scipy is heavy: import when needed
    try:
        hull = ConvexHull(points)
    except (QhullError, ValueError):
        return 0.0, np.empty((0, 3, 3))    # fewer than 4 points, or all in a plane
    return float(hull.volume), points[hull.simplices]


def _check_voxel_size(voxel_size: float) -> None:
    if not (np.isfinite(voxel_size) and voxel_size > 0):
        raise ValueError(f'voxel_size = {voxel_size!r} m is not allowed: it must be > 0')


def voxel_volume(points: np.ndarray, voxel_size: float) -> Dict[str, object]:
    """Occupied voxels of edge ``voxel_size`` [m] and their total volume [m^3]."""
    _check_voxel_size(voxel_size)
    cells = np.floor(points / voxel_size).astype(np.int64)
    occupied = int(np.unique(cells, axis=0).shape[0]) if cells.size else 0
    return {'voxel_size': float(voxel_size), 'occupied': occupied,
            'volume': float(occupied * voxel_size ** 3)}


def compute_workspace(model: RobotModel, lower, upper, *, samples: int = 200_000,
                      seed: int = 0, voxel_size: float = 0.002, boundary_grid: int = 9,
                      progress: Optional[Callable[[int, int], None]] = None,
                      source: str = 'cable length ranges') -> WorkspaceResult:
    """Sample the actuator box, run the model, and compute the workspace statistics.

    Parameters
    ----------
    model : RobotModel
        The robot.
    lower, upper : array-like, shape (n_cables,)
        Allowed range of each cable length [m].
    samples, seed, boundary_grid
        See :func:`sample_actuator_box`.
    voxel_size : float
        Voxel edge for the occupancy estimate [m].
    progress : callable, optional
        Called as ``progress(done, total)`` after each chunk of samples.
    source : str
        Where the ranges came from (reported in the statistics).

    Returns
    -------
    WorkspaceResult
        Tip points and statistics (:class:`WorkspaceStats`, in their JSON form): ``samples``
        (requested, boundary, total, valid, impossible), ``sampling`` (method, seed, source,
        ranges), ``reach``, ``reach_point``, ``ellipsoid``, ``mvee``, ``convex_hull``,
        ``voxels``, ``bounds``, ``elapsed_s``; lengths in m, volumes in m^3.

    Raises
    ------
    ValueError
        For bad ranges, sample counts or voxel size, or when no sample is valid.
    """
    start = time.perf_counter()
    lo, hi = _check_ranges(lower, upper, model.geometry.n_cables)
    _check_voxel_size(voxel_size)       # before the sampling, not after it
    lengths = sample_actuator_box(lo, hi, samples, seed, boundary_grid)
    total = lengths.shape[0]
    tips = []
    for begin in range(0, total, CHUNK):
        config, valid = configuration_with_validity(lengths[begin:begin + CHUNK], model.geometry)
        ends = section_transforms(config)[..., -1, :3, 3]
        tips.append(ends[valid])
        if progress is not None:
            progress(min(begin + CHUNK, total), total)
    points = np.concatenate(tips)
    if points.shape[0] == 0:
        raise ValueError(f'no sample in the cable length box [{lo.tolist()}, {hi.tolist()}] m '
                         'is geometrically possible for this robot')
    reach = np.linalg.norm(points, axis=1)
    best = int(np.argmax(reach))
    hull_volume, triangles = convex_hull(points)
    counts = SampleCounts(interior=int(samples), boundary=int(total - samples), total=int(total),
                          valid=int(points.shape[0]), impossible=int(total - points.shape[0]))
    sampling = Sampling(
        method='uniform random interior + boundary grid of the cable length box',
        rng='numpy.random.default_rng (PCG64)', seed=int(seed),
        boundary_grid=int(boundary_grid), source=source, cable_length_min=lo.tolist(),
        cable_length_max=hi.tolist())
    ellipsoid = AxisAlignedEllipsoid.from_json(ellipsoid_of(points))
    enclosing = EnclosingEllipsoid.from_json(mvee_of(triangles))
    voxels = VoxelStats.from_json(voxel_volume(points, voxel_size))
    bounds = Bounds(min=points.min(axis=0).tolist(), max=points.max(axis=0).tolist())
    stats = WorkspaceStats(
        samples=counts, sampling=sampling, units=Units(), reach=float(reach[best]),
        reach_point=points[best].tolist(), ellipsoid=ellipsoid, mvee=enclosing,
        convex_hull=HullStats(volume=hull_volume, faces=int(triangles.shape[0])),
        voxels=voxels, bounds=bounds, elapsed_s=time.perf_counter() - start)
    return WorkspaceResult(points, stats.to_json(), triangles)
