"""config/odrive_cansimple.dbc against the encoder.

cantools (an independent decoder) finds the same values in our frames, and we decode the
frames cantools encodes.
"""

import math
from pathlib import Path

import can
import cantools
import pytest

from cdsm_ros.actuation.protocols import odrive
from cdsm_ros.actuation.protocols.odrive import (ClearErrors, Cmd, EncoderEstimates, Estop,
                                                 GetError, Heartbeat, SetAxisState,
                                                 SetControllerMode, SetInputPos, SetInputVel,
                                                 SetLimits)

DBC = Path(__file__).resolve().parent.parent / 'config' / 'odrive_cansimple.dbc'
TURN = 2.0 * math.pi

# (frame, the DBC signals in wire units: turns, turns/s, Nm, A)
CASES = [
    (Heartbeat(0x02000020, 8, 0, True),
     {'Axis_Error': 0x02000020, 'Axis_State': 8, 'Procedure_Result': 0,
      'Trajectory_Done_Flag': 1}),
    (Estop(), {}),
    (GetError(0x1000, 0x2000000), {'Active_Errors': 0x1000, 'Disarm_Reason': 0x2000000}),
    (SetAxisState(8), {'Axis_Requested_State': 8}),
    (EncoderEstimates(1.25 * TURN, -3.5 * TURN), {'Pos_Estimate': 1.25, 'Vel_Estimate': -3.5}),
    (SetControllerMode(3, 1), {'Control_Mode': 3, 'Input_Mode': 1}),
    (SetInputPos(-2.75 * TURN, 1.234 * TURN, -0.5),
     {'Input_Pos': -2.75, 'Vel_FF': 1.234, 'Torque_FF': -0.5}),
    (SetInputVel(4.5 * TURN, 0.125), {'Input_Vel': 4.5, 'Input_Torque_FF': 0.125}),
    (SetLimits(12.5 * TURN, 7.5), {'Velocity_Limit': 12.5, 'Current_Limit': 7.5}),
    (ClearErrors(True), {'Identify': 1}),
]


@pytest.fixture(scope='module')
def db():
    return cantools.database.load_file(str(DBC))


def test_one_message_per_command_and_node(db):
    ids = {m.frame_id for m in db.messages}
    assert ids == {n << 5 | c for n in (1, 2, 3) for c in Cmd}
    for m in db.messages:
        node, cmd = odrive.split_id(m.frame_id)
        assert m.name.startswith(f'Axis{node}_')
        assert m.is_extended_frame is False
        assert m.length == odrive._LAYOUT[cmd][2]


def test_every_command_is_covered():
    assert {odrive._CMD_OF[type(f)] for f, _ in CASES} == set(Cmd)


@pytest.mark.parametrize('node', [1, 3])
@pytest.mark.parametrize('frame, signals', CASES, ids=[type(c[0]).__name__ for c in CASES])
def test_cantools_decodes_our_frames(db, node, frame, signals):
    msg = odrive.encode(node, frame)
    got = db.decode_message(msg.arbitration_id, bytes(msg.data), decode_choices=False)
    assert set(got) == set(signals)
    for name, value in signals.items():
        assert got[name] == pytest.approx(value, rel=1e-6, abs=1e-9), name


@pytest.mark.parametrize('frame, signals', CASES, ids=[type(c[0]).__name__ for c in CASES])
def test_we_decode_cantools_frames(db, frame, signals):
    m = db.get_message_by_frame_id(2 << 5 | odrive._CMD_OF[type(frame)])
    data = m.encode(signals, padding=False) if signals else b''
    node, got = odrive.decode(can.Message(arbitration_id=m.frame_id, data=data,
                                          is_extended_id=False))
    assert node == 2
    for key, value in vars(frame).items():
        assert getattr(got, key) == pytest.approx(value, rel=1e-6, abs=1e-9), key


def test_axis_state_names(db):
    m = db.get_message_by_name('Axis1_Heartbeat')
    got = m.decode(bytes(odrive.encode(1, Heartbeat(0, 8, 0, False)).data))
    assert str(got['Axis_State']) == 'CLOSED_LOOP_CONTROL'
