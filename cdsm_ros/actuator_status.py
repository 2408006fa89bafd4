"""The actuator's ``/diagnostics`` as typed statuses: one definition for the writer and readers.

The actuator node writes its statuses from these dataclasses (:meth:`Status.to_values`); the
trial runner, the suite client (``cdsm status``, ``cdsm move``) and the tests read them back
with :func:`parse_statuses`. A key is a dataclass field: renaming one renames it on both
sides, and a test writes from a real actuator node and reads with these parsers
(``test/test_contracts.py``). No rclpy and no message types here (the messages are read by
their attributes), so the command line can use the types too.

Statuses of one actuator, in the order published, each named
``'<actuator's fully qualified node name>: <short name>'``:

=================  ==========================================================================
short name         what
=================  ==========================================================================
``<motor name>``   :class:`MotorStatus` per motor, while configured (the bus is open)
``safety``         :class:`SafetyStatus`: the robot state and its reason, while configured
``can bus``        :class:`BusStatus`: load, counters, ``enabled``, while configured
``lifecycle``      :class:`LifecycleStatus`, in every lifecycle state: why it is not active
=================  ==========================================================================

The lifecycle state itself is the node's: ask its ``~/get_state`` service
(``lifecycle_msgs/srv/GetState``) or listen to ``~/transition_event``; the ``lifecycle``
status says the same on ``/diagnostics`` for a reader that has only that topic.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
import enum
import math
from typing import Any, Callable, ClassVar, Dict, Iterable, List, Mapping, Optional, Tuple
from typing import Type, TypeVar

from cdsm_ros.actuation.controller import RobotState


class Level(str, enum.Enum):
    """``diagnostic_msgs/DiagnosticStatus`` levels by name (the message carries a byte)."""

    OK = 'OK'
    WARN = 'WARN'
    ERROR = 'ERROR'
    STALE = 'STALE'

    def __str__(self) -> str:
        return self.value

    @property
    def code(self) -> int:
        """The byte value of the message (``DiagnosticStatus.OK`` = 0, ... ``STALE`` = 3)."""
        return _LEVEL_CODES.index(self)

    @classmethod
    def of(cls, raw: Any) -> Optional['Level']:
        """Return the level of a message's ``level`` (bytes or int); None if unknown."""
        code = raw[0] if isinstance(raw, (bytes, bytearray)) and raw else raw
        try:
            return _LEVEL_CODES[int(code)]
        except (IndexError, TypeError, ValueError):
            return None


_LEVEL_CODES = (Level.OK, Level.WARN, Level.ERROR, Level.STALE)


class LifecycleState(str, enum.Enum):
    """Labels of the ROS 2 managed-node states (``lifecycle_msgs/msg/State``)."""

    UNKNOWN = 'unknown'
    UNCONFIGURED = 'unconfigured'
    INACTIVE = 'inactive'
    ACTIVE = 'active'
    FINALIZED = 'finalized'
    CONFIGURING = 'configuring'
    CLEANING_UP = 'cleaningup'
    SHUTTING_DOWN = 'shuttingdown'
    ACTIVATING = 'activating'
    DEACTIVATING = 'deactivating'
    ERROR_PROCESSING = 'errorprocessing'

    def __str__(self) -> str:
        return self.value

    @classmethod
    def parse(cls, label: str) -> 'LifecycleState':
        """Return the state of a label (``UNKNOWN`` for a label not listed)."""
        try:
            return cls(str(label).lower())
        except ValueError:
            return cls.UNKNOWN


# --- value codecs: (to text, from text) ------------------------------------------------------


def _fixed(digits: int) -> Callable[[float], str]:
    return lambda value: f'{float(value):.{digits}f}'


def _age(value: float) -> str:
    return 'inf' if math.isinf(value) else f'{value:.4f}'


def _hex32(value: int) -> str:
    return f'0x{int(value):08X}'


def _bool(value: bool) -> str:
    return 'true' if value else 'false'


def _parse_bool(text: str) -> bool:
    return {'true': True, 'false': False}[text.strip().lower()]


def _key(to_text: Callable[[Any], str], from_text: Callable[[str], Any], default=None):
    """Make a status key: a field with the codec of its value."""
    return field(default=default, metadata={'to_text': to_text, 'from_text': from_text})


_INT = (str, int)
_TEXT = (str, str)


_S = TypeVar('_S', bound='Status')


@dataclass(frozen=True)
class Status:
    """Common part of the statuses: level, message, hardware id; the keys are the subclass's.

    Every field made with :func:`_key` is a key of the status's ``values``, in field order,
    named as the field. A key that is missing or does not parse reads as None, and so does
    a level that is none of the four.
    """

    #: Short name of the status (after ``'<actuator>: '``); motors use their own names.
    SHORT: ClassVar[str] = ''

    level: Optional[Level] = Level.OK
    message: str = ''
    hardware_id: str = ''

    @classmethod
    def keys(cls) -> Tuple[str, ...]:
        """Names of the keys, in published order."""
        return tuple(f.name for f in fields(cls) if 'to_text' in f.metadata)

    def to_values(self) -> List[Tuple[str, str]]:
        """Return ``(key, text)`` for every key that has a value, in published order."""
        out = []
        for f in fields(self):
            value = getattr(self, f.name)
            if 'to_text' in f.metadata and value is not None:
                out.append((f.name, f.metadata['to_text'](value)))
        return out

    @classmethod
    def from_status(cls: Type[_S], status: Any, **extra: Any) -> _S:
        """Read a ``diagnostic_msgs/DiagnosticStatus`` (by its attributes)."""
        values = {kv.key: kv.value for kv in status.values}
        parsed: Dict[str, Any] = {}
        for f in fields(cls):
            if 'from_text' in f.metadata and f.name in values:
                try:
                    parsed[f.name] = f.metadata['from_text'](values[f.name])
                except (KeyError, TypeError, ValueError):
                    parsed[f.name] = None
        return cls(level=Level.of(status.level), message=status.message,
                   hardware_id=status.hardware_id, **extra, **parsed)


