"""Robot-independent mapping of the piecewise constant curvature (PCC) model.

Configuration space -> task space (paper section 3.1.1, Webster & Jones 2010). Each section
is a circular arc with curvature ``kappa`` [1/m], bending-plane angle ``phi`` [rad] and arc
length ``l`` [m]; its end frame relative to its base is

    p = (cos(phi) (1 - cos(kappa l)) / kappa, sin(phi) (1 - cos(kappa l)) / kappa,
         sin(kappa l) / kappa)
    R = Rz(phi) Ry(kappa l) Rz(-phi)

the no-twist frame: carried along the arc without spinning about the backbone, with its z
axis along the backbone tangent. Sections chain: section k's ``(kappa, phi, l)`` are
expressed in the frame at the end of section k - 1.

The closed forms are 0/0 at ``kappa = 0``; here they are written with ``sin(theta) / theta``
and the half-angle tangent ``w = tan(theta / 2)`` (sin = 2 w / (1 + w^2), 1 - cos = w sin) so
that they are exact and smooth through zero curvature (a straight section is a pure
translation by l), with no division by kappa.

Speed: every transform is computed entry by entry over contiguous arrays of samples (layout
(4, 4, ...)), in blocks of :data:`BLOCK` samples that stay in cache, and returned as a view
in the (..., 4, 4) shape; the transforms of many samples are therefore not C-contiguous.
One tangent replaces a sine and a cosine, and the forward model takes cos and sin of phi
from the cable solve (see :class:`FrameWriter`).
"""

from __future__ import annotations

from typing import Iterator, NamedTuple, Optional, Sequence, Tuple

import numpy as np


class Configuration(NamedTuple):
    """Arc parameters of every section, batched.

    Attributes
    ----------
    curvature : numpy.ndarray, shape (..., n_sections)
        kappa [1/m], >= 0 when it comes from cable lengths.
    bending_plane : numpy.ndarray, shape (..., n_sections)
        phi [rad], angle of the bending plane from the section's base x axis, in (-pi, pi];
        0 for a straight section (undefined there, fixed by convention).
    arc_length : numpy.ndarray, shape (..., n_sections)
        l [m], length of the backbone of each section.
    """

    curvature: np.ndarray
    bending_plane: np.ndarray
    arc_length: np.ndarray

    @property
    def bend_angle(self) -> np.ndarray:
        """Bend angle theta = kappa * l [rad], shape (..., n_sections)."""
        return self.curvature * self.arc_length

    @property
    def n_sections(self) -> int:
        """Number of sections."""
        return int(np.shape(self.curvature)[-1])


#: Samples per block of the transforms (and of the cable solve): one block's temporaries, about
#: twenty arrays of BLOCK floats, stay in a core's L2 cache, which makes each pass over them
#: about twice as fast as over whole arrays of 1e6 samples.
BLOCK = 16384
#: The fewest samples per block, whatever the number of sections (numpy's cost per call).
_BLOCK_MIN = 2048
#: Below this |theta| [rad], sin(theta) / theta is 1 in double precision (1 - theta^2 / 6 rounds
#: to 1); the quotient would be 0 / 0 at 0 and lose digits for subnormal theta.
_SINC_ONE = 1e-8
#: Below this many samples in a block, sections chain by np.matmul of whole 4x4 arcs (fewer
#: numpy calls); from it on, by the elementwise product of _write_composed (fewer passes).
_MATMUL_BELOW = 64
_EYE = np.eye(4)
_EYE.setflags(write=False)


