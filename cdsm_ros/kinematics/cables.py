"""Robot-specific mapping: cable lengths <-> PCC configuration, for 1 to N sections.

Geometry
--------
Each section k carries three cables that end on its distal disk, at angles ``beta`` around
the backbone (from the section's base x axis; the no-twist frame keeps these angles the
same in every section) and at distance ``d_k`` from it. A cable keeps its radial distance
along its whole path, so a cable of section j also runs through sections 1..j-1 at ``d_j``.
Its length in section k is the arc of radius ``1/kappa_k - d_j cos(beta - phi_k)``:

    piece = l_k (1 - kappa_k d_j cos(beta - phi_k))
          = l_k - d_j (a_k cos(beta) + b_k sin(beta)),   a_k = theta_k cos(phi_k),
                                                         b_k = theta_k sin(phi_k)

and the measured length of a cable of section j is the sum of its pieces in sections 1..j.
The pieces are linear in ``(l_k, a_k, b_k)`` and a cable's ``d_j`` and ``beta`` are the same
in every section it crosses, so the three cables of section j measure
``q_j = M_j S_j``, with ``S_j`` the sum of ``(l_k, a_k, b_k)`` over sections 1..j and ``M_j``
the 3x3 map of their rows ``(1, -d_j cos(beta), -d_j sin(beta))``. Each section is then
exact and independent: ``S_j = M_j^-1 q_j`` and ``(l_j, a_j, b_j) = S_j - S_(j-1)``
(decoupling, proximal to distal, in one matrix product per batch). For the paper's angles
(90, 210, 330 deg) this is the paper's eqs. 4-6; ``phi`` points toward the shortest cable.
At zero bend ``phi`` is undefined and is reported as 0 (also for bends below the rounding
floor of the input, 16 ulps of the section's cable lengths over d, about 1e-14 rad for the
paper's robot). Unlike eq. 6, whose
square root of a cancelling sum loses half the digits near equal cables (an error of about
1e-6 1/m there), this solve is accurate to rounding through zero curvature.

Cable lengths are section-major: cables 0..2 end on section 1, 3..5 on section 2, ...
Batches are solved in blocks of :data:`~cdsm_ros.kinematics.pcc.BLOCK` samples, each block's
arrays small enough to stay in cache.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence, Tuple

import numpy as np

from cdsm_ros.kinematics.pcc import Bends, blocks, Configuration, FrameWriter
# The ranges of the geometry are the robot.* parameter ranges: one table, in params.
from cdsm_ros.params.robot import CABLE_ANGLE_MAX, CABLE_OFFSET_MAX, CABLE_OFFSET_MIN
from cdsm_ros.params.robot import PAPER_CABLE_ANGLES

CABLES_PER_SECTION = 3
#: Bends below this many ulps of the cable lengths (over d) are rounding noise.
_NOISE_ULPS = 16
#: Largest cable length [m]. The longest cable-driven continuum robots (snake arms) are a
#: few metres to about 10 m: 100 m leaves a factor of ten and keeps every product of the
#: solve finite (1e300 m overflows it into a false "impossible geometry").
CABLE_LENGTH_MAX = 100.0


@dataclass(frozen=True, eq=False)
class CableGeometry:
    """Where the cables run: offsets and angles per section.

    Attributes
    ----------
    cable_offset : numpy.ndarray, shape (n_sections,)
        d [m] of each section's cables, in [CABLE_OFFSET_MIN, CABLE_OFFSET_MAX] = [1e-4, 1].
    cable_angles : numpy.ndarray, shape (n_sections, 3)
        beta [rad] of each section's cables, from the base x axis, in [-4 pi, 4 pi].

    Raises
    ------
    ValueError
        Wrong counts, or an offset or angle outside its range (the message names the value,
        its unit and the range), or two cables of a section at the same angle.
    """

    cable_offset: np.ndarray
    cable_angles: np.ndarray
    #: Per section, (l, a, b) of the section's three cable pieces, (n_sections, 3, 3).
    _solve: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        offset = np.asarray(self.cable_offset, dtype=float).reshape(-1)
        angles = np.asarray(self.cable_angles, dtype=float)
        n = offset.size
        if n < 1:
            raise ValueError('cable_offset must have one value per section (at least one)')
        if angles.size != CABLES_PER_SECTION * n:
            raise ValueError(
                f'cable_angles must have {CABLES_PER_SECTION} values per section '
                f'({CABLES_PER_SECTION * n} for {n} section(s)), got {angles.size}')
        angles = angles.reshape(n, CABLES_PER_SECTION)
        for k, d in enumerate(offset):
            if not CABLE_OFFSET_MIN <= d <= CABLE_OFFSET_MAX:      # also refuses NaN
                raise ValueError(
                    f'cable_offset[{k}] = {float(d)!r} m is not allowed: it must be in '
                    f'[{CABLE_OFFSET_MIN:g}, {CABLE_OFFSET_MAX:g}] m')
        for i, beta in enumerate(angles.reshape(-1)):
            if not -CABLE_ANGLE_MAX <= beta <= CABLE_ANGLE_MAX:    # also refuses NaN
                k, c = divmod(i, CABLES_PER_SECTION)
                raise ValueError(
                    f'cable_angles[{i}] = {float(beta)!r} rad (section {k + 1}, cable {c + 1}) '
                    'is not allowed: cable_angles must be finite and in [-4 pi, 4 pi] = '
                    f'[{-CABLE_ANGLE_MAX:.6g}, {CABLE_ANGLE_MAX:.6g}] rad')
        for k in range(n):
            # The three cables must not be at the same place: any two angles must differ
            # (mod 2 pi), otherwise the section's three lengths are not independent.
            a = np.mod(angles[k], 2 * np.pi)
            gaps = np.abs(np.angle(np.exp(1j * (a[:, None] - a[None, :]))))
            if np.min(gaps[~np.eye(CABLES_PER_SECTION, dtype=bool)]) < 1e-3:
                raise ValueError(
                    f'cable_angles of section {k + 1} = {angles[k].tolist()} rad: the three '
                    'cables must be at distinct angles (at least 1e-3 rad apart)')
        object.__setattr__(self, 'cable_offset', offset)
        object.__setattr__(self, 'cable_angles', angles)
        # Per section: pieces p = M @ (l, a, b), M rows (1, -d cos(beta), -d sin(beta)).
        cos_b, sin_b = np.cos(angles), np.sin(angles)
        solve = np.empty((n, 3, 3))
        for k in range(n):
            m = np.stack([np.ones(3), -offset[k] * cos_b[k], -offset[k] * sin_b[k]], axis=1)
            solve[k] = np.linalg.inv(m)
        object.__setattr__(self, '_solve', solve)

    @classmethod
    def paper(cls, cable_offset: float = 0.020) -> 'CableGeometry':
        """Build the paper's robot: one section, cables at 90/210/330 deg, d = 20 mm."""
        return cls(np.array([cable_offset]), np.array([PAPER_CABLE_ANGLES]))

    @classmethod
    def uniform(cls, section_count: int, cable_offset: float = 0.020,
                twist_per_section: float = np.pi / 3) -> 'CableGeometry':
        """N sections, each with the paper's pattern turned by ``twist_per_section`` [rad].

        The angles are wrapped into [0, 2 pi) so that any number of sections stays in range.
        """
        angles = [np.mod(np.add(PAPER_CABLE_ANGLES, k * twist_per_section), 2 * np.pi)
                  for k in range(section_count)]
        return cls(np.full(section_count, cable_offset), np.array(angles))

    @property
    def n_sections(self) -> int:
        """Number of sections."""
        return int(self.cable_offset.size)

    @property
    def n_cables(self) -> int:
        """Number of cables (three per section)."""
        return CABLES_PER_SECTION * self.n_sections

    @property
    def cable_section(self) -> np.ndarray:
        """Index of the section each cable ends on, shape (n_cables,)."""
        return np.repeat(np.arange(self.n_sections), CABLES_PER_SECTION)


