"""Numbers in messages: enough digits to show why a value is refused, and no float noise.

``repr`` of a float prints every digit of its binary value (``0.10500000000000001``,
``-2.49999997982897``), ``:.6g`` can hide why a value was refused (``2.0000001`` outside
``[-2, 2]`` prints as ``2``). :func:`apart` gives a value and the limits it is compared with
the fewest significant digits, from 6 up to 17 (enough for every float64), at which the
printed numbers keep every relation of the true ones (smaller, equal, larger) and differ
where the true ones differ. No rclpy, no numpy needed.
"""

from __future__ import annotations

import math
from typing import List

#: Fewest and most significant digits tried; 17 tells any two float64 values apart.
MIN_DIGITS = 6
MAX_DIGITS = 17


def _text(value: float, digits: int) -> str:
    if not math.isfinite(value):
        return repr(value)                  # 'nan', 'inf', '-inf'
    text = f'{value:.{digits}g}'
    return '0' if text == '-0' else text


def _sign(a: float, b: float) -> int:
    return (a > b) - (a < b)


def num(value: float) -> str:
    """Return ``value`` with 6 significant digits (``:.6g``; ``nan``/``inf`` as such)."""
    return _text(float(value), MIN_DIGITS)


def apart(value: float, *limits: float) -> List[str]:
    """Return ``[value, *limits]`` as text, with the fewest digits that keep them apart.

    Parameters
    ----------
    value : float
        The value refused (or reported).
    *limits : float
        What it is compared with (a bound, both ends of a range).

    Returns
    -------
    list of str
        ``value`` then each limit, all with the same number of significant digits: the
        least, from 6 up to 17, at which the printed value is on the same side of each
        printed limit as the true value of the true limit (and equal only when they are
        equal). ``apart(2.0000001, -2.0, 2.0)`` is ``['2.0000001', '-2', '2']``;
        ``apart(0.10500000000000001, 0.1)`` is ``['0.105', '0.1']``.
    """
    numbers = [float(value), *(float(v) for v in limits)]
    wanted = [_sign(numbers[0], lim) for lim in numbers[1:]]
    for digits in range(MIN_DIGITS, MAX_DIGITS + 1):
        texts = [_text(v, digits) for v in numbers]
        shown = [float(t) for t in texts]
        overflow = any(math.isinf(s) != math.isinf(v) for s, v in zip(shown, numbers))
        if not overflow and all(_sign(shown[0], lim) == want
                                for lim, want in zip(shown[1:], wanted)):
            return texts
    return [repr(v) for v in numbers]
