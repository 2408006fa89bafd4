"""ODrive CANSimple, firmware 0.6 (ODrive Pro, S1, Micro): pure encode and decode.

Frames use 11-bit ids ``node_id << 5 | cmd_id`` and little-endian payloads. The API is in SI
units (rad, rad/s, Nm, A); turns exist only inside this module. Every frame of the table in
``can-protocols.md`` is a small dataclass; :func:`encode` and :func:`decode` convert between
them and ``can.Message``. Decoding never raises anything but :class:`ProtocolError`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
import enum
import math
import struct
from typing import Any, Callable, Dict, List, NamedTuple, Optional, Sequence, Tuple, TypeVar, \
    Union

import can
from can.typechecking import CanFilter

from cdsm_ros.actuation.errors import ProtocolError
from cdsm_ros.actuation.protocols import CanFrame, Feedback

TWO_PI = 2.0 * math.pi
MAX_NODE_ID = 0x3F
_FF_SCALE = 1000.0          # vel_ff and torque_ff of Set_Input_Pos: units of 0.001
_FF_MAX = 32767


class Cmd(enum.IntEnum):
    """Command ids (low 5 bits of the arbitration id)."""

    HEARTBEAT = 0x01
    ESTOP = 0x02
    GET_ERROR = 0x03
    SET_AXIS_STATE = 0x07
    GET_ENCODER_ESTIMATES = 0x09
    SET_CONTROLLER_MODE = 0x0B
    SET_INPUT_POS = 0x0C
    SET_INPUT_VEL = 0x0D
    SET_LIMITS = 0x0F
    CLEAR_ERRORS = 0x18


class AxisState(enum.IntEnum):
    """``AxisState`` of firmware 0.6."""

    UNDEFINED = 0
    IDLE = 1
    STARTUP_SEQUENCE = 2
    FULL_CALIBRATION_SEQUENCE = 3
    MOTOR_CALIBRATION = 4
    ENCODER_INDEX_SEARCH = 6
    ENCODER_OFFSET_CALIBRATION = 7
    CLOSED_LOOP_CONTROL = 8
    LOCKIN_SPIN = 9
    ENCODER_DIR_FIND = 10
    HOMING = 11
    ENCODER_HALL_POLARITY_CALIBRATION = 12
    ENCODER_HALL_PHASE_CALIBRATION = 13


class ControlMode(enum.IntEnum):
    """``ControlMode`` of firmware 0.6."""

    VOLTAGE_CONTROL = 0
    TORQUE_CONTROL = 1
    VELOCITY_CONTROL = 2
    POSITION_CONTROL = 3


class InputMode(enum.IntEnum):
    """``InputMode`` of firmware 0.6."""

    INACTIVE = 0
    PASSTHROUGH = 1
    VEL_RAMP = 2
    POS_FILTER = 3
    MIX_CHANNELS = 4
    TRAP_TRAJ = 5
    TORQUE_RAMP = 6
    MIRROR = 7
    TUNING = 8


class ODriveError(enum.IntFlag):
    """``ODriveError`` bits of firmware 0.6 (axis_error / active_errors / disarm_reason)."""

    NONE = 0
    INITIALIZING = 0x1
    SYSTEM_LEVEL = 0x2
    TIMING_ERROR = 0x4
    MISSING_ESTIMATE = 0x8
    BAD_CONFIG = 0x10
    DRV_FAULT = 0x20
    MISSING_INPUT = 0x40
    DC_BUS_OVER_VOLTAGE = 0x100
    DC_BUS_UNDER_VOLTAGE = 0x200
    DC_BUS_OVER_CURRENT = 0x400
    DC_BUS_OVER_REGEN_CURRENT = 0x800
    CURRENT_LIMIT_VIOLATION = 0x1000
    MOTOR_OVER_TEMP = 0x2000
    INVERTER_OVER_TEMP = 0x4000
    VELOCITY_LIMIT_VIOLATION = 0x8000
    POSITION_LIMIT_VIOLATION = 0x10000
    WATCHDOG_TIMER_EXPIRED = 0x1000000
    ESTOP_REQUESTED = 0x2000000
    SPINOUT_DETECTED = 0x4000000
    BRAKE_RESISTOR_DISARMED = 0x8000000
    THERMISTOR_DISCONNECTED = 0x10000000
    CALIBRATION_ERROR = 0x40000000


# --- frames ------------------------------------------------------------------------------
# Each frame is declared once: its dataclass fields in payload order, each field with the wire
# format it travels in (`_on_wire`), and `_frame` with its command id and DLC. The struct
# layout, encode and decode are derived from that declaration.


def _turns(rad: float) -> float:
    return rad / TWO_PI


def _rad(turns: float) -> float:
    return turns * TWO_PI


def _ff(value: float, what: str) -> int:
    if not math.isfinite(value):
        raise ProtocolError(f'{what} must be finite, got {value!r}')
    return max(-_FF_MAX, min(_FF_MAX, round(value * _FF_SCALE)))


def _f32(value: float, what: str) -> float:
    # struct packs out-of-range doubles as OverflowError; NaN/inf pass through. A drive would
    # act on an inf setpoint, so refuse non-finite values here.
    if not math.isfinite(value) or abs(value) > 3.4028234e38:
        raise ProtocolError(f'{what} must be a finite float32, got {value!r}')
    return float(value)


def _u32(value: int, what: str) -> int:
    if not 0 <= int(value) <= 0xFFFFFFFF:
        raise ProtocolError(f'{what} must be a u32, got {value!r}')
    return int(value)


def _u8(value: int, what: str) -> int:
    if not 0 <= int(value) <= 0xFF:
        raise ProtocolError(f'{what} must be a u8, got {value!r}')
    return int(value)


@dataclass(frozen=True)
class _Wire:
    """How one field travels: struct code, SI value -> checked wire value, wire value -> SI.

    ``pack(value, what)`` raises :class:`ProtocolError` naming ``what`` for a value the field
    cannot carry.
    """

    code: str
    pack: Callable[[Any, str], Union[int, float]]
    unpack: Callable[[Any], Any]


U32 = _Wire('I', _u32, int)
U8 = _Wire('B', _u8, int)
FLAG = _Wire('B', lambda value, what: int(bool(value)), lambda raw: bool(raw & 1))  # bit 0
F32 = _Wire('f', _f32, float)
F32_TURNS = _Wire('f', lambda rad, what: _f32(_turns(rad), what), _rad)  # rad <-> turns
I16_MILLI = _Wire('h', _ff, lambda raw: raw / _FF_SCALE)  # units of 0.001, saturating
I16_MILLI_TURNS = _Wire('h', lambda rad, what: _ff(_turns(rad), what),
                        lambda raw: _rad(raw / _FF_SCALE))


def _on_wire(wire: _Wire, default: Any) -> Any:
    """Declare a frame field: its default, and its wire format (payload order = field order)."""
    return field(default=default, metadata={'wire': wire})


class _Layout(NamedTuple):
    """A frame's payload, derived from its dataclass by :func:`_frame`."""

    cls: type
    packer: struct.Struct                   # the payload's struct, little-endian
    dlc: int                                # what we send and the minimum accepted
    name: str                               # CANSimple name, for error messages
    fields: Tuple[Tuple[str, _Wire], ...]   # (field name, wire format) in payload order
    unpackers: Tuple[Callable[[Any], Any], ...]   # the fields' wire -> SI, for decode


