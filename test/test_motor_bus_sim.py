"""MotorBus against ODriveSimulator on a private virtual channel per test."""

import math
import struct
import threading
import time
import uuid

import can
from can.interfaces.virtual import VirtualBus
import numpy as np
import pytest
from waits import wait_until

from cdsm_ros.actuation.config import ActuationConfig
from cdsm_ros.actuation.controller import HOLD_REPEAT_PERIOD, SETPOINT_BURST
from cdsm_ros.actuation.errors import ConfigError, MotorBusError
from cdsm_ros.actuation.motor_bus import MotorBus
from cdsm_ros.actuation.odrive_sim import ODriveSimulator
from cdsm_ros.actuation.protocols import odrive
from cdsm_ros.actuation.protocols.odrive import AxisState, ODriveError

IDS = (1, 2, 3)
TIMEOUT = 0.5  # s, feedback timeout of the bus under test (short, yet far above load jitter)


@pytest.fixture
def channel():
    return f'test-{uuid.uuid4().hex}'


@pytest.fixture
def sim(channel):
    s = ODriveSimulator(IDS, channel=channel, tick=0.002, encoder_rate=200.0,
                        heartbeat_rate=50.0, initial_positions=[0.1, -0.2, 0.3],
                        velocity_limit=30.0, accel_limit=600.0)
    yield s
    s.close()


@pytest.fixture
def bus(channel, sim):
    b = MotorBus(IDS, interface='virtual', channel=channel, feedback_timeout=TIMEOUT,
                 bus_kwargs={'receive_own_messages': False})
    yield b
    b.close()


@pytest.fixture
def raw(channel):
    """Open a third party on the channel (another host, or a test probe)."""
    b = can.Bus(interface='virtual', channel=channel, receive_own_messages=False)
    yield b
    b.shutdown()


def fresh(bus):
    return not bus.stale()


def test_feedback_comes_back(sim, bus):
    # Fresh needs encoder frames (200 Hz); the state needs a heartbeat too (50 Hz).
    wait_until(lambda: fresh(bus) and all(s.axis_state for s in bus.states()),
               what='encoder feedback and a heartbeat of every motor')
    pos, vel = bus.positions_and_velocities()
    np.testing.assert_allclose(pos, [0.1, -0.2, 0.3], atol=1e-6)
    np.testing.assert_array_equal(vel, 0.0)
    for s in bus.states():
        assert s.axis_state == AxisState.IDLE and not s.enabled and s.axis_error == 0
    assert bus.stats().rx_frames > 0 and bus.stats().unknown_frames == 0


def test_never_heard_is_stale(channel):
    with MotorBus([7], interface='virtual', channel=channel, feedback_timeout=TIMEOUT) as b:
        assert b.stale() == [7]
        assert math.isinf(b.state(7).age())


def test_enable_and_commands_reach_the_simulator(sim, bus):
    wait_until(lambda: fresh(bus))
    assert bus.enable() == 0
    wait_until(lambda: all(s.enabled for s in bus.states()), what='closed loop reported')
    assert sim.motor(1).closed_loop and sim.motor(1).input_mode == odrive.InputMode.PASSTHROUGH
    target = [1.0, -1.5, 0.25]
    assert bus.set_positions(target) == 0
    wait_until(lambda: np.allclose([sim.motor(n).input_pos for n in IDS], target, atol=1e-6),
               what='setpoints at the simulator')
    wait_until(lambda: np.allclose(bus.positions_and_velocities()[0], target, atol=1e-5),
               what='feedback at the targets')
    assert all(s.trajectory_done for s in bus.states()) or wait_until(
        lambda: all(s.trajectory_done for s in bus.states()))


