"""ODrive CANSimple 0.6: golden bytes for every frame, round trips, robust decoding.

Random frames never crash the decoder: it returns a frame or raises ProtocolError.
"""

import copy
import math

import can
from hypothesis import given, settings
from hypothesis import strategies as st
import pytest

from cdsm_ros.actuation.errors import ConfigError, ProtocolError
from cdsm_ros.actuation.protocols import Feedback, get_protocol, MotorProtocol
from cdsm_ros.actuation.protocols import odrive
from cdsm_ros.actuation.protocols.odrive import (AxisState, ClearErrors, Cmd, ControlMode,
                                                 decode, encode, EncoderEstimates, Estop,
                                                 GetError, Heartbeat, InputMode, ODriveError,
                                                 Request, SetAxisState, SetControllerMode,
                                                 SetInputPos, SetInputVel, SetLimits)

TURN = 2.0 * math.pi

# (node, frame, arbitration id, data): one row per frame of the table in can-protocols.md.
GOLDEN = [
    (1, Heartbeat(ODriveError.ESTOP_REQUESTED, AxisState.CLOSED_LOOP_CONTROL, 0, True),
     0x021, '00 00 00 02 08 00 01 00'),
    (1, Estop(), 0x022, ''),
    (2, GetError(ODriveError.CURRENT_LIMIT_VIOLATION, ODriveError.ESTOP_REQUESTED),
     0x043, '00 10 00 00 00 00 00 02'),
    (1, SetAxisState(AxisState.CLOSED_LOOP_CONTROL), 0x027, '08 00 00 00'),
    (3, EncoderEstimates(1.0 * TURN, -0.5 * TURN), 0x069, '00 00 80 3f 00 00 00 bf'),
    (1, SetControllerMode(ControlMode.POSITION_CONTROL, InputMode.TRAP_TRAJ), 0x02B,
     '03 00 00 00 05 00 00 00'),
    (1, SetInputPos(2.5 * TURN), 0x02C, '00 00 20 40 00 00 00 00'),  # the documented example
    (1, SetInputPos(2.5 * TURN, 1.0 * TURN, -0.5), 0x02C, '00 00 20 40 e8 03 0c fe'),
    (1, SetInputVel(2.0 * TURN, 0.25), 0x02D, '00 00 00 40 00 00 80 3e'),
    (1, SetLimits(10.0 * TURN, 20.0), 0x02F, '00 00 20 41 00 00 a0 41'),
    (1, ClearErrors(False), 0x038, '00'),
    (63, ClearErrors(True), 0x7F8, '01'),
]


def close(a, b):
    """Frames equal up to float32 rounding of their float fields."""
    if type(a) is not type(b):
        return False
    for key, va in vars(a).items():
        vb = getattr(b, key)
        if isinstance(va, float) or isinstance(vb, float):
            if not math.isclose(va, vb, rel_tol=1e-6, abs_tol=1e-6):
                return False
        elif va != vb:
            return False
    return True


@pytest.mark.parametrize('node, frame, arb_id, data', GOLDEN,
                         ids=[f'{type(g[1]).__name__}-{g[2]:03X}-{g[3]}' for g in GOLDEN])
def test_golden_encode(node, frame, arb_id, data):
    msg = encode(node, frame)
    assert msg.arbitration_id == arb_id
    assert msg.is_extended_id is False
    assert msg.is_remote_frame is False
    assert bytes(msg.data) == bytes.fromhex(data)
    assert msg.dlc == len(bytes.fromhex(data))


@pytest.mark.parametrize('node, frame, arb_id, data', GOLDEN,
                         ids=[f'{type(g[1]).__name__}-{g[2]:03X}' for g in GOLDEN])
def test_golden_decode(node, frame, arb_id, data):
    msg = can.Message(arbitration_id=arb_id, data=bytes.fromhex(data), is_extended_id=False)
    got_node, got = decode(msg)
    assert got_node == node
    assert close(got, frame), (got, frame)


def test_every_command_of_the_table_has_a_golden_row():
    assert {odrive._CMD_OF[type(f)] for _, f, _, _ in GOLDEN} == set(Cmd)


def test_rtr_request():
    msg = encode(1, Request(Cmd.GET_ENCODER_ESTIMATES))
    assert (msg.arbitration_id, msg.is_remote_frame, msg.is_extended_id) == (0x029, True, False)
    assert decode(msg) == (1, Request(Cmd.GET_ENCODER_ESTIMATES))