_LAYOUT: Dict[int, _Layout] = {}
_CMD_OF: Dict[type, int] = {}
_T = TypeVar('_T', bound=type)


def _frame(cmd: Cmd, name: str, dlc: int) -> Callable[[_T], _T]:
    """Register a frame dataclass as the payload of ``cmd``."""
    def register(cls: _T) -> _T:
        wires = tuple((f.name, f.metadata['wire']) for f in dataclasses.fields(cls))
        fmt = '<' + ''.join(wire.code for _, wire in wires)
        if struct.calcsize(fmt) > dlc or cmd in _LAYOUT:
            raise AssertionError(f'bad frame declaration {cls.__name__}')
        _LAYOUT[cmd] = _Layout(cls, struct.Struct(fmt), dlc, name, wires,
                               tuple(wire.unpack for _, wire in wires))
        _CMD_OF[cls] = cmd
        return cls
    return register


@_frame(Cmd.HEARTBEAT, 'Heartbeat', dlc=8)
@dataclass(frozen=True)
class Heartbeat:
    """0x01, drive -> host, cyclic."""

    axis_error: int = _on_wire(U32, 0)
    axis_state: int = _on_wire(U8, AxisState.IDLE)
    procedure_result: int = _on_wire(U8, 0)
    trajectory_done: bool = _on_wire(FLAG, False)