def test_motion_respects_the_velocity_limit_sent_with_set_limits(sim, bus):
    wait_until(lambda: fresh(bus))
    bus.set_limits(velocity_limit=5.0, current_limit=3.0)
    bus.enable()
    wait_until(lambda: abs(sim.motor(1).velocity_limit - 5.0) < 1e-5 and sim.motor(1).closed_loop)
    assert sim.motor(1).current_limit == pytest.approx(3.0)
    bus.set_positions([3.0, 3.0, 3.0])
    seen = []
    wait_until(lambda: seen.append(bus.positions_and_velocities()[1]) or np.allclose(
        bus.positions_and_velocities()[0], 3.0, atol=1e-5), what='arrival')
    speeds = np.abs(np.array(seen))
    assert np.nanmax(speeds) <= 5.0 * (1 + 1e-5)  # float32 on the wire
    assert np.nanmax(speeds) > 0.0


def test_stale_when_a_drive_goes_silent_and_fresh_again(sim, bus):
    wait_until(lambda: fresh(bus))
    sim.silence(2)
    assert wait_until(lambda: bus.stale(), what='stale motor') == [2]
    # Heartbeats and encoder frames age apart: either may be the first past the timeout.
    wait_until(lambda: bus.state(2).is_stale(TIMEOUT), what='no encoder frame from motor 2')
    sim.silence(2, False)
    wait_until(lambda: fresh(bus), what='motor 2 back')


def test_dropped_frames_make_the_motors_stale(sim, bus):
    wait_until(lambda: fresh(bus))
    sim.drop_probability = 1.0
    wait_until(lambda: bus.stale() == list(IDS), what='all stale')
    sim.drop_probability = 0.0
    wait_until(lambda: fresh(bus))


def test_delayed_frames_longer_than_the_timeout_make_the_motors_stale(sim, bus):
    wait_until(lambda: fresh(bus))
    sim.delay = 30.0  # frames are held far beyond the test: nothing arrives
    wait_until(lambda: bus.stale() == list(IDS), what='all stale')
    sim.delay = 0.0
    wait_until(lambda: fresh(bus))


def test_axis_error_is_surfaced_and_cleared(sim, bus):
    wait_until(lambda: fresh(bus))
    bus.enable()
    wait_until(lambda: all(s.enabled for s in bus.states()))
    sim.raise_axis_error(3, ODriveError.DRV_FAULT)
    assert wait_until(lambda: bus.faulted(), what='fault reported') == [3]
    s = bus.state(3)
    assert s.axis_error == ODriveError.DRV_FAULT and not s.enabled
    bus.enable([3])  # a faulted drive refuses to arm
    wait_until(lambda: sim.motor(3).received.get('SetAxisState', 0) >= 2)
    assert not sim.motor(3).closed_loop
    bus.clear_errors([3])
    wait_until(lambda: sim.motor(3).axis_error == 0)
    wait_until(lambda: not bus.faulted() and bus.state(3).stamp > s.stamp)
    bus.enable([3])
    wait_until(lambda: bus.state(3).enabled)


def test_estop_latches_an_error_on_every_drive(sim, bus):
    wait_until(lambda: fresh(bus))
    bus.enable()
    wait_until(lambda: all(s.enabled for s in bus.states()))
    assert bus.estop() == 0
    wait_until(lambda: bus.faulted() == list(IDS), what='Estop reported')
    for n in IDS:
        assert bus.state(n).axis_error & ODriveError.ESTOP_REQUESTED
        assert sim.motor(n).axis_state == AxisState.IDLE


def test_close_twice_leaves_the_motors_idle(sim, channel):
    b = MotorBus(IDS, interface='virtual', channel=channel, feedback_timeout=TIMEOUT)
    wait_until(lambda: fresh(b))
    b.enable()
    wait_until(lambda: all(sim.motor(n).closed_loop for n in IDS))
    b.close()
    b.close()
    assert b.closed
    wait_until(lambda: not any(sim.motor(n).closed_loop for n in IDS), what='idle after close')
    with pytest.raises(MotorBusError, match='closed'):
        b.set_positions([0.0, 0.0, 0.0])


