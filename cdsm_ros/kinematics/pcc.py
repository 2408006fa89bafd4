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

The closed forms are 0/0 at ``kappa = 0``; here they are written with ``sinc`` so that they
are exact and smooth through zero curvature (a straight section is a pure translation by l).
"""

from __future__ import annotations

from typing import NamedTuple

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


def _sinc(x: np.ndarray) -> np.ndarray:
    """sin(x) / x, exact and smooth at 0 (numpy's sinc is sin(pi x) / (pi x))."""
    return np.sinc(x / np.pi)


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
        SE(3) transforms; broadcast over the three inputs.
    """
    kappa, phi, length = np.broadcast_arrays(
        np.asarray(curvature, float), np.asarray(bending_plane, float),
        np.asarray(arc_length, float))
    theta = kappa * length
    c, s = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    # (1 - cos(theta)) / kappa = l * (theta / 2) * sinc(theta / 2)^2 and
    # sin(theta) / kappa = l * sinc(theta): no division by kappa anywhere.
    radial = length * 0.5 * theta * _sinc(0.5 * theta) ** 2
    axial = length * _sinc(theta)
    vers = 1.0 - ct
    out = np.zeros(kappa.shape + (4, 4))
    out[..., 0, 0] = 1.0 - c * c * vers
    out[..., 0, 1] = -c * s * vers
    out[..., 0, 2] = c * st
    out[..., 1, 0] = -c * s * vers
    out[..., 1, 1] = 1.0 - s * s * vers
    out[..., 1, 2] = s * st
    out[..., 2, 0] = -c * st
    out[..., 2, 1] = -s * st
    out[..., 2, 2] = ct
    out[..., 0, 3] = c * radial
    out[..., 1, 3] = s * radial
    out[..., 2, 3] = axial
    out[..., 3, 3] = 1.0
    return out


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
    local = arc_transform(config.curvature, config.bending_plane, config.arc_length)
    out = np.empty_like(local)
    out[..., 0, :, :] = local[..., 0, :, :]
    for k in range(1, local.shape[-3]):  # a loop over sections, never over samples
        out[..., k, :, :] = out[..., k - 1, :, :] @ local[..., k, :, :]
    return out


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
    n = int(samples_per_section)
    fractions = np.arange(1, n + 1) / n                       # (n,)
    kappa = np.asarray(config.curvature, float)[..., None]   # (..., N, 1)
    phi = np.asarray(config.bending_plane, float)[..., None]
    length = np.asarray(config.arc_length, float)[..., None] * fractions
    local = arc_transform(kappa, phi, length)                 # (..., N, n, 4, 4)
    ends = section_transforms(config)                         # (..., N, 4, 4)
    n_sections = local.shape[-4]
    batch = local.shape[:-4]
    out = np.empty(batch + (1 + n_sections * n, 4, 4))
    out[..., 0, :, :] = np.eye(4)
    for k in range(n_sections):
        poses = local[..., k, :, :, :]
        if k > 0:
            poses = ends[..., k - 1, None, :, :] @ poses
        out[..., 1 + k * n:1 + (k + 1) * n, :, :] = poses
    return out