@dataclass(frozen=True)
class LifecycleStatus(Status):
    """The actuator's lifecycle state (``state``), published in every state."""

    SHORT: ClassVar[str] = 'lifecycle'

    state: Optional[LifecycleState] = _key(str, LifecycleState.parse)


@dataclass(frozen=True)
class MotorStatus(Status):
    """One motor: drive state and error, feedback ages [s], position [rad]."""

    name: str = ''
    node_id: Optional[int] = _key(*_INT)
    axis_state: Optional[str] = _key(*_TEXT)
    axis_error: Optional[int] = _key(_hex32, lambda text: int(text, 16))
    feedback_age_s: Optional[float] = _key(_age, float)
    heartbeat_age_s: Optional[float] = _key(_age, float)
    encoder_age_s: Optional[float] = _key(_age, float)
    position_rad: Optional[float] = _key(_fixed(6), float)


@dataclass(frozen=True)
class SafetyStatus(Status):
    """The robot's safety state (:class:`RobotState`), its reason and the control periods."""

    SHORT: ClassVar[str] = 'safety'

    state: Optional[RobotState] = _key(lambda s: RobotState(s).value, RobotState)
    reason: Optional[str] = _key(*_TEXT)
    on_fault: Optional[str] = _key(*_TEXT)
    policy: Optional[str] = _key(*_TEXT)
    control_period_p50_s: Optional[float] = _key(_fixed(6), float)
    control_period_p99_s: Optional[float] = _key(_fixed(6), float)
    control_period_max_s: Optional[float] = _key(_fixed(6), float)


@dataclass(frozen=True)
class BusStatus(Status):
    """The CAN bus: budgeted load [0..1], bitrate [bit/s], counters, whether commands go."""

    SHORT: ClassVar[str] = 'can bus'

    load_fraction: Optional[float] = _key(_fixed(4), float)
    bitrate: Optional[int] = _key(*_INT)
    send_failures: Optional[int] = _key(*_INT)
    unknown_frames: Optional[int] = _key(*_INT)
    bad_frames: Optional[int] = _key(*_INT)
    receive_errors: Optional[int] = _key(*_INT)
    rx_frames: Optional[int] = _key(*_INT)
    tx_frames: Optional[int] = _key(*_INT)
    refused_commands: Optional[int] = _key(*_INT)
    enabled: Optional[bool] = _key(_bool, _parse_bool)


@dataclass(frozen=True)
class ActuatorStatus:
    """One ``/diagnostics`` message of one actuator, parsed (None: that status was absent)."""

    actuator: str
    motors: Tuple[MotorStatus, ...]
    bus: Optional[BusStatus]
    safety: Optional[SafetyStatus]
    received: float
    lifecycle: Optional[LifecycleStatus] = None


#: The named (non-motor) statuses by short name.
NAMED: Mapping[str, Type[Status]] = {
    c.SHORT: c for c in (LifecycleStatus, SafetyStatus, BusStatus)}


def status_name(actuator: str, short: str) -> str:
    """Return the full status name: ``'<actuator fully qualified name>: <short>'``."""
    return f'{actuator}: {short}'


def parse_statuses(statuses: Iterable[Any], actuator: str,
                   received: float = 0.0) -> Optional[ActuatorStatus]:
    """Pick the statuses of ``actuator`` (fully qualified name) out of a message's ``status``.

    Returns None when there is none of them.
    """
    prefix = status_name(actuator, '')
    motors: List[MotorStatus] = []
    named: Dict[str, Status] = {}
    for status in statuses:
        if not status.name.startswith(prefix):
            continue
        short = status.name[len(prefix):]
        if short in NAMED:
            named[short] = NAMED[short].from_status(status)
        else:
            motors.append(MotorStatus.from_status(status, name=short))
    if not motors and not named:
        return None

    def named_as(cls: Type[_S]) -> Optional[_S]:
        status = named.get(cls.SHORT)
        return status if isinstance(status, cls) else None
    return ActuatorStatus(actuator, tuple(motors), named_as(BusStatus), named_as(SafetyStatus),
                          received, named_as(LifecycleStatus))


def actuators_in(statuses: Iterable[Any]) -> List[str]:
    """Fully qualified names of the actuators with a lifecycle or bus status, in order."""
    names: List[str] = []
    for status in statuses:
        for short in (LifecycleStatus.SHORT, BusStatus.SHORT):
            suffix = f': {short}'
            if status.name.endswith(suffix) and status.name[:-len(suffix)] not in names:
                names.append(status.name[:-len(suffix)])
    return names