def test_a_bus_passed_in_is_not_shut_down(sim, channel):
    shared = can.Bus(interface='virtual', channel=channel, receive_own_messages=False)
    try:
        with MotorBus(IDS, bus=shared, feedback_timeout=TIMEOUT) as b:
            wait_until(lambda: fresh(b))
        shared.send(odrive.encode(1, odrive.SetInputPos(0.5)), timeout=0.1)  # still open
        wait_until(lambda: sim.motor(1).input_pos == pytest.approx(0.5, abs=1e-6))
    finally:
        shared.shutdown()


def test_unknown_and_bad_frames_are_counted_not_fatal(sim, bus, raw):
    wait_until(lambda: fresh(bus))
    before = bus.stats()
    raw.send(can.Message(arbitration_id=1 << 5 | 0x1E, data=b'', is_extended_id=False))
    raw.send(can.Message(arbitration_id=0x029, data=b'\x00\x00', is_extended_id=False))
    wait_until(lambda: bus.stats().unknown_frames == before.unknown_frames + 2)
    nan = odrive.encode(2, odrive.EncoderEstimates(0.0, 0.0))
    nan.data = bytearray(b'\x00\x00\xc0\x7f') + nan.data[4:]  # a NaN position
    raw.send(nan)
    wait_until(lambda: bus.stats().bad_frames == before.bad_frames + 1)
    assert math.isfinite(bus.state(2).position)
    # Frames of other node ids never reach the bus (filters).
    rx = bus.stats().rx_frames
    raw.send(odrive.encode(9, odrive.Heartbeat()))
    raw.send(odrive.encode(1, odrive.Heartbeat(0, AxisState.IDLE, 0, True)))
    wait_until(lambda: bus.stats().rx_frames > rx)
    assert bus.stats().unknown_frames == before.unknown_frames + 2
    wait_until(lambda: fresh(bus), what='still working')


def test_rtr_request_is_answered(sim, bus, raw):
    wait_until(lambda: fresh(bus))
    sim.raise_axis_error(2, ODriveError.MOTOR_OVER_TEMP)
    raw.send(odrive.encode(2, odrive.Request(odrive.Cmd.GET_ERROR)))
    wait_until(lambda: bus.state(2).disarm_reason == ODriveError.MOTOR_OVER_TEMP,
               what='Get_Error answer')


def test_send_failures_are_counted(sim, bus, monkeypatch):
    def broken(msg, timeout=None):
        raise can.CanOperationError('bus off')
    monkeypatch.setattr(bus.bus, 'send', broken)
    assert bus.set_positions([0.0, 0.0, 0.0]) == 3
    assert bus.stats().send_failures == 3
    bus.close()  # IDLE cannot be sent: logged, not raised
    assert bus.stats().send_failures == 6


def test_receive_errors_do_not_kill_the_receive_thread(sim, channel):
    class Flaky(VirtualBus):
        failures = 3

        def _recv_internal(self, timeout):
            if Flaky.failures:
                Flaky.failures -= 1
                raise can.CanOperationError('glitch')
            return super()._recv_internal(timeout)

    flaky = Flaky(channel=channel, receive_own_messages=False)
    try:
        with MotorBus(IDS, bus=flaky, feedback_timeout=TIMEOUT) as b:
            wait_until(lambda: fresh(b), what='feedback after receive errors')
            assert b.stats().receive_errors == 3
    finally:
        flaky.shutdown()


def test_send_uses_a_timeout(sim, bus, monkeypatch):
    seen = []
    real = bus.bus.send
    monkeypatch.setattr(bus.bus, 'send', lambda msg, timeout=None: seen.append(timeout) or
                        real(msg, timeout))
    bus.set_positions([0.0, 0.0, 0.0])
    assert seen == [bus.send_timeout] * 3 and all(t > 0 for t in seen)


def test_standard_ids_only(sim, bus, raw):
    wait_until(lambda: fresh(bus))
    bus.enable()
    got = wait_until(lambda: raw.recv(0.5), what='a frame of the host')
    assert got.is_extended_id is False