@_frame(Cmd.ESTOP, 'Estop', dlc=0)
@dataclass(frozen=True)
class Estop:
    """0x02, host -> drive, DLC 0: disarm and latch ``ESTOP_REQUESTED``."""


@_frame(Cmd.GET_ERROR, 'Get_Error', dlc=8)
@dataclass(frozen=True)
class GetError:
    """0x03, drive -> host (answer to an RTR request)."""

    active_errors: int = _on_wire(U32, 0)
    disarm_reason: int = _on_wire(U32, 0)


@_frame(Cmd.SET_AXIS_STATE, 'Set_Axis_State', dlc=4)
@dataclass(frozen=True)
class SetAxisState:
    """0x07, host -> drive."""

    state: int = _on_wire(U32, AxisState.IDLE)


@_frame(Cmd.GET_ENCODER_ESTIMATES, 'Get_Encoder_Estimates', dlc=8)
@dataclass(frozen=True)
class EncoderEstimates:
    """0x09, drive -> host, cyclic: position [rad], velocity [rad/s]."""

    position: float = _on_wire(F32_TURNS, 0.0)
    velocity: float = _on_wire(F32_TURNS, 0.0)


@_frame(Cmd.SET_CONTROLLER_MODE, 'Set_Controller_Mode', dlc=8)
@dataclass(frozen=True)
class SetControllerMode:
    """0x0B, host -> drive."""

    control_mode: int = _on_wire(U32, ControlMode.POSITION_CONTROL)
    input_mode: int = _on_wire(U32, InputMode.PASSTHROUGH)


@_frame(Cmd.SET_INPUT_POS, 'Set_Input_Pos', dlc=8)
@dataclass(frozen=True)
class SetInputPos:
    """0x0C, host -> drive: position [rad], velocity_ff [rad/s], torque_ff [Nm].

    The feed-forwards travel as int16 in units of 0.001 turns/s and 0.001 Nm and saturate at
    +-32.767 (turns/s, Nm).
    """

    position: float = _on_wire(F32_TURNS, 0.0)
    velocity_ff: float = _on_wire(I16_MILLI_TURNS, 0.0)
    torque_ff: float = _on_wire(I16_MILLI, 0.0)


@_frame(Cmd.SET_INPUT_VEL, 'Set_Input_Vel', dlc=8)
@dataclass(frozen=True)
class SetInputVel:
    """0x0D, host -> drive: velocity [rad/s], torque_ff [Nm]."""

    velocity: float = _on_wire(F32_TURNS, 0.0)
    torque_ff: float = _on_wire(F32, 0.0)


@_frame(Cmd.SET_LIMITS, 'Set_Limits', dlc=8)
@dataclass(frozen=True)
class SetLimits:
    """0x0F, host -> drive: velocity_limit [rad/s], current_limit [A]."""

    velocity_limit: float = _on_wire(F32_TURNS, 0.0)
    current_limit: float = _on_wire(F32, 0.0)


@_frame(Cmd.CLEAR_ERRORS, 'Clear_Errors', dlc=1)
@dataclass(frozen=True)
class ClearErrors:
    """0x18, host -> drive, DLC 1."""

    identify: bool = _on_wire(FLAG, False)