def test_feed_forwards_saturate_at_int16():
    msg = encode(1, SetInputPos(0.0, 100.0 * TURN, -100.0))
    assert bytes(msg.data)[4:] == bytes.fromhex('ff 7f 01 80')
    _, frame = decode(msg)
    assert frame.velocity_ff == pytest.approx(32.767 * TURN)
    assert frame.torque_ff == pytest.approx(-32.767)


@pytest.mark.parametrize('frame', [SetInputPos(float('nan')), SetInputPos(0.0, float('inf')),
                                   SetInputVel(float('inf')), SetLimits(1e40, 1.0),
                                   EncoderEstimates(float('nan'), 0.0)])
def test_non_finite_values_are_refused(frame):
    with pytest.raises(ProtocolError, match='finite'):
        encode(1, frame)


@pytest.mark.parametrize('node', [-1, 64])
def test_node_id_range(node):
    with pytest.raises(ProtocolError, match='node id'):
        encode(node, Estop())


@pytest.mark.parametrize('frame', [SetAxisState(-1), Heartbeat(axis_state=256),
                                   GetError(2 ** 32, 0)])
def test_integer_fields_out_of_range(frame):
    with pytest.raises(ProtocolError):
        encode(1, frame)


def test_short_dlc_names_the_frame():
    with pytest.raises(ProtocolError, match=r'EncoderEstimates \(id 0x029, node 1\) needs DLC 8'):
        decode(can.Message(arbitration_id=0x029, data=b'\x00' * 4, is_extended_id=False))


def test_unknown_command_and_extended_ids():
    with pytest.raises(ProtocolError, match='unknown command id 0x1E'):
        decode(can.Message(arbitration_id=0x03E, data=b'', is_extended_id=False))
    with pytest.raises(ProtocolError, match='extended id'):
        decode(can.Message(arbitration_id=0x02C, data=bytes(8), is_extended_id=True))


def test_describe():
    assert odrive.describe_error(0) == 'NONE'
    assert odrive.describe_error(0x02000020) == 'DRV_FAULT|ESTOP_REQUESTED'
    assert odrive.describe_error(0x80) == '0x80'
    assert odrive.describe_state(8) == 'CLOSED_LOOP_CONTROL'
    assert odrive.describe_state(99) == '99'


def test_registry():
    proto = get_protocol('odrive_cansimple')
    assert isinstance(proto, MotorProtocol)
    with pytest.raises(ConfigError, match='unknown motor protocol'):
        get_protocol('canopen')


def test_protocol_object_messages():
    proto = get_protocol('odrive_cansimple')
    assert [m.arbitration_id for m in proto.enable(2)] == [0x04B, 0x047]
    assert bytes(proto.enable(2)[1].data) == bytes.fromhex('08000000')
    assert bytes(proto.disable(2)[0].data) == bytes.fromhex('01000000')
    assert proto.position_command(1, 2.5 * TURN).data == bytearray.fromhex('0000204000000000')
    assert proto.estop(3)[0].arbitration_id == 0x062
    hb = encode(1, Heartbeat(0, AxisState.CLOSED_LOOP_CONTROL, 0, False))
    assert proto.decode_feedback(hb) == Feedback(1, axis_state=8, enabled=True, axis_error=0,
                                                 trajectory_done=False)
    assert proto.decode_feedback(proto.estop(1)[0]) is None  # host -> drive: not feedback
    assert proto.can_filters([1]) == [{'can_id': 0x020, 'can_mask': 0x7E0, 'extended': False}]


f32 = st.floats(-1e6, 1e6, allow_nan=False, width=32)
u32 = st.integers(0, 2 ** 32 - 1)
u8 = st.integers(0, 255)
frames = st.one_of(
    st.builds(Heartbeat, u32, u8, u8, st.booleans()),
    st.builds(Estop),
    st.builds(GetError, u32, u32),
    st.builds(SetAxisState, u32),
    st.builds(EncoderEstimates, f32, f32),
    st.builds(SetControllerMode, u32, u32),
    st.builds(SetInputPos, f32, st.floats(-32.0 * TURN, 32.0 * TURN), st.floats(-32.0, 32.0)),
    st.builds(SetInputVel, f32, f32),
    st.builds(SetLimits, f32, f32),
    st.builds(ClearErrors, st.booleans()),
)


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 63), frames)
def test_round_trip(node, frame):
    assert_round_trip(node, frame)


