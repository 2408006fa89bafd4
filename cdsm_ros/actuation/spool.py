"""Spool mapping between motor angles and cable lengths.

One spool per motor: the cable length is ``L_i = L0_i - s_i r_i (theta_i - theta0_i)`` with
spool radius ``r_i`` [m], winding sign ``s_i`` (+1: a positive angle winds the cable onto the
spool and shortens it), rest length ``L0_i`` [m] at the zero angle ``theta0_i`` [rad].
Every function is vectorised over leading axes: arrays have shape ``(..., n_motors)``.

Limits are absolute. The motor angle limits are in the drives' encoder frame, and the cable
length range is the one the configuration gives (the image of the angle limits through the
configured mapping). :meth:`SpoolMapping.rezeroed` (``~/zero``) moves neither: it changes
only which angle is the rest length, so a command must lie inside both the angle limits and
the configured length range, and no sequence of zeros can wind a motor past its limit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence, Tuple

import numpy as np

from cdsm_ros.actuation.errors import ConfigError, LimitError
from cdsm_ros.numfmt import apart

#: Relative slack of the angle limits for lengths at the ends of the range (rounding only).
ANGLE_ROUNDING = 1e-9
#: Slack [rad] of the limits for a *measured* angle in :meth:`SpoolMapping.rezeroed`: the
#: drives report float32 turns (about 2e-7 rad of quantisation near 2 rad), so a drive held
#: exactly at its limit can read a hair past it.
MEASURED_ANGLE_SLACK = 1e-6


def _vector(name: str, value, n: Optional[int]) -> np.ndarray:
    arr = np.array(value, dtype=float).reshape(-1) if np.ndim(value) else None
    if arr is None:
        raise ConfigError(f'{name}: expected one value per motor, got the scalar {value!r}')
    if n is not None and arr.shape != (n,):
        raise ConfigError(f'{name}: expected {n} values (one per motor), got {arr.size}')
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f'{name}: values must be finite, got {arr.tolist()}')
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class SpoolMapping:
    """Per-motor spool geometry and angle limits.

    Parameters
    ----------
    radius : array-like, shape (n_motors,)
        Spool radius [m], > 0.
    winding_sign : array-like, shape (n_motors,)
        +1 or -1: +1 means a positive motor angle shortens the cable.
    rest_length : array-like, shape (n_motors,)
        Cable length at the zero angle [m], > 0.
    zero_angle : array-like, shape (n_motors,)
        Motor angle at which the cable has its rest length [rad].
    angle_min, angle_max : array-like, shape (n_motors,)
        Allowed motor angles [rad], inclusive, ``angle_min < angle_max``.
    names : sequence of str, optional
        Motor names used in error messages (default ``motor_1 ...``).
    length_min, length_max : array-like, shape (n_motors,), optional
        The configured (absolute) cable length range [m]; default: the image of the angle
        limits through this mapping. :meth:`rezeroed` passes it on unchanged.
    """

    radius: np.ndarray
    winding_sign: np.ndarray
    rest_length: np.ndarray
    zero_angle: np.ndarray
    angle_min: np.ndarray
    angle_max: np.ndarray
    names: Tuple[str, ...] = field(default=())
    length_min: Optional[np.ndarray] = None
    length_max: Optional[np.ndarray] = None

    def __post_init__(self):
        radius = _vector('spool_radius', self.radius, None)
        n = radius.size
        if n == 0:
            raise ConfigError('spool_radius: at least one motor is needed')
        values = {
            'radius': radius,
            'winding_sign': _vector('winding_sign', self.winding_sign, n),
            'rest_length': _vector('rest_length', self.rest_length, n),
            'zero_angle': _vector('zero_angle', self.zero_angle, n),
            'angle_min': _vector('angle_min', self.angle_min, n),
            'angle_max': _vector('angle_max', self.angle_max, n),
        }
        for key, arr in values.items():
            object.__setattr__(self, key, arr)
        names = tuple(self.names) or tuple(f'motor_{i + 1}' for i in range(n))
        if len(names) != n:
            raise ConfigError(f'names: expected {n} motor names, got {len(names)}')
        object.__setattr__(self, 'names', names)
        if np.any(radius <= 0.0):
            raise ConfigError(f'spool_radius must be > 0 m, got {radius.tolist()}')
        if not np.all(np.isin(self.winding_sign, (-1.0, 1.0))):
            raise ConfigError(f'winding_sign must be +1 or -1, got {self.winding_sign.tolist()}')
        if np.any(self.rest_length <= 0.0):
            raise ConfigError(f'rest_length must be > 0 m, got {self.rest_length.tolist()}')
        if np.any(self.angle_min >= self.angle_max):
            raise ConfigError(
                f'angle_min must be < angle_max, got {self.angle_min.tolist()} and '
                f'{self.angle_max.tolist()}')
        ends = self.angles_to_lengths(np.stack([self.angle_min, self.angle_max]))
        for key, default in (('length_min', ends.min(axis=0)), ('length_max', ends.max(axis=0))):
            value = getattr(self, key)
            object.__setattr__(self, key, default if value is None else _vector(key, value, n))
        length_min, length_max = self.length_limits
        if np.any(length_min >= length_max):
            raise ConfigError(f'length_min must be < length_max, got {length_min.tolist()}'
                              f' and {length_max.tolist()}')

    @property
    def length_limits(self) -> Tuple[np.ndarray, np.ndarray]:
        """The configured ``(length_min, length_max)`` [m], each (n_motors,)."""
        lo, hi = self.length_min, self.length_max
        if lo is None or hi is None:      # None only as arguments: __post_init__ sets both
            raise AssertionError('SpoolMapping.length_min/length_max not set')
        return lo, hi

    @property
    def n_motors(self) -> int:
        """Number of motors."""
        return int(self.radius.size)

    def _as_input(self, values, what: str, unit: str) -> np.ndarray:
        arr = np.asarray(values, dtype=float)
        if arr.ndim == 0 or arr.shape[-1] != self.n_motors:
            raise LimitError(
                f'expected {what} with shape (..., {self.n_motors}), got shape {arr.shape}')
        bad = ~np.isfinite(arr)
        if np.any(bad):
            idx = np.argwhere(bad)[0]
            raise LimitError(
                f'{what} of {self.names[idx[-1]]} is not finite: '
                f'{float(arr[tuple(idx)])!r} {unit}')
        return arr

    def angles_to_lengths(self, angles) -> np.ndarray:
        """Cable lengths from motor angles.

        Parameters
        ----------
        angles : array-like, shape (..., n_motors)
            Motor angles [rad].

        Returns
        -------
        lengths : ndarray, shape (..., n_motors)
            Cable lengths [m]. No limit check (measured angles may lie outside the limits).
        """
        theta = np.asarray(angles, dtype=float)
        return self.rest_length - self.winding_sign * self.radius * (theta - self.zero_angle)

    def lengths_to_angles(self, lengths) -> np.ndarray:
        """Motor angles from cable lengths (inverse of :meth:`angles_to_lengths`).

        Parameters
        ----------
        lengths : array-like, shape (..., n_motors)
            Cable lengths [m].

        Returns
        -------
        angles : ndarray, shape (..., n_motors)
            Motor angles [rad]. No limit check: see :meth:`check_angles`.
        """
        length = np.asarray(lengths, dtype=float)
        return self.zero_angle + (self.rest_length - length) / (self.winding_sign * self.radius)

    def length_range(self) -> Tuple[np.ndarray, np.ndarray]:
        """Shortest and longest cable length a command may ask for, each (n_motors,) [m].

        The configured length range, cut to what the angle limits allow through the current
        mapping (after a :meth:`rezeroed` the two differ).
        """
        ends = self.angles_to_lengths(np.stack([self.angle_min, self.angle_max]))
        length_min, length_max = self.length_limits
        return np.maximum(ends.min(axis=0), length_min), np.minimum(ends.max(axis=0), length_max)

    def angle_range(self) -> Tuple[np.ndarray, np.ndarray]:
        """Lowest and highest motor angle a command may ask for, each (n_motors,) [rad].

        The angle limits, cut to the angles of the configured length range.
        """
        ends = self.lengths_to_angles(np.stack(self.length_limits))
        return (np.maximum(ends.min(axis=0), self.angle_min),
                np.minimum(ends.max(axis=0), self.angle_max))

    def velocities_to_length_rates(self, velocities) -> np.ndarray:
        """Cable length rates [m/s] from motor velocities [rad/s], shape (..., n_motors)."""
        # + 0.0 turns -0.0 into 0.0 (a still motor should not print as '-0.0 m/s').
        return -self.winding_sign * self.radius * np.asarray(velocities, dtype=float) + 0.0

    def check_angles(self, angles) -> np.ndarray:
        """Validate motor angles against shape, finiteness and the limits.

        Parameters
        ----------
        angles : array-like, shape (..., n_motors)
            Motor angles [rad].

        Returns
        -------
        angles : ndarray, shape (..., n_motors)
            The angles as float64.

        Raises
        ------
        LimitError
            (a ValueError) naming the first offending motor, its value and the allowed range.
        """
        theta = self._as_input(angles, 'motor angle', 'rad')
        lo, hi = self.angle_range()
        slack = self._slack()
        bad = (theta < lo - slack) | (theta > hi + slack)
        if np.any(bad):
            idx = tuple(np.argwhere(bad)[0])
            i = idx[-1]
            value, low, high = apart(theta[idx], lo[i], hi[i])
            raise LimitError(
                f'motor angle of {self.names[i]} is {value} rad, outside the allowed '
                f'range [{low}, {high}] rad' + self._cut_note(i))
        return np.clip(theta, lo, hi)

    def _slack(self) -> np.ndarray:
        # The ends of the ranges map onto each other only to rounding: accept them.
        return ANGLE_ROUNDING * np.maximum(1.0, np.maximum(np.abs(self.angle_min),
                                                           np.abs(self.angle_max)))

    def _cut_note(self, i: int) -> str:
        lo, hi = self.angle_range()
        length_min, length_max = self.length_limits
        if lo[i] > self.angle_min[i] or hi[i] < self.angle_max[i]:
            return (f' (angle limits [{self.angle_min[i]:.6g}, {self.angle_max[i]:.6g}] rad cut '
                    f'to the configured cable lengths [{length_min[i]:.6g}, '
                    f'{length_max[i]:.6g}] m)')
        return ''

    def angles_for_lengths(self, lengths) -> np.ndarray:
        """Validate cable lengths and return the motor angles that produce them.

        Parameters
        ----------
        lengths : array-like, shape (..., n_motors)
            Cable lengths [m].

        Returns
        -------
        angles : ndarray, shape (..., n_motors)
            Motor angles [rad], inside the limits.

        Raises
        ------
        LimitError
            Naming the cable length and the motor angle it would need, with the allowed
            length range.
        """
        length = self._as_input(lengths, 'cable length', 'm')
        theta = self.lengths_to_angles(length)
        lo, hi = self.angle_range()
        slack = self._slack()
        bad = (theta < lo - slack) | (theta > hi + slack)
        if np.any(bad):
            idx = tuple(np.argwhere(bad)[0])
            i = idx[-1]
            shortest, longest = self.length_range()
            angle, low, high = apart(theta[idx], lo[i], hi[i])
            value, short, long = apart(length[idx], shortest[i], longest[i])
            raise LimitError(
                f'cable length {value} m for {self.names[i]} needs the motor angle {angle} '
                f'rad, outside [{low}, {high}] rad (lengths [{short}, {long}] m)')
        return np.clip(theta, lo, hi)

    def rezeroed(self, angles) -> 'SpoolMapping':
        """Return a mapping in which ``angles`` are the zero angles (the rest lengths).

        The angle limits and the configured cable length range stay where they are
        (absolute limits): commands after the zero must lie inside both.

        Parameters
        ----------
        angles : array-like, shape (n_motors,)
            Current motor angles [rad], finite.

        Raises
        ------
        LimitError
            A non-finite angle, an angle outside the limits, or a current cable length
            (through this mapping) outside the configured length range: the robot is not
            where its limits allow, and zeroing there would hide it.
        """
        theta = self._as_input(angles, 'motor angle', 'rad').reshape(self.n_motors)
        lo, hi = self.angle_range()
        slack = np.maximum(self._slack(), MEASURED_ANGLE_SLACK)
        bad = np.flatnonzero((theta < lo - slack) | (theta > hi + slack))
        if bad.size:
            i = int(bad[0])
            now = float(self.angles_to_lengths(theta)[i])
            value, low, high = apart(theta[i], lo[i], hi[i])
            length_min, length_max = self.length_limits
            raise LimitError(
                f'{self.names[i]} is at {value} rad (cable {now:.6g} m), outside the '
                f'allowed [{low}, {high}] rad (angle limits '
                f'[{self.angle_min[i]:.6g}, {self.angle_max[i]:.6g}] rad, cable lengths '
                f'[{length_min[i]:.6g}, {length_max[i]:.6g}] m): move it back '
                'inside before zeroing')
        return SpoolMapping(
            radius=self.radius, winding_sign=self.winding_sign, rest_length=self.rest_length,
            zero_angle=theta, angle_min=self.angle_min, angle_max=self.angle_max,
            names=self.names, length_min=self.length_min, length_max=self.length_max)

    @classmethod
    def uniform(cls, n_motors: int, radius: float, rest_length: float,
                angle_limit: float, names: Sequence[str] = ()) -> 'SpoolMapping':
        """Build a mapping with the same spool on every motor (tests, examples)."""
        ones = np.ones(n_motors)
        return cls(radius=radius * ones, winding_sign=ones, rest_length=rest_length * ones,
                   zero_angle=0.0 * ones, angle_min=-angle_limit * ones,
                   angle_max=angle_limit * ones, names=tuple(names))