def _check_lengths(lengths, geometry: CableGeometry, values: bool = True) -> np.ndarray:
    """Return the lengths as floats, refusing a wrong count and (if ``values``) bad values."""
    q = np.asarray(lengths, dtype=float)
    if q.ndim == 0 or q.shape[-1] != geometry.n_cables:
        raise ValueError(
            f'expected {geometry.n_cables} cable lengths ({CABLES_PER_SECTION} per section for '
            f'{geometry.n_sections} section(s)) in the last axis, got shape {q.shape}')
    if values and not _lengths_allowed(q):
        bad = ~((q > 0) & (q <= CABLE_LENGTH_MAX))
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        sample = f' (sample {index[:-1]})' if q.ndim > 1 else ''
        raise ValueError(
            f'cable length L{index[-1] + 1} = {float(q[index])!r} m{sample} is not allowed: '
            f'cable lengths must be finite and > 0 and <= {CABLE_LENGTH_MAX:g} m')
    return q


def _lengths_allowed(q: np.ndarray) -> bool:
    """Return True if every length is in (0, CABLE_LENGTH_MAX] (two reductions, no temporaries).

    A NaN fails both comparisons.
    """
    return not q.size or bool(q.min() > 0 and q.max() <= CABLE_LENGTH_MAX)


#: Below this, a^2 + b^2 loses digits to underflow: such bends are recomputed with hypot.
_SQUARE_SAFE = 1e-150