def assert_round_trip(node, frame):
    """Encode, decode: the node id, the frame's type and values, and the same bytes again."""
    msg = encode(node, frame)
    got_node, got = decode(msg)
    assert got_node == node and type(got) is type(frame)
    if isinstance(frame, SetInputPos):
        # feed-forwards are quantised to 0.001 turns/s and 0.001 Nm
        assert got.position == pytest.approx(frame.position, rel=1e-6, abs=1e-6)
        assert abs(got.velocity_ff - frame.velocity_ff) <= 0.0005 * TURN + 1e-9
        assert abs(got.torque_ff - frame.torque_ff) <= 0.0005 + 1e-9
    else:
        assert close(got, frame), (got, frame)
    # Decoded values encode to the very same bytes (no drift through the turns conversion).
    assert bytes(encode(node, got).data) == bytes(msg.data)
    return msg


@settings(max_examples=500, deadline=None)
@given(st.integers(0, 0x1FFFFFFF), st.binary(max_size=8), st.booleans(), st.booleans())
def test_random_frames_never_crash_the_decoder(arb_id, data, extended, remote):
    if not extended:
        arb_id &= 0x7FF
    msg = can.Message(arbitration_id=arb_id, data=data, is_extended_id=extended,
                      is_remote_frame=remote, dlc=len(data))
    proto = get_protocol('odrive_cansimple')
    for fn in (decode, proto.decode_feedback):
        try:
            fn(msg)
        except ProtocolError:
            pass


# One strategy per frame: each frame gets its own round trip (the mixed one above may draw a
# frame rarely), and a frame added to the codec without one fails the coverage test.
ff_turns = st.floats(-32.0 * TURN, 32.0 * TURN)
FRAME_STRATEGIES = {
    Heartbeat: st.builds(Heartbeat, u32, u8, u8, st.booleans()),
    Estop: st.builds(Estop),
    GetError: st.builds(GetError, u32, u32),
    SetAxisState: st.builds(SetAxisState, u32),
    EncoderEstimates: st.builds(EncoderEstimates, f32, f32),
    SetControllerMode: st.builds(SetControllerMode, u32, u32),
    SetInputPos: st.builds(SetInputPos, f32, ff_turns, st.floats(-32.0, 32.0)),
    SetInputVel: st.builds(SetInputVel, f32, f32),
    SetLimits: st.builds(SetLimits, f32, f32),
    ClearErrors: st.builds(ClearErrors, st.booleans()),
}


def test_every_frame_has_a_round_trip_strategy():
    assert set(FRAME_STRATEGIES) == set(odrive._CMD_OF)


@pytest.mark.parametrize('cls', FRAME_STRATEGIES, ids=lambda cls: cls.__name__)
@settings(max_examples=100, deadline=None)
@given(data=st.data(), node=st.integers(0, 63))
def test_round_trip_per_frame(cls, data, node):
    frame = data.draw(FRAME_STRATEGIES[cls])
    msg = assert_round_trip(node, frame)
    assert msg.dlc == odrive._LAYOUT[odrive._CMD_OF[cls]].dlc


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 63), st.one_of(frames, st.builds(Request, st.sampled_from(
    sorted(odrive.DRIVE_TO_HOST)))))
def test_every_encoded_frame_is_copied_by_a_virtual_bus_as_a_plain_message(node, frame):
    # python-can's virtual bus deep-copies each frame for every other bus on the channel:
    # each receiver gets a can.Message equal to the frame, with a payload of its own.
    a = can.Bus(interface='virtual', channel=f'copy{node}', receive_own_messages=False)
    b = can.Bus(interface='virtual', channel=f'copy{node}', receive_own_messages=False)
    try:
        sent = encode(node, frame)
        a.send(sent)
        got = b.recv(timeout=1.0)
    finally:
        a.shutdown()
        b.shutdown()
    copied = copy.deepcopy(sent)
    for other in (got, copied):
        assert type(other) is can.Message
        assert same_frame(other, sent) and other.data is not sent.data
    assert got.is_rx and got.channel == f'copy{node}'
    got.data[:] = bytes(len(got.data))           # the receiver's changes stay its own
    assert bytes(sent.data) == bytes(encode(node, frame).data)


def same_frame(a, b):
    """Tell whether two messages are the same frame on the wire (id, flags, DLC, payload)."""
    keys = ('arbitration_id', 'is_extended_id', 'is_remote_frame', 'is_error_frame', 'dlc')
    return all(getattr(a, k) == getattr(b, k) for k in keys) and bytes(a.data) == bytes(b.data)
