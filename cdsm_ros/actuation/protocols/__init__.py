"""Motor protocols: a small interface and a registry.

A protocol turns motor-level intentions (position setpoint, enable, Estop, ...) into
``can.Message`` objects (:class:`CanFrame`) and frames coming back into :class:`Feedback`.
It does no I/O, so a second protocol (MIT mini-cheetah for CubeMars AK and Damiao) is one
more module here that implements :class:`MotorProtocol` and one more line in
:data:`_REGISTRY`.
"""

from __future__ import annotations

from dataclasses import dataclass
import importlib
from typing import Any, Callable, Dict, List, Optional, Protocol, runtime_checkable, Sequence

import can
from can.typechecking import CanFilter

from cdsm_ros.actuation.errors import ConfigError


class CanFrame(can.Message):
    """A ``can.Message`` built by a protocol: the same frame, copied cheaply.

    python-can's ``virtual`` bus sends every other bus on its channel a deep copy of each
    frame, and ``can.Message.__deepcopy__`` copies the payload through :mod:`copy`'s generic
    reduce path: 30 us a copy here, in the sending thread (a 3-motor suite at rest sends 330
    frames a second, the simulator most of them; 9 motors at 200 Hz 3700). This copy is the
    plain ``can.Message`` that python-can's shallow copy makes, given a payload of its own
    (7 us). Other interfaces do not copy; the frame on the wire is the same.
    """

    __slots__ = ()

    def __deepcopy__(self, memo: Optional[Dict[int, Any]]) -> can.Message:
        new = self.__copy__()               # python-can's own field list; shares the payload
        new.data = bytearray(self.data)
        return new


@dataclass(frozen=True)
class Feedback:
    """What one received frame says about one motor; ``None`` fields are not in the frame.

    Attributes
    ----------
    node_id : int
        Motor node id.
    position : float, optional
        Measured position [rad].
    velocity : float, optional
        Measured velocity [rad/s].
    axis_state : int, optional
        Protocol-specific axis state code.
    enabled : bool, optional
        True when the axis is in closed-loop control.
    axis_error : int, optional
        Protocol-specific error bit field (0: no error).
    disarm_reason : int, optional
        Protocol-specific reason for the last disarm.
    trajectory_done : bool, optional
        The drive reports its setpoint reached.
    """

    node_id: int
    position: Optional[float] = None
    velocity: Optional[float] = None
    axis_state: Optional[int] = None
    enabled: Optional[bool] = None
    axis_error: Optional[int] = None
    disarm_reason: Optional[int] = None
    trajectory_done: Optional[bool] = None


@runtime_checkable
class MotorProtocol(Protocol):
    """What :class:`~cdsm_ros.actuation.motor_bus.MotorBus` needs from a protocol."""

    name: str

    def can_filters(self, node_ids: Sequence[int]) -> List[CanFilter]:
        """python-can filters that pass the frames of ``node_ids`` only."""

    def node_of(self, msg: can.Message) -> Optional[int]:
        """Node id a frame belongs to, or None if it is not this protocol's."""

    def position_command(self, node_id: int, position: float,
                         velocity_ff: float = 0.0) -> can.Message:
        """Position setpoint [rad] with a velocity feed-forward [rad/s]."""

    def enable(self, node_id: int) -> List[can.Message]:
        """Frames that put the motor in closed-loop position control."""

    def disable(self, node_id: int) -> List[can.Message]:
        """Frames that make the motor idle (no torque)."""

    def estop(self, node_id: int) -> List[can.Message]:
        """Frames of an emergency stop (the drive latches an error)."""

    def clear_errors(self, node_id: int) -> List[can.Message]:
        """Frames that clear the latched errors."""

    def set_limits(self, node_id: int, velocity_limit: float,
                   current_limit: float) -> List[can.Message]:
        """Frames that set the velocity [rad/s] and current [A] limits."""

    def request_state(self, node_id: int) -> List[can.Message]:
        """Frames that ask the drive to report its axis state now (e.g. an RTR heartbeat)."""

    def decode_feedback(self, msg: can.Message) -> Optional[Feedback]:
        """Feedback in a drive -> host frame; None for host -> drive frames.

        Raises ProtocolError for malformed frames.
        """

    def describe_error(self, code: int) -> str:
        """Human-readable names of the bits of an error code."""

    def describe_state(self, code: int) -> str:
        """Human-readable name of an axis state code."""


_REGISTRY: Dict[str, str] = {
    'odrive_cansimple': 'cdsm_ros.actuation.protocols.odrive:OdriveCanSimple',
}


def available_protocols() -> List[str]:
    """Names accepted by :func:`get_protocol`."""
    return sorted(_REGISTRY)


def get_protocol(name: str, **options) -> MotorProtocol:
    """Build a protocol by name.

    Parameters
    ----------
    name : str
        One of :func:`available_protocols`, e.g. ``'odrive_cansimple'``.
    **options
        Passed to the protocol's constructor.

    Raises
    ------
    ConfigError
        Unknown name.
    """
    try:
        target = _REGISTRY[name]
    except KeyError:
        raise ConfigError(
            f'unknown motor protocol {name!r}; available: {available_protocols()}') from None
    module, _, attr = target.partition(':')
    factory: Callable[..., MotorProtocol] = getattr(importlib.import_module(module), attr)
    return factory(**options)


__all__ = ['CanFrame', 'Feedback', 'MotorProtocol', 'available_protocols', 'get_protocol']
