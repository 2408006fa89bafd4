"""Cable lengths in the wrong unit: a check that names the likely mistake (numpy only).

Cable lengths given in millimetres where metres are expected (``cdsm fk 90 70 85`` without
``--units mm``) are numbers the model accepts: a 90 m robot with a 600 rad bend. This module
says when lengths are far outside what the configured robot can have and which unit would
put them inside it. The result is only a warning: the callers still compute the model.

What the robot can have is, in this order:

- the cable length range of the actuation (``length_range``, e.g. the spool mapping's
  :meth:`~cdsm_ros.actuation.spool.SpoolMapping.length_range`, passed in by the caller: this
  package knows nothing of actuation): plausible lengths lie within a factor
  :data:`RANGE_FACTOR` of ``[min, max]``;
- without a range, the cable offset ``d`` of each section: plausible lengths are at most
  :data:`OFFSET_FACTOR` times the largest ``d`` and at least ``min(d) / OFFSET_FACTOR``, and
  the bend angles (when given) at most :data:`BEND_MAX`.

A unit is suggested when the lengths scaled to it are plausible (:data:`UNIT_SCALES`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional, Sequence, Tuple

import numpy as np

#: Plausible lengths lie within this factor of the actuation's cable length range.
RANGE_FACTOR = 10.0
#: Without a range: plausible lengths are at most this times the largest cable offset d
#: (and at least the smallest d divided by it).
OFFSET_FACTOR = 100.0
#: Without a range: largest plausible bend angle of a section [rad] (two full turns).
BEND_MAX = 4 * np.pi
#: Units a suggestion may name: name -> metres per unit (the units of ``cdsm --units``; the
#: common mistake is a factor 1000).
UNIT_SCALES = {'m': 1.0, 'mm': 1e-3}


@dataclass(frozen=True)
class UnitMistake:
    """Cable lengths that look given in the wrong unit.

    Attributes
    ----------
    cause : str
        A short key of the cause, the same for every input with the same mistake
        (``'<unit given>-><unit suggested>:<range|offset>'``), for throttling per cause.
    unit : str
        Unit the lengths were given in.
    suggested : str or None
        The unit that would make them plausible (None: no unit of :data:`UNIT_SCALES` does).
    text : str
        The warning without the suggestion.
    """

    cause: str
    unit: str
    suggested: Optional[str]
    text: str

    def message(self, hint: Callable[[str], str] = lambda u: f'lengths in {u}') -> str:
        """Return the warning, ending in ``did you mean <hint(suggested)>?`` if any.

        Parameters
        ----------
        hint : callable
            Turns the suggested unit into the caller's words (``lambda u: f'--units {u}'``).
        """
        if self.suggested is None:
            return f'{self.text}: check the unit and the robot parameters'
        return f'{self.text}: did you mean {hint(self.suggested)}?'


def _fmt(value: float) -> str:
    return f'{float(value):.6g}'


def _fmt_list(values) -> str:
    return '[' + ', '.join(_fmt(v) for v in np.asarray(values, float).reshape(-1)) + ']'


def _ratio(x: float) -> str:
    """Format a ratio: a power of ten as ``1000x`` / ``1/1000``, else 3 digits."""
    exponent = np.log10(x)
    if abs(exponent - round(exponent)) < 1e-9:
        n = int(round(exponent))
        return f'{10 ** n}x' if n >= 0 else f'1/{10 ** -n}'
    return f'{x:.0f}x' if x >= 100 else f'{x:.3g}x'


def check_length_scale(lengths, cable_offset, length_range: Optional[Tuple] = None,
                       bend_angle=None, unit: str = 'm') -> Optional[UnitMistake]:
    """Say whether cable lengths look given in the wrong unit; None when they look right.

    Parameters
    ----------
    lengths : array-like, shape (n_cables,)
        Cable lengths as given, in ``unit``.
    cable_offset : array-like, shape (n_sections,)
        Cable offset d of each section [m].
    length_range : (array-like, array-like), optional
        Shortest and longest cable length the actuation allows [m], each a scalar or shape
        (n_cables,). Without it the check is relative to ``cable_offset``.
    bend_angle : array-like, shape (n_sections,), optional
        Bend angles the model gives for ``lengths`` [rad] (only used without a range; they
        scale with the lengths, so a suggestion is checked with them scaled too).
    unit : str
        Unit of ``lengths``, a key of :data:`UNIT_SCALES`.

    Returns
    -------
    UnitMistake or None
        The mistake, or None when the lengths are plausible (or not all finite and positive,
        which the model refuses with its own reason).
    """
    given = np.asarray(lengths, dtype=float).reshape(-1)
    scale = UNIT_SCALES[unit]
    if given.size == 0 or not np.all(np.isfinite(given)) or np.any(given <= 0):
        return None
    d = np.asarray(cable_offset, dtype=float).reshape(-1)
    bend = None if bend_angle is None else np.abs(np.asarray(bend_angle, float)).reshape(-1)
    if length_range is not None:
        lo = float(np.min(length_range[0]))
        hi = float(np.max(length_range[1]))

        def plausible(metres: np.ndarray, factor: float) -> bool:    # factor: unused here
            return bool(lo / RANGE_FACTOR <= metres.min() and metres.max() <= hi * RANGE_FACTOR)
    else:
        def plausible(metres: np.ndarray, factor: float) -> bool:
            if metres.max() > OFFSET_FACTOR * d.max() or metres.min() < d.min() / OFFSET_FACTOR:
                return False
            return bend is None or not bend.size or bool(bend.max() * factor <= BEND_MAX)

    metres = given * scale
    if plausible(metres, 1.0):
        return None
    suggested = None
    for name, s in UNIT_SCALES.items():
        if name != unit and plausible(given * s, s / scale):
            suggested = name
            break
    shown = _fmt_list(given)
    if length_range is not None:
        mid = np.sqrt(lo * hi)
        ratio = _ratio(scale / UNIT_SCALES[suggested]) if suggested else \
            _ratio(float(np.exp(np.mean(np.log(metres)))) / mid)
        text = (f"cable lengths {shown} {unit} are {ratio} the robot's range "
                f'{_fmt_list([lo / scale, hi / scale])} {unit}')
        kind = 'range'
    else:
        parts = [f'cable lengths {shown} {unit}']
        if metres.max() > OFFSET_FACTOR * d.max():
            parts.append(f'are {_ratio(metres.max() / d.max())} the cable offset '
                         f'd = {_fmt(d.max() / scale)} {unit}')
        elif metres.min() < d.min() / OFFSET_FACTOR:
            parts.append(f'are {_ratio(metres.min() / d.min())} of the cable offset '
                         f'd = {_fmt(d.min() / scale)} {unit}')
        if bend is not None and bend.size and bend.max() > BEND_MAX:
            parts.append(f'give a bend angle of {_fmt(bend.max())} rad '
                         f'(more than {_fmt(BEND_MAX / (2 * np.pi))} turns)')
        text = parts[0] + ' ' + ' and '.join(parts[1:])
        kind = 'offset'
    return UnitMistake(f'{unit}->{suggested}:{kind}', unit, suggested, text)


def range_for(lengths: Sequence, length_range: Optional[Tuple]) -> Optional[Tuple]:
    """Return ``length_range`` if it has one value per cable of ``lengths`` (else None).

    Parameters
    ----------
    lengths : sequence, length n_cables
        Cable lengths.
    length_range : (array-like, array-like) or None
        Shortest and longest lengths [m], each a scalar or one value per actuated cable.
    """
    if length_range is None:
        return None
    lo = np.asarray(length_range[0], float).reshape(-1)
    hi = np.asarray(length_range[1], float).reshape(-1)
    n = len(lengths)
    if lo.size not in (1, n) or hi.size not in (1, n):
        return None
    return lo, hi