@pytest.mark.parametrize('kwargs, match', [
    ({'node_ids': []}, 'non-empty'), ({'node_ids': [1, 1]}, 'distinct'),
    ({'node_ids': [1], 'interface': 'virtual'}, 'interface and channel'),
    ({'node_ids': [64], 'interface': 'virtual', 'channel': 'x'}, 'node id'),
    ({'node_ids': [1], 'interface': 'virtual', 'channel': 'x', 'feedback_timeout': 0.0},
     'timeout'),
])
def test_invalid_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MotorBus(**kwargs)


def test_missing_interface_raises_motor_bus_error():
    with pytest.raises(MotorBusError, match='cannot open CAN interface'):
        MotorBus([1], interface='socketcan', channel='cdsm-no-such-can')


def test_unknown_node_ids_in_commands(bus):
    with pytest.raises(ConfigError, match='not on this bus'):
        bus.enable([9])
    with pytest.raises(ConfigError, match='expected 3 positions'):
        bus.set_positions([0.0])


def test_the_whole_stack_from_a_dict_without_ros(channel):
    cfg = ActuationConfig.from_params({'actuation.channel': channel, 'feedback_timeout': 0.2})
    with cfg.build() as stack:
        assert stack.simulator is not None and stack.load.fraction == pytest.approx(0.08505)
        wait_until(lambda: all(s.enabled for s in stack.bus.states()), what='enabled on start')
        angles = stack.spool.angles_for_lengths([0.080, 0.085, 0.090])
        stack.bus.set_positions(angles)
        wait_until(lambda: np.allclose(
            stack.spool.angles_to_lengths(stack.bus.positions_and_velocities()[0]),
            [0.080, 0.085, 0.090], atol=1e-7))
        sim = stack.simulator
    stack.close()  # twice is fine
    assert not any(sim.motor(n).closed_loop for n in IDS)


def test_commands_keep_to_the_setpoint_budget_and_the_last_one_goes_out(channel, monkeypatch):
    """Commands far above the control rate: at most rate x time + SETPOINT_BURST setpoints."""
    rate = 20.0
    cfg = ActuationConfig.from_params({'actuation.channel': channel, 'control_rate': rate})
    with cfg.build() as stack:
        controller = stack.controller
        wait_until(lambda: controller.status().enabled, what='enabled on start')
        sent = []
        real = stack.bus.set_positions

        def spy(positions, velocity_ff=None):
            sent.append((time.monotonic(), threading.current_thread(), np.array(positions)))
            return real(positions, velocity_ff)
        monkeypatch.setattr(stack.bus, 'set_positions', spy)
        start = time.monotonic()
        for i in range(300):
            controller.command_angles([0.001 * i, 0.0, -0.001 * i])
        end = time.monotonic()
        inside = [s for s in sent if start <= s[0] <= end]
        assert len(inside) <= rate * (end - start) + SETPOINT_BURST
        # The first went out at once, from the commanding thread; the last is never lost:
        # the next periodic tick sends it.
        assert inside[0][1] is threading.current_thread()
        np.testing.assert_allclose(inside[0][2], [0.0, 0.0, 0.0])
        wait_until(lambda: np.allclose(sent[-1][2], [0.299, 0.0, -0.299]),
                   what='the last command sent by the control loop')