@dataclass(frozen=True)
class Request:
    """An RTR frame: the host asks the drive for the ``Get_*`` frame ``cmd``."""

    cmd: int


Frame = Union[Heartbeat, Estop, GetError, SetAxisState, EncoderEstimates, SetControllerMode,
              SetInputPos, SetInputVel, SetLimits, ClearErrors, Request]
# Frames a drive sends; the rest are commands from a host.
DRIVE_TO_HOST = frozenset({Cmd.HEARTBEAT, Cmd.GET_ERROR, Cmd.GET_ENCODER_ESTIMATES})


def arbitration_id(node_id: int, cmd: int) -> int:
    """11-bit id ``node_id << 5 | cmd`` (node 0..63, cmd 0..31)."""
    if not 0 <= int(node_id) <= MAX_NODE_ID:
        raise ProtocolError(f'node id must be in 0..{MAX_NODE_ID}, got {node_id}')
    if not 0 <= int(cmd) <= 0x1F:
        raise ProtocolError(f'command id must be in 0..31, got {cmd}')
    return int(node_id) << 5 | int(cmd)


def split_id(arbitration_id: int) -> Tuple[int, int]:
    """(node_id, cmd_id) of an 11-bit id."""
    return (arbitration_id >> 5) & MAX_NODE_ID, arbitration_id & 0x1F


def encode(node_id: int, frame: Frame) -> can.Message:
    """Build the ``can.Message`` of ``frame`` for ``node_id``.

    It is a :class:`~cdsm_ros.actuation.protocols.CanFrame`: a virtual bus copies it cheaply.

    Parameters
    ----------
    node_id : int
        Drive node id, 0..63.
    frame : one of the frame dataclasses, or :class:`Request`
        What to send, in SI units.

    Raises
    ------
    ProtocolError
        Bad node id, a field out of its range or a non-finite float.
    """
    if isinstance(frame, Request):
        if frame.cmd not in _LAYOUT:
            raise ProtocolError(f'unknown command id 0x{frame.cmd:02X} for an RTR request')
        return CanFrame(arbitration_id=arbitration_id(node_id, frame.cmd),
                        is_extended_id=False, is_remote_frame=True, dlc=_LAYOUT[frame.cmd].dlc)
    cmd = _CMD_OF.get(type(frame))
    if cmd is None:
        raise ProtocolError(f'not an ODrive CANSimple frame: {frame!r}')
    layout = _LAYOUT[cmd]
    values = [wire.pack(getattr(frame, name), f'{layout.name} {name}')
              for name, wire in layout.fields]
    data = layout.packer.pack(*values).ljust(layout.dlc, b'\x00')
    return CanFrame(arbitration_id=arbitration_id(node_id, cmd), is_extended_id=False,
                    data=data, dlc=layout.dlc)


def decode(msg: can.Message) -> Tuple[int, Frame]:
    """Decode a frame into ``(node_id, frame)``.

    Positions and velocities come out in rad and rad/s; float fields can be NaN or inf if the
    sender put them there (the caller decides what to do with them).

    Raises
    ------
    ProtocolError
        Extended id, error frame, unknown command id, or a DLC shorter than the layout,
        with the frame named in the message.
    """
    if msg.is_extended_id:
        raise ProtocolError(f'extended id 0x{msg.arbitration_id:08X} is not ODrive CANSimple')
    if msg.is_error_frame:
        raise ProtocolError('error frame')
    node_id, cmd = split_id(msg.arbitration_id)
    layout = _LAYOUT.get(cmd)
    if layout is None:
        raise ProtocolError(
            f'unknown command id 0x{cmd:02X} (id 0x{msg.arbitration_id:03X}, node {node_id})')
    if msg.is_remote_frame:
        return node_id, Request(cmd=Cmd(cmd))
    data = msg.data
    if len(data) < layout.packer.size:  # longer is accepted: some tools pad to 8
        raise ProtocolError(
            f'{layout.cls.__name__} (id 0x{msg.arbitration_id:03X}, node {node_id}) needs DLC '
            f'{layout.dlc}, got {len(data)}')
    values = layout.packer.unpack_from(data)
    frame: Frame = layout.cls(*[unpack(raw) for unpack, raw in zip(layout.unpackers, values)])
    return node_id, frame