def _solve(lengths, geometry: CableGeometry, writer: Optional[FrameWriter] = None
           ) -> Tuple[Configuration, np.ndarray]:
    """Solve every section, in blocks of samples; see :func:`configuration_with_validity`.

    With a ``writer``, each block's arcs go to it as soon as they are solved.
    """
    q = _check_lengths(lengths, geometry, values=False)    # the values: block by block below
    n = geometry.n_sections
    batch = q.shape[:-1]
    flat = q.reshape(-1, geometry.n_cables)
    count = flat.shape[0]
    kappa, phi, arc = (np.empty(batch + (n,)) for _ in range(3))
    rows = [x.reshape(count, n).T for x in (kappa, phi, arc)]     # (n, N) views
    valid = np.empty(count, dtype=bool)
    noise = _NOISE_ULPS * np.finfo(float).eps / geometry.cable_offset
    # A cable through section k is at most max(d_k, ..., d_N) from the backbone.
    d_max = np.maximum.accumulate(geometry.cable_offset[::-1])[::-1]
    if writer is not None:
        writer.start(batch)
    for samples in blocks(count, n):
        block = flat[samples]               # its values checked while it is in cache:
        longest = block.max()               # two reductions, and a NaN fails both tests
        if not (block.min() > 0 and longest <= CABLE_LENGTH_MAX):
            _check_lengths(q, geometry)     # raises, naming the first bad length
        bends = _solve_block(block, longest, geometry, noise, d_max,
                             [r[:, samples] for r in rows], valid[samples],
                             want_bends=writer is not None)
        if writer is not None and bends is not None:
            writer.write(samples, bends)
    return Configuration(kappa, phi, arc), valid.reshape(batch)


def _solve_block(q: np.ndarray, longest: float, geometry: CableGeometry, noise: np.ndarray,
                 d_max: np.ndarray, rows, valid: np.ndarray, want_bends: bool
                 ) -> Optional[Bends]:
    """Solve a block of samples into rows (kappa, phi, l) (n, B) and valid (B,).

    ``q`` (B, n_cables) are checked lengths, ``longest`` their maximum; ``noise`` and ``d_max``
    (n,) the rounding floor of a bend per metre of cable and the largest cable offset through
    each section. Returns the block's arcs for the transforms if ``want_bends`` (cos and sin
    of phi as a / theta and b / theta: no trigonometry), else None. Where a whole block is
    clearly bent or clearly valid, one reduction stands for an elementwise test.
    """
    n = geometry.n_sections
    own = q.T.reshape(n, CABLES_PER_SECTION, q.shape[0])   # own[k]: section k's cables (a view)
    # S_k = M_k^-1 q_k is (l, a, b) summed over sections 1..k; each section is the difference.
    lab = np.matmul(geometry._solve, own)                   # (n, 3, B)
    for k in range(n - 1, 0, -1):
        lab[k] -= lab[k - 1]
    length, a, b = lab[:, 0], lab[:, 1], lab[:, 2]           # (n, B), contiguous rows
    # |a| and |b| stay far below 1e150 for lengths <= 100 m and the geometry's ranges.
    theta = np.multiply(a, a)
    theta += b * b
    np.sqrt(theta, out=theta)
    lowest = theta.min()
    if lowest < _SQUARE_SAFE:
        tiny = theta < _SQUARE_SAFE
        theta[tiny] = np.hypot(a[tiny], b[tiny])
    # Equal cables leave a bend of rounding noise (~eps * L / d) with a random phi: below
    # that floor the section is straight (kappa = 0, phi = 0 by convention).
    straight = None
    if not lowest > longest * noise.max():        # else no sample is near its floor
        floor = np.maximum(own[:, 0], own[:, 1])
        np.maximum(floor, own[:, 2], out=floor)
        floor *= noise[:, None]
        straight = theta <= floor
        if straight.any():
            theta[straight] = 0.0
        else:
            straight = None
    kappa, phi, arc = rows
    with np.errstate(divide='ignore', invalid='ignore'):
        np.divide(theta, length, out=kappa)
    positive = None
    if not length.min() > 0:
        positive = length > 0
        np.copyto(kappa, np.inf, where=~positive)
    np.arctan2(b, a, out=phi)
    if straight is not None:
        np.copyto(phi, 0.0, where=straight)
    arc[...] = length
    if positive is None and max(kappa[k].max() * d_max[k] for k in range(n)) < 1.0:
        valid[...] = True
    else:
        ok = kappa * d_max[:, None] < 1.0
        if positive is not None:
            ok &= positive
        valid[...] = ok[0]
        for k in range(1, n):      # faster than a reduction over the short section axis
            valid &= ok[k]
    if not want_bends:
        return None
    # 1 / theta, and 1 where straight: there (a, b) is noise that multiplies zeros.
    inverse = np.divide(1.0, theta if straight is None else theta + straight)
    return Bends(theta, a * inverse, b * inverse, length, inverse)