def test_on_encoder_cycle_fires_once_per_complete_measurement(channel, raw):
    cycles = []
    with MotorBus(IDS, interface='virtual', channel=channel, feedback_timeout=TIMEOUT,
                  on_encoder_cycle=cycles.append) as b:
        def frame(node_id, position):
            raw.send(odrive.encode(node_id, odrive.EncoderEstimates(position, 0.0)))

        frame(1, 0.1)
        frame(1, 0.2)                       # the same motor twice: still incomplete
        frame(2, 0.3)
        raw.send(odrive.encode(3, odrive.Heartbeat(0, AxisState.IDLE)))    # not an encoder
        wait_until(lambda: b.stats().rx_frames == 4, what='four frames received')
        assert cycles == [] and b.encoder_cycles == 0
        frame(3, 0.4)
        wait_until(lambda: len(cycles) == 1, what='one complete measurement')
        assert b.state(1).position == pytest.approx(0.2) and b.encoder_cycles == 1
        assert cycles[0] <= b.clock()
        for node_id in (3, 2):
            frame(node_id, 0.5)
        wait_until(lambda: b.stats().rx_frames == 7, what='seven frames received')
        assert len(cycles) == 1             # motor 1 has not reported since
        frame(1, 0.6)
        wait_until(lambda: len(cycles) == 2, what='the second measurement')


@pytest.mark.parametrize('overdue_after', [0.1, None])
def test_an_overdue_measurement_is_reported_on_the_frames_that_still_come(channel, raw,
                                                                          overdue_after):
    """Motor 3 silent: with overdue_after, the others' frames call back, spaced by it."""
    now = [0.0]                             # the bus's clock, set by the test
    cycles = []
    with MotorBus(IDS, interface='virtual', channel=channel, feedback_timeout=TIMEOUT,
                  clock=lambda: now[0], on_encoder_cycle=cycles.append,
                  overdue_after=overdue_after) as b:
        def frame_at(t, node_id):
            now[0] = t
            count = b.stats().rx_frames
            raw.send(odrive.encode(node_id, odrive.EncoderEstimates(0.1 * node_id, 0.0)))
            wait_until(lambda: b.stats().rx_frames == count + 1, what=f'frame of {node_id}')

        frame_at(0.01, 1)
        frame_at(0.02, 2)                   # incomplete, not overdue yet
        frame_at(0.20, 1)                   # overdue: called
        frame_at(0.21, 2)                   # 0.01 s after that call: not again
        frame_at(0.29, 1)
        frame_at(0.31, 2)                   # 0.11 s after it: called
        frame_at(0.32, 3)                   # complete
        frame_at(0.35, 1)                   # 0.03 s after a complete one: not overdue
        expected = [0.20, 0.31, 0.32] if overdue_after else [0.32]
        assert cycles == pytest.approx(expected) and b.encoder_cycles == 1


@pytest.mark.parametrize('overdue_after', [0.0, -0.1])
def test_overdue_after_must_be_positive(channel, overdue_after):
    with pytest.raises(ConfigError, match=f'overdue_after must be > 0 s or None, got '
                                          f'{overdue_after}'):
        MotorBus(IDS, interface='virtual', channel=channel, overdue_after=overdue_after)


def test_the_simulator_ticks_fast_enough_for_its_frame_rates(channel):
    """A frame goes out on a tick only: 500 Hz needs a 1 ms tick (motor_sim_node sets none)."""
    for rates, tick in (({}, 0.005), ({'encoder_rate': 500.0}, 0.001),
                        ({'encoder_rate': 50.0, 'heartbeat_rate': 250.0}, 0.002)):
        sim = ODriveSimulator(IDS, channel=channel, start=False, **rates)
        assert sim.tick == pytest.approx(tick)
        sim.close()
    with pytest.raises(ConfigError, match='tick'):
        ODriveSimulator(IDS, channel=channel, start=False, tick=0.0)


def test_at_rest_the_simulator_wakes_only_for_its_frames(channel, raw):
    """Drives standing still: one wake per round of cyclic frames, not one per tick.

    The default tick (5 ms) is twice the encoder rate (100 Hz): it woke 200 times a second
    at rest, half of them for nothing (the idle suite's largest thread).
    """
    with ODriveSimulator(IDS, channel=channel, encoder_rate=100.0, heartbeat_rate=10.0) as s:
        wait_until(lambda: s.tx_frames >= 300, what='a second of cyclic frames')
        wakeups, frames = s.wakeups, s.tx_frames
        wait_until(lambda: s.tx_frames >= frames + 330, what='another second of frames')
        woke, sent = s.wakeups - wakeups, s.tx_frames - frames
    # 3 encoder frames a round (and 3 heartbeats every tenth): a third of a wake per frame;
    # a wake on every tick was 0.6.
    assert woke <= 0.4 * sent, (woke, sent)


