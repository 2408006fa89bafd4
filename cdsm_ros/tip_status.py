"""The tip controller's ``/diagnostics`` status as a typed dataclass (writer and readers).

``tip_controller`` publishes one status named ``'<its fully qualified name>: tip control'``
(:class:`TipControlStatus`), every ``diagnostics_period`` and at once on a change of its
state; ``cdsm move --tip`` reads it back with :func:`parse_tip_status`. The keys are the
dataclass's fields (the codecs of :mod:`cdsm_ros.actuator_status`). No rclpy here.

States (``state``):

=============  ==================================================================================
``idle``       no target yet (or released: another node commanded the cables since)
``moving``     publishing the path's commands
``settling``   the path is done; the tip is not within ``tolerance`` yet
``reached``    the tip is within ``tolerance`` of the target
``refused``    the latest target was refused (``reason``): unreachable, wrong frame, the
               actuator not active or no measured cable lengths; the robot was held
``aborted``    the motion stopped on the way (``reason``: the actuator left the active state,
               disabled its drives, or the cable lengths stopped)
=============  ==================================================================================
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
from typing import Any, ClassVar, Iterable, Optional, Tuple

from cdsm_ros.actuator_status import _age, _fixed, _INT, _key, _TEXT, Level, Status
from cdsm_ros.actuator_status import status_name

__all__ = ['Level', 'TipControlState', 'TipControlStatus', 'parse_tip_status', 'point_text']


class TipControlState(str, enum.Enum):
    """What the tip controller is doing (a str: ``TipControlState.REACHED == 'reached'``)."""

    IDLE = 'idle'
    MOVING = 'moving'
    SETTLING = 'settling'
    REACHED = 'reached'
    REFUSED = 'refused'
    ABORTED = 'aborted'

    def __str__(self) -> str:
        return self.value


def point_text(point: Iterable[float]) -> str:
    """Write a point [m] as the status does: three numbers, 9 decimals, space-separated."""
    return ' '.join(f'{float(v):.9f}' for v in point)


def _point(text: str) -> Tuple[float, ...]:
    values = tuple(float(v) for v in text.split())
    if len(values) != 3:
        raise ValueError(text)
    return values


@dataclass(frozen=True)
class TipControlStatus(Status):
    """The tip controller: state, target, error, mode (model or closed loop), counters.

    ``target`` [m] (base frame), ``tip`` the tip [m] (the measured one in closed loop, else
    the model's of the measured cable lengths), ``error_m`` its distance to the target [m],
    ``mode`` ``'model'`` or ``'closed loop'``, ``path`` ``'straight'`` or ``'cable
    space'``, ``targets`` the targets received, ``refused`` the refused ones,
    ``measurement_age_s`` the age of the latest ``tip_measured`` (inf: none).
    """

    SHORT: ClassVar[str] = 'tip control'

    state: Optional[TipControlState] = _key(str, TipControlState)
    reason: Optional[str] = _key(*_TEXT)
    target: Optional[Tuple[float, ...]] = _key(point_text, _point)
    tip: Optional[Tuple[float, ...]] = _key(point_text, _point)
    error_m: Optional[float] = _key(_fixed(9), float)
    mode: Optional[str] = _key(*_TEXT)
    path: Optional[str] = _key(*_TEXT)
    targets: Optional[int] = _key(*_INT)
    refused: Optional[int] = _key(*_INT)
    measurement_age_s: Optional[float] = _key(_age, float)


def parse_tip_status(statuses: Iterable[Any], controller: str) -> Optional[TipControlStatus]:
    """Return the status of ``controller`` (fully qualified name) in a message's ``status``."""
    name = status_name(controller, TipControlStatus.SHORT)
    for status in statuses:
        if status.name == name:
            return TipControlStatus.from_status(status)
    return None