class Bends(NamedTuple):
    """Arc parameters laid out for the transforms: sections first, samples flattened.

    Every array has shape (n_sections, n_samples) with contiguous rows, so each step of the
    transforms is one pass over contiguous memory per section.

    Attributes
    ----------
    theta : numpy.ndarray
        Bend angle kappa * l [rad].
    cos_phi, sin_phi : numpy.ndarray
        cos and sin of the bending-plane angle phi; any finite values where theta is 0 (they
        only multiply zeros there).
    arc_length : numpy.ndarray
        l [m].
    inverse : numpy.ndarray, optional
        1 / theta where theta > 0 (any finite value where theta is 0), when the caller has it:
        it saves a division.
    """

    theta: np.ndarray
    cos_phi: np.ndarray
    sin_phi: np.ndarray
    arc_length: np.ndarray
    inverse: Optional[np.ndarray] = None

    def block(self, samples: slice) -> 'Bends':
        """Return the bends of a slice of the samples (views)."""
        inverse = None if self.inverse is None else self.inverse[:, samples]
        return Bends(self.theta[:, samples], self.cos_phi[:, samples],
                     self.sin_phi[:, samples], self.arc_length[:, samples], inverse)


def blocks(count: int, sections: int = 1) -> Iterator[slice]:
    """Yield the slices of ``range(count)`` in blocks of ``BLOCK / sections`` samples.

    A block's arrays grow with the sections, so its samples shrink to keep them in cache.
    """
    size = max(BLOCK // max(int(sections), 1), _BLOCK_MIN)
    for start in range(0, count, size):
        yield slice(start, min(start + size, count))


def bends_of(config: Configuration) -> Bends:
    """Lay out a configuration (fields of shape (..., n_sections)) as :class:`Bends`."""
    kappa, phi, length = np.broadcast_arrays(
        np.asarray(config.curvature, float), np.asarray(config.bending_plane, float),
        np.asarray(config.arc_length, float))
    n = kappa.shape[-1]
    kappa, phi, length = (np.ascontiguousarray(x.reshape(-1, n).T) for x in (kappa, phi, length))
    return Bends(kappa * length, np.cos(phi), np.sin(phi), length)


def _bend_terms(theta: np.ndarray, length: np.ndarray, inverse: Optional[np.ndarray] = None
                ) -> Tuple[np.ndarray, ...]:
    """Return sin(theta), 1 - cos(theta), sin(theta) / kappa and (1 - cos(theta)) / kappa.

    All four come from one tangent of the half angle, w = tan(theta / 2) (np.tan costs a
    fraction of np.sin plus np.cos): sin = 2 w / (1 + w^2), 1 - cos = w sin (no cancellation
    near 0), and the lengths are l sin(theta) / theta and w times that (no division by kappa,
    exact through kappa = 0). Shapes broadcast; every result has the shape of ``theta * length``.
    ``inverse``, 1 / theta where theta > 0, replaces the division by theta.
    """
    w = np.multiply(theta, 0.5)
    np.tan(w, out=w)
    st = np.multiply(w, w)
    st += 1.0
    np.divide(w, st, out=st)
    st *= 2.0
    vers = np.multiply(w, st)
    if inverse is not None:
        axial = np.multiply(st, inverse)
    else:
        with np.errstate(divide='ignore', invalid='ignore'):  # 0 / 0 is replaced just below
            axial = np.divide(st, theta)
    if theta.size and not theta.min() >= _SINC_ONE:        # one reduction for bent samples
        small = np.abs(theta) < _SINC_ONE
        axial[small] = 1.0
    axial *= length
    radial = np.multiply(w, axial)
    return st, vers, axial, radial


def _write_arc(out: np.ndarray, c: np.ndarray, s: np.ndarray,
               terms: Sequence[np.ndarray]) -> None:
    """Write arc transforms into ``out`` of shape (4, 4, ...), zero in row 3.

    ``R = Rz(phi) Ry(theta) Rz(-phi) = I + sin(theta) K + (1 - cos(theta)) K^2`` with
    ``K = [[0, 0, c], [0, 0, s], [-c, -s, 0]]``, c = cos(phi), s = sin(phi). Row 3's zeros are
    left as they are: a zeroed array costs nothing where it is never written.
    """
    st, vers, axial, radial = terms
    cv = np.multiply(c, vers)
    np.multiply(c, cv, out=out[0, 0])
    np.subtract(1.0, out[0, 0], out=out[0, 0])
    np.multiply(s, cv, out=out[0, 1])
    np.negative(out[0, 1], out=out[0, 1])
    out[1, 0] = out[0, 1]
    np.subtract(1.0, vers, out=out[2, 2])
    # 1 - s^2 vers = cos(theta) + c^2 vers = R22 + 1 - R00 (c^2 + s^2 = 1 to rounding).
    np.subtract(out[2, 2], out[0, 0], out=out[1, 1])
    out[1, 1] += 1.0
    np.multiply(c, st, out=out[0, 2])
    np.multiply(s, st, out=out[1, 2])
    np.negative(out[0, 2], out=out[2, 0])
    np.negative(out[1, 2], out=out[2, 1])
    np.multiply(c, radial, out=out[0, 3])
    np.multiply(s, radial, out=out[1, 3])
    out[2, 3] = axial
    out[3, 3] = 1.0


def _write_composed(out: np.ndarray, prev: np.ndarray, c: np.ndarray, s: np.ndarray,
                    terms: Sequence[np.ndarray]) -> None:
    """Write ``prev @ arc`` into ``out`` of shape (4, 4, ...), zero in row 3.

    ``prev`` is (3, 4, ...) or (4, 4, ...) and broadcasts. With the columns r0, r1, r2 of its
    rotation, m = c r0 + s r1 and n = sin(theta) r2 + (1 - cos(theta)) m, the product
    ``R (I + sin K + vers K^2)`` is ``[r0 - c n, r1 - s n, cos(theta) r2 + sin(theta) m]`` and
    the position is ``p + radial m + axial r2``: fewer passes than a general 4x4 product, and m
    is computed once per section, not per backbone sample.
    """
    st, vers, axial, radial = terms
    r0, r1, r2, p = prev[:3, 0], prev[:3, 1], prev[:3, 2], prev[:3, 3]
    m = np.multiply(r0, c)
    m += r1 * s
    n = np.multiply(r2, st)
    n += m * vers
    np.multiply(n, c, out=out[:3, 0])
    np.subtract(r0, out[:3, 0], out=out[:3, 0])
    np.multiply(n, s, out=out[:3, 1])
    np.subtract(r1, out[:3, 1], out=out[:3, 1])
    np.multiply(r2, np.subtract(1.0, vers), out=out[:3, 2])
    np.multiply(m, st, out=n)
    out[:3, 2] += n
    np.multiply(m, radial, out=out[:3, 3])
    np.multiply(r2, axial, out=n)
    out[:3, 3] += n
    out[:3, 3] += p
    out[3, 3] = 1.0


def arc_transform(curvature, bending_plane, arc_length) -> np.ndarray:
    """Compute the transform of the end of a constant-curvature arc, relative to its base.

    Parameters
    ----------
    curvature : array-like, shape (...)
        kappa [1/m].
    bending_plane : array-like, shape (...)
        phi [rad].
    arc_length : array-like, shape (...)
        l [m] (any s in [0, l] gives the pose at arc length s).

    Returns
    -------
    numpy.ndarray, shape (..., 4, 4)
        SE(3) transforms; broadcast over the three inputs. A view of an array laid out
        (4, 4, ...), each entry contiguous over the transforms (not C-contiguous for more
        than one transform).
    """
    kappa, phi, length = np.broadcast_arrays(
        np.asarray(curvature, float), np.asarray(bending_plane, float),
        np.asarray(arc_length, float))
    shape = kappa.shape
    kappa, phi, length = (x.reshape(-1) for x in (kappa, phi, length))
    out = np.zeros((4, 4, kappa.size))
    _write_arc(out, np.cos(phi), np.sin(phi), _bend_terms(kappa * length, length))
    return out.transpose(2, 0, 1).reshape(shape + (4, 4))


def _per_pose(x: np.ndarray) -> np.ndarray:
    """View (n, B) as (B, n, 1): one value per section, broadcast over its poses."""
    return x.T[..., None]


def _write_backbone(out: np.ndarray, ends: np.ndarray, bends: Bends, samples: int) -> None:
    """Write the poses of a block, out (4, 4, B, 1 + n * samples), base first, zero in row 3.

    ``ends`` (n, 4, 4, B) are the block's section ends.
    """
    n, count = ends.shape[0], out.shape[2]
    fractions = np.arange(1, samples + 1) / samples
    terms = _bend_terms(_per_pose(bends.theta) * fractions,
                        _per_pose(bends.arc_length) * fractions)
    out[:, :, :, 0] = _EYE[:, :, None]
    # Each section's poses start from the end of the section below (the base for the first).
    prev = np.empty((3, 4, count, n, 1))
    prev[:, :, :, 0, 0] = _EYE[:3, :, None]
    prev[:, :, :, 1:, 0] = ends[:-1, :3].transpose(1, 2, 3, 0)
    poses = out[..., 1:].reshape(4, 4, count, n, samples)   # a view: splits the last axis
    _write_composed(poses, prev, _per_pose(bends.cos_phi), _per_pose(bends.sin_phi), terms)


def _write_few(ends: np.ndarray, path: Optional[np.ndarray], bends: Bends,
               samples: int) -> None:
    """Write a small block by whole 4x4 products (fewer numpy calls than the entrywise way).

    The arcs of every backbone pose are computed at once (the last of each section is the
    section's own arc), the section ends chain by np.matmul, and each pose is the end of
    the section below times its arc. ``ends`` (n, 4, 4, B), ``path`` (4, 4, B, 1 + n *
    samples) or None (then ``samples`` is 1: the arcs are the sections').
    """
    n, count = ends.shape[0], ends.shape[-1]
    theta, length = bends.theta[..., None], bends.arc_length[..., None]     # (n, B, 1)
    inverse = None if bends.inverse is None else bends.inverse[..., None]
    if samples > 1:
        fractions = np.arange(1, samples + 1) / samples
        theta, length, inverse = theta * fractions, length * fractions, None
    arcs = np.zeros((4, 4, n, count, samples))
    _write_arc(arcs, bends.cos_phi[..., None], bends.sin_phi[..., None],
               _bend_terms(theta, length, inverse))
    local = arcs.transpose(2, 3, 4, 0, 1)                       # (n, B, samples, 4, 4)
    chained = ends.transpose(0, 3, 1, 2)                        # (n, B, 4, 4) views
    chained[0] = local[0, :, -1]
    for k in range(1, n):  # a loop over sections, never over samples
        np.matmul(chained[k - 1], local[k, :, -1], out=chained[k])
    if path is None:
        return
    path[:, :, :, 0] = _EYE[:, :, None]
    prev = np.empty((n, count, 1, 4, 4))
    prev[0] = _EYE
    prev[1:, :, 0] = chained[:-1]
    poses = path[..., 1:].reshape(4, 4, count, n, samples)     # a view: splits the last axis
    np.matmul(prev, local, out=poses.transpose(3, 2, 4, 0, 1))


class FrameWriter:
    """Section end frames and backbone poses of many samples, written block by block.

    The cable solve feeds it one block of :class:`Bends` at a time (see
    :func:`cdsm_ros.kinematics.cables.configuration_from_lengths`), so the transforms read
    the solve's arrays while they are still in cache.

    Parameters
    ----------
    n_sections : int
        Number of sections.
    samples_per_section : int, optional
        Backbone poses per section (>= 1, not checked here); None for no backbone.
    """

    def __init__(self, n_sections: int, samples_per_section: Optional[int] = None) -> None:
        self._n = int(n_sections)
        self._samples = None if samples_per_section is None else int(samples_per_section)
        self._batch: Tuple[int, ...] = ()
        self._ends = np.zeros((self._n, 4, 4, 0))
        self._path: Optional[np.ndarray] = None

    def start(self, batch: Tuple[int, ...]) -> None:
        """Allocate the results for samples of shape ``batch``."""
        count = int(np.prod(batch, dtype=np.int64))
        self._batch = tuple(batch)
        # Zeros: row 3's zeros are never written, and untouched zero pages cost nothing.
        self._ends = np.zeros((self._n, 4, 4, count))
        if self._samples is not None:
            self._path = np.zeros((4, 4, count, 1 + self._n * self._samples))

    def write(self, samples: slice, bends: Bends) -> None:
        """Compute the frames of the samples ``samples`` (flat indices), bends of shape (n, B)."""
        ends = self._ends[..., samples]
        path = None if self._path is None else self._path[:, :, samples]
        if ends.shape[-1] < _MATMUL_BELOW and (self._n > 1 or path is not None):
            _write_few(ends, path, bends, self._samples or 1)
            return
        terms = _bend_terms(bends.theta, bends.arc_length, bends.inverse)
        _write_arc(ends[0], bends.cos_phi[0], bends.sin_phi[0], [t[0] for t in terms])
        for k in range(1, self._n):  # a loop over sections, never over samples
            _write_composed(ends[k], ends[k - 1], bends.cos_phi[k], bends.sin_phi[k],
                            [t[k] for t in terms])
        if path is not None and self._samples is not None:
            _write_backbone(path, ends, bends, self._samples)

    def result(self) -> Tuple[np.ndarray, Optional[np.ndarray]]:
        """Return the section ends and the backbone (None when not asked for).

        Returns
        -------
        section_ends : numpy.ndarray, shape (*batch, n_sections, 4, 4)
            See :func:`section_transforms`.
        backbone : numpy.ndarray, shape (*batch, 1 + n_sections * samples, 4, 4) or None
            See :func:`backbone_transforms`.

        Both are views of arrays laid out entry first, each entry contiguous over the samples
        (copying them into C-contiguous (..., 4, 4) arrays would cost more than computing them).
        """
        ends = self._ends.transpose(3, 0, 1, 2).reshape(
            self._batch + (self._n, 4, 4))
        if self._path is None:
            return ends, None
        path = self._path.transpose(2, 3, 0, 1)
        return ends, path.reshape(self._batch + path.shape[-3:])


def frames(bends: Bends, batch: Tuple[int, ...], samples_per_section: Optional[int] = None
           ) -> Tuple[np.ndarray, Optional[np.ndarray]]:
    """Compute the section end frames and, if asked, the backbone poses of :class:`Bends`.

    ``batch`` is the sample shape of the results (``prod(batch)`` samples); the results are
    those of :meth:`FrameWriter.result`.
    """
    writer = FrameWriter(bends.theta.shape[0], samples_per_section)
    writer.start(batch)
    for samples in blocks(bends.theta.shape[1], bends.theta.shape[0]):
        writer.write(samples, bends.block(samples))
    return writer.result()


def section_transforms(config: Configuration) -> np.ndarray:
    """Compute the frame at the end of every section, in the base frame.

    Parameters
    ----------
    config : Configuration
        Arc parameters, each of shape (..., n_sections).

    Returns
    -------
    numpy.ndarray, shape (..., n_sections, 4, 4)
        ``out[..., k, :, :]`` is the frame at the end of section k (the last is the tip).
    """
    return frames(bends_of(config), _batch_of(config))[0]


def _batch_of(config: Configuration) -> Tuple[int, ...]:
    return np.broadcast_shapes(*(np.shape(x) for x in config))[:-1]


def tip_transform(config: Configuration) -> np.ndarray:
    """Return the tip transform in the base frame, shape (..., 4, 4)."""
    return section_transforms(config)[..., -1, :, :]


def backbone_transforms(config: Configuration, samples_per_section: int) -> np.ndarray:
    """Sample poses along the backbone, base first, tip last.

    Parameters
    ----------
    config : Configuration
        Arc parameters, each of shape (..., n_sections).
    samples_per_section : int
        Poses per section, >= 1, evenly spaced in arc length; the last of each section is
        that section's end.

    Returns
    -------
    numpy.ndarray, shape (..., 1 + n_sections * samples_per_section, 4, 4)
        The base frame (identity) then the poses of each section in order; every pose has
        its z axis along the backbone tangent.
    """
    if int(samples_per_section) < 1 or int(samples_per_section) != samples_per_section:
        raise ValueError(
            f'samples_per_section must be an integer >= 1, got {samples_per_section!r}')
    backbone = frames(bends_of(config), _batch_of(config), int(samples_per_section))[1]
    assert backbone is not None
    return backbone