def test_the_simulator_ticks_while_a_drive_moves_and_sleeps_to_the_next_frame_at_rest(channel):
    sim = ODriveSimulator(IDS, channel=channel, start=False, encoder_rate=100.0,
                          heartbeat_rate=10.0)
    try:
        for n, m in sim._motors.items():
            m.next_encoder, m.next_heartbeat = 10.0 + 0.001 * n, 10.05
        assert sim._wake_time(9.005, 9.0) == pytest.approx(9.05)       # REST_WAIT
        assert sim._wake_time(10.0, 9.99) == pytest.approx(10.001)     # node 1's encoder
        sim.silence(1)
        assert sim._wake_time(10.0, 9.99) == pytest.approx(10.002)     # a silent drive sends none
        sim._motors[3].axis_state = AxisState.CLOSED_LOOP_CONTROL
        assert sim._wake_time(10.0, 9.99) == pytest.approx(10.002)     # at its target
        sim._motors[3].input_pos = 0.5
        assert sim._wake_time(9.995, 9.99) == 9.995                    # moving: the next tick
        sim._motors[3].input_pos = 0.0
        sim._motors[2].velocity = 1.0                                   # coasting after a disarm
        assert sim._wake_time(9.995, 9.99) == 9.995
    finally:
        sim.close()


# --- review findings: each test failed before its fix ----------------------------------------


def test_heartbeats_without_positions_are_stale(channel):
    # A drive that sends heartbeats but no encoder estimates has no position: never fresh.
    with ODriveSimulator(IDS, channel=channel, encoder_rate=0.0, heartbeat_rate=50.0):
        with MotorBus(IDS, interface='virtual', channel=channel,
                      feedback_timeout=TIMEOUT) as b:
            wait_until(lambda: all(b.state(n).axis_state for n in IDS), what='heartbeats')
            assert b.stale() == list(IDS)
            assert all(math.isnan(p) for p in b.positions_and_velocities()[0])


def test_close_waits_for_a_send_in_flight_and_idles_last(sim, channel):
    """close() racing enable() must leave the drives idle, however the sends interleave."""
    entered, release = threading.Event(), threading.Event()

    class SlowBus(VirtualBus):
        def send(self, msg, timeout=None):
            # Hold the first CLOSED_LOOP request on the wire, as a full tx queue would.
            if msg.arbitration_id & 0x1F == odrive.Cmd.SET_AXIS_STATE and msg.data[0] == 8 \
                    and not entered.is_set():
                entered.set()
                release.wait(5.0)
            super().send(msg, timeout)

    slow = SlowBus(channel=channel, receive_own_messages=False)
    b = MotorBus(IDS, bus=slow, feedback_timeout=TIMEOUT)
    wait_until(lambda: fresh(b))
    outcome = []

    def enable():
        try:
            outcome.append(b.enable())
        except MotorBusError as exc:       # its later frames meet the closed bus
            outcome.append(exc)
    enabling = threading.Thread(target=enable)
    enabling.start()
    assert entered.wait(5.0)
    closing = threading.Thread(target=b.close)
    closing.start()
    closing.join(0.2)          # close() must wait for the frame in flight ...
    assert closing.is_alive()
    release.set()
    enabling.join(5.0)
    closing.join(5.0)
    assert b.closed
    # enable() either sent all its frames before close() got the lock, or met the closed
    # bus; in both orders close()'s IDLE frames are the last ones.
    assert len(outcome) == 1 and (outcome[0] == 0 or isinstance(outcome[0], MotorBusError))
    # ... so its IDLE frames come after it: no drive is left in closed loop.
    wait_until(lambda: all(sim.motor(n).axis_state == AxisState.IDLE for n in IDS), 2.0,
               'every drive idle')
    slow.shutdown()