def configuration_with_validity(lengths, geometry: CableGeometry
                                ) -> Tuple[Configuration, np.ndarray]:
    """Map cable lengths to the configuration, flagging impossible geometry instead of raising.

    Parameters
    ----------
    lengths : array-like, shape (..., n_cables)
        Cable lengths [m], section-major, each from the base to its end on its own section.
    geometry : CableGeometry
        Offsets and angles of the cables.

    Returns
    -------
    config : Configuration
        Arc parameters, each of shape (..., n_sections). Where a sample is impossible the
        values are whatever the algebra gives (not NaN-guarded): use ``valid``.
    valid : numpy.ndarray of bool, shape (...)
        True where every section has ``l > 0`` and every cable through it stays on its side
        of the backbone (``kappa * d < 1``), i.e. where the lengths describe a real robot.

    Raises
    ------
    ValueError
        For the wrong number of lengths, or lengths that are non-finite, <= 0 or above
        ``CABLE_LENGTH_MAX`` (100 m).
    """
    return _solve(lengths, geometry)


def _refuse_impossible(lengths, geometry: CableGeometry, config: Configuration,
                       valid: np.ndarray) -> None:
    """Raise the ValueError that names the first impossible sample, if there is one."""
    if np.all(valid):
        return
    q = np.asarray(lengths, dtype=float)
    index = tuple(int(i) for i in np.argwhere(~valid)[0]) if q.ndim > 1 else ()
    values = [float(v) for v in q[index]]
    where = f' (sample {index}, {int(np.sum(~valid))} of {valid.size} impossible)' \
        if q.ndim > 1 else ''
    kappa = config.curvature[index]
    arc = config.arc_length[index]
    for k in range(geometry.n_sections):
        d_max = float(np.max(geometry.cable_offset[k:]))
        if not arc[k] > 0:
            reason = f'section {k + 1} would have arc length {arc[k]:.6g} m (must be > 0)'
            break
        if not kappa[k] * d_max < 1:
            reason = (f'section {k + 1} would have curvature {kappa[k]:.6g} 1/m: curvature '
                      f'* cable offset = {kappa[k] * d_max:.4g}, must be < 1 (a cable '
                      'would cross the backbone)')
            break
    raise ValueError(f'cable lengths {values} m{where} are geometrically impossible: '
                     f'{reason}')


def configuration_from_lengths(lengths, geometry: CableGeometry,
                               writer: Optional[FrameWriter] = None) -> Configuration:
    """Map cable lengths to the configuration (forward actuator mapping), strictly.

    Parameters
    ----------
    lengths : array-like, shape (..., n_cables)
        Cable lengths [m], section-major.
    geometry : CableGeometry
        Offsets and angles of the cables.
    writer : FrameWriter, optional
        Also compute the transforms: the solve gives it each block of arcs, theta and the
        cosine and sine of phi straight from the solve (see
        :class:`~cdsm_ros.kinematics.pcc.FrameWriter`); its results are valid once this
        returns.

    Returns
    -------
    Configuration
        Arc parameters, each of shape (..., n_sections).

    Raises
    ------
    ValueError
        Wrong count, non-finite, non-positive or above 100 m lengths, or lengths no robot of this
        geometry can have (a section of non-positive length, or ``kappa * d >= 1``); the
        message names the offending lengths.
    """
    config, valid = _solve(lengths, geometry, writer)
    _refuse_impossible(lengths, geometry, config, valid)
    return config