def describe_error(code: int) -> str:
    """``'ESTOP_REQUESTED|DRV_FAULT'``-style names of the set bits (``'NONE'`` for 0)."""
    if not code:
        return 'NONE'
    names = [name for name, flag in ODriveError.__members__.items() if flag and code & flag]
    unknown = code & ~sum(int(f) for f in ODriveError)
    if unknown:
        names.append(f'0x{unknown:X}')
    return '|'.join(names)


def describe_state(code: int) -> str:
    """Name of an axis state code (``'CLOSED_LOOP_CONTROL'``), or the number."""
    try:
        return AxisState(code).name
    except ValueError:
        return str(code)


class OdriveCanSimple:
    """:class:`~cdsm_ros.actuation.protocols.MotorProtocol` for ODrive CANSimple 0.6.

    Parameters
    ----------
    input_mode : int
        Input mode set on enable (default passthrough: the host streams setpoints at its
        control rate, the ros2_control forward-command convention).
    """

    name = 'odrive_cansimple'

    def __init__(self, input_mode: int = InputMode.PASSTHROUGH):
        self.input_mode = InputMode(input_mode)

    def can_filters(self, node_ids: Sequence[int]) -> List[CanFilter]:
        return [{'can_id': arbitration_id(n, 0), 'can_mask': MAX_NODE_ID << 5,
                 'extended': False} for n in node_ids]

    def node_of(self, msg: can.Message) -> Optional[int]:
        if msg.is_extended_id or msg.is_error_frame:
            return None
        return split_id(msg.arbitration_id)[0]

    def position_command(self, node_id: int, position: float,
                         velocity_ff: float = 0.0) -> can.Message:
        return encode(node_id, SetInputPos(position, velocity_ff, 0.0))

    def enable(self, node_id: int) -> List[can.Message]:
        return [encode(node_id, SetControllerMode(ControlMode.POSITION_CONTROL, self.input_mode)),
                encode(node_id, SetAxisState(AxisState.CLOSED_LOOP_CONTROL))]

    def disable(self, node_id: int) -> List[can.Message]:
        return [encode(node_id, SetAxisState(AxisState.IDLE))]

    def estop(self, node_id: int) -> List[can.Message]:
        return [encode(node_id, Estop())]

    def clear_errors(self, node_id: int) -> List[can.Message]:
        return [encode(node_id, ClearErrors(False))]

    def set_limits(self, node_id: int, velocity_limit: float,
                   current_limit: float) -> List[can.Message]:
        return [encode(node_id, SetLimits(velocity_limit, current_limit))]

    def request_state(self, node_id: int) -> List[can.Message]:
        # An RTR heartbeat: the drive answers with its state at once instead of at the next
        # cyclic heartbeat (up to 100 ms later at the default rate).
        return [encode(node_id, Request(Cmd.HEARTBEAT))]

    def decode_feedback(self, msg: can.Message) -> Optional[Feedback]:
        node_id, frame = decode(msg)
        if isinstance(frame, Heartbeat):
            return Feedback(node_id, axis_state=frame.axis_state,
                            enabled=frame.axis_state == AxisState.CLOSED_LOOP_CONTROL,
                            axis_error=frame.axis_error, trajectory_done=frame.trajectory_done)
        if isinstance(frame, EncoderEstimates):
            return Feedback(node_id, position=frame.position, velocity=frame.velocity)
        if isinstance(frame, GetError):
            return Feedback(node_id, axis_error=frame.active_errors,
                            disarm_reason=frame.disarm_reason)
        return None

    describe_error = staticmethod(describe_error)
    describe_state = staticmethod(describe_state)