def test_clear_errors_keeps_the_error_of_a_motor_not_reached(sim, bus, monkeypatch):
    sim.raise_axis_error(2, ODriveError.MOTOR_OVER_TEMP)
    wait_until(lambda: bus.faulted() == [2], what='axis error')
    sim.silence(2)                           # no heartbeat will correct the local flag
    real_send = bus.bus.send

    def refuse_clear(msg, timeout=None):
        if msg.arbitration_id == odrive.arbitration_id(2, odrive.Cmd.CLEAR_ERRORS):
            raise can.CanOperationError('tx queue full')
        real_send(msg, timeout)
    monkeypatch.setattr(bus.bus, 'send', refuse_clear)
    assert bus.clear_errors() == 1
    assert bus.faulted() == [2]


@pytest.mark.parametrize('value', [float('nan'), float('inf')])
def test_simulator_ignores_non_finite_setpoints(sim, bus, raw, value):
    bus.enable()
    wait_until(lambda: all(sim.motor(n).closed_loop for n in IDS))
    before = sim.positions()
    nan_frame = can.Message(arbitration_id=odrive.arbitration_id(1, odrive.Cmd.SET_INPUT_POS),
                            data=struct.pack('<fhh', value, 0, 0), is_extended_id=False)
    raw.send(nan_frame)
    wait_until(lambda: sim.motor(1).received.get('SetInputPos', 0) >= 1, what='frame handled')
    assert sim.motor(1).input_pos == pytest.approx(before[0])
    bus.set_positions([0.5, -0.2, 0.3])       # still alive and tracking
    wait_until(lambda: abs(sim.positions()[0] - 0.5) < 1e-6, what='tracking after NaN')


def test_a_can_interface_that_does_not_open_says_how_to_fix_it():
    from cdsm_ros.actuation.motor_bus import open_hint
    assert 'modprobe can_raw' in open_hint('socketcan', 'can0', OSError(97, 'no family'))
    assert 'ip link add dev vcan0 type vcan' in open_hint('socketcan', 'vcan0',
                                                          OSError(19, 'No such device'))
    assert 'ip link set can0 up type can' in open_hint('socketcan', 'can0',
                                                       OSError(19, 'No such device'))
    assert open_hint('virtual', 'x', OSError(19, 'x')) == ''
    with pytest.raises(MotorBusError, match=r"channel 'can0'.*(modprobe|ip link)"):
        MotorBus([1], interface='socketcan', channel='can0')


def test_a_held_target_is_repeated_at_the_hold_rate_not_on_every_tick(channel, raw):
    # control_rate 100 Hz: while the target holds, Set_Input_Pos goes out again every
    # HOLD_REPEAT_PERIOD (10 Hz), not 100 times a second per motor.
    cfg = ActuationConfig.from_params({'actuation.channel': channel, 'control_rate': 100.0})
    with cfg.build() as stack:
        wait_until(lambda: stack.controller.status().enabled, what='enabled on start')
        stack.controller.command_angles([0.1, 0.2, 0.3])
        wait_until(lambda: raw.recv(timeout=0.1) is not None, what='frames on the bus')
        while raw.recv(timeout=0.0) is not None:
            pass
        start, setpoints = time.monotonic(), dict.fromkeys(IDS, 0)
        while (elapsed := time.monotonic() - start) < 0.6:
            msg = raw.recv(timeout=0.05)
            if msg is not None and isinstance(odrive.decode(msg)[1], odrive.SetInputPos):
                setpoints[odrive.split_id(msg.arbitration_id)[0]] += 1
        for count in setpoints.values():
            assert 1 <= count <= elapsed / HOLD_REPEAT_PERIOD + 1