def lengths_from_configuration(config: Configuration, geometry: CableGeometry) -> np.ndarray:
    """Map a configuration to cable lengths (inverse actuator mapping).

    Parameters
    ----------
    config : Configuration
        Arc parameters, each of shape (..., n_sections); ``kappa >= 0``, ``l > 0``,
        ``kappa * d < 1``.
    geometry : CableGeometry
        Offsets and angles of the cables.

    Returns
    -------
    numpy.ndarray, shape (..., n_cables)
        Cable lengths [m], section-major.

    Raises
    ------
    ValueError
        For a configuration of the wrong size, non-finite, or physically impossible.
    """
    kappa = np.asarray(config.curvature, float)
    phi = np.asarray(config.bending_plane, float)
    arc = np.asarray(config.arc_length, float)
    n = geometry.n_sections
    if not (kappa.shape[-1:] == phi.shape[-1:] == arc.shape[-1:] == (n,)):
        raise ValueError(f'expected {n} section(s) in the last axis of the configuration, '
                         f'got shapes {kappa.shape}, {phi.shape}, {arc.shape}')
    for name, value in (('curvature', kappa), ('bending_plane', phi), ('arc_length', arc)):
        if not np.all(np.isfinite(value)):
            first = float(value[~np.isfinite(value)][0])
            raise ValueError(f'{name} must be finite, got {first!r}')
    checks = (
        (kappa < 0, 'curvature', '1/m', 'must be >= 0'),
        (arc <= 0, 'arc_length', 'm', 'must be > 0'),
        (kappa * np.maximum.accumulate(geometry.cable_offset[::-1])[::-1] >= 1, 'curvature',
         '1/m', 'curvature * cable offset must be < 1'),
    )
    for bad, name, unit, rule in checks:
        if np.any(bad):
            index = tuple(int(i) for i in np.argwhere(bad)[0])
            value = (kappa if name == 'curvature' else arc)[index]
            raise ValueError(f'{name} of section {index[-1] + 1} = {float(value)!r} {unit} is not '
                             f'allowed: {rule}')
    a = kappa * arc * np.cos(phi)           # (..., N)
    b = kappa * arc * np.sin(phi)
    cos_b = np.cos(geometry.cable_angles).reshape(-1)      # (C,)
    sin_b = np.sin(geometry.cable_angles).reshape(-1)
    d_cable = geometry.cable_offset[geometry.cable_section]
    # pieces[..., k, c]: length of cable c inside section k; a cable counts sections <= its own.
    pieces = arc[..., :, None] - d_cable * (a[..., :, None] * cos_b + b[..., :, None] * sin_b)
    through = np.arange(n)[:, None] <= geometry.cable_section[None, :]      # (N, C)
    return np.sum(np.where(through, pieces, 0.0), axis=-2)


def geometry_from_params(section_count: int, cable_offset: Sequence[float],
                         cable_angles: Sequence[float]) -> CableGeometry:
    """Build the geometry from the ``robot.*`` parameters, checking the counts agree.

    Parameters
    ----------
    section_count : int
        ``robot.section_count``, >= 1.
    cable_offset : sequence of float, length section_count
        ``robot.cable_offset`` [m], each in [1e-4, 1].
    cable_angles : sequence of float, length 3 * section_count
        ``robot.cable_angles`` [rad], section-major, each in [-4 pi, 4 pi].

    Raises
    ------
    ValueError
        Counts that disagree, or a value that :class:`CableGeometry` refuses.
    """
    if int(section_count) != section_count or section_count < 1:
        raise ValueError(f'robot.section_count = {section_count!r} is not allowed: it must be '
                         'an integer >= 1')
    if len(cable_offset) != section_count:
        raise ValueError(f'robot.cable_offset has {len(cable_offset)} value(s) '
                         f'{list(cable_offset)}; robot.section_count = {section_count} needs '
                         f'one per section')
    if len(cable_angles) != CABLES_PER_SECTION * section_count:
        raise ValueError(f'robot.cable_angles has {len(cable_angles)} value(s); '
                         f'robot.section_count = {section_count} needs '
                         f'{CABLES_PER_SECTION * section_count} (three per section)')
    return CableGeometry(np.asarray(cable_offset, float), np.asarray(cable_angles, float))
