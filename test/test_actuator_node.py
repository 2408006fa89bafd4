"""The actuator node in-process, and the parameter contract.

Commands -> CAN -> simulator -> cable lengths, refusals, services, stale and faulted motors,
diagnostics.
"""

from pathlib import Path
import re
import threading
import uuid

import can
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import pytest
from ros_harness import overrides
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger
import yaml

from cdsm_ros.actuation import ActuationConfig, DEFAULTS, MotorBus
from cdsm_ros.actuation.errors import BusLoadError, ConfigError
from cdsm_ros.actuation.odrive_sim import ODriveSimulator
from cdsm_ros.actuation.protocols import odrive
from cdsm_ros.actuation.protocols.odrive import AxisState, ODriveError
from cdsm_ros.ros.actuator_node import ActuatorNode, DEFAULT_CABLE_NAMES
from cdsm_ros.ros.motor_sim_node import MotorSimNode

CONFIG = Path(__file__).resolve().parent.parent / 'config'
FAST = {'actuation.feedback_timeout': 0.5, 'actuation.diagnostics_period': 0.1,
        'actuation.encoder_rate': 200.0, 'actuation.heartbeat_rate': 50.0}


def params_block(path):
    return yaml.safe_load(path.read_text())['/**']['ros__parameters']


class Rig:
    """An actuator node on a private virtual channel, a probe node and a CAN observer."""

    def __init__(self, ros, **params):
        self.ros = ros
        self.channel = f'test-{uuid.uuid4().hex}'
        values = {'actuation.channel': self.channel, **FAST, **params}
        self.node = ros.add(ActuatorNode(context=ros.context,
                                         parameter_overrides=overrides(values)))
        self.sim = self.node.simulator
        self.probe = ros.node('probe')
        self.cables, self.motors, self.diags = [], [], []
        self.probe.create_subscription(JointState, 'cable_lengths', self.cables.append, 50)
        self.probe.create_subscription(JointState, 'motor_states', self.motors.append, 50)
        self.probe.create_subscription(DiagnosticArray, '/diagnostics', self.diags.append, 50)
        self.pubs = {t: self.probe.create_publisher(Float64MultiArray, t, 10)
                     for t in ('motor_commands', 'cable_length_commands')}
        self.clients = {n: self.probe.create_client(
            SetBool if n == 'enable' else Trigger, f'/{self.node.get_name()}/{n}')
            for n in ('enable', 'stop', 'zero', 'clear_errors')}
        ros.spin_until(lambda: all(p.get_subscription_count() for p in self.pubs.values()),
                       what='command subscriptions')

    def publish(self, topic, values):
        self.pubs[topic].publish(Float64MultiArray(data=[float(v) for v in values]))

    def call(self, name, data=None):
        req = SetBool.Request(data=data) if name == 'enable' else Trigger.Request()
        return self.ros.call(self.clients[name], req)

    def lengths_near(self, expected, atol=1e-6):
        return self.cables and np.allclose(self.cables[-1].position, expected, atol=atol)

    def wait_lengths(self, expected, what='cable lengths'):
        self.ros.spin_until(lambda: self.lengths_near(expected), what=what)

    def sim_positions(self):
        return np.array(self.sim.positions())


@pytest.fixture
def rig(ros):
    return Rig(ros)


# --- the parameter contract ------------------------------------------------------------------


def test_code_defaults_equal_the_yaml_actuation_block():
    block = params_block(CONFIG / 'cdsm.yaml')
    assert block['actuation'] == DEFAULTS
    assert block['robot']['cable_names'] == DEFAULT_CABLE_NAMES
    assert ActuationConfig.from_yaml(CONFIG / 'cdsm.yaml') == ActuationConfig()


def test_hardware_example():
    hw, sim = params_block(CONFIG / 'cdsm_hardware.yaml'), params_block(CONFIG / 'cdsm.yaml')
    assert set(hw['actuation']) == set(sim['actuation']) and hw['robot'] == sim['robot']
    cfg = ActuationConfig.from_yaml(CONFIG / 'cdsm_hardware.yaml')
    assert (cfg.interface, cfg.channel, cfg.simulate, cfg.enable_on_start) == \
        ('socketcan', 'can0', False, False)
    assert cfg.bus_load().fraction < cfg.max_bus_load


@pytest.mark.parametrize('params, match', [
    ({'actuation.chanel': 'x'}, 'unknown actuation parameter'),
    ({'node_ids': [1, 2]}, 'motor_names: expected 2'),
    ({'node_ids': [1, 2, 64]}, '0..63'),
    ({'spool_radius': [0.01, 0.01]}, 'spool_radius: expected 3'),
    ({'control_rate': 0.0}, 'control_rate must be'),
    ({'protocol': 'mit'}, 'protocol'),
    ({'simulate': 'yes'}, 'simulate must be true or false'),
])
def test_config_validation(params, match):
    with pytest.raises(ConfigError, match=match):
        ActuationConfig.from_params(params)


def test_config_round_trip():
    cfg = ActuationConfig.from_params({'actuation.channel': 'abc', 'winding_sign': [1, -1, 1]})
    assert ActuationConfig.from_params(cfg.to_params()) == cfg
    assert cfg.spool.winding_sign.tolist() == [1.0, -1.0, 1.0]


def test_parameters_are_declared_with_descriptors(rig):
    for name in list(DEFAULTS) + ['robot.cable_names']:
        full = name if name.startswith('robot.') else 'actuation.' + name
        desc = rig.node.describe_parameter(full)
        # zero_angle: writable by the node only (~/zero stores the new zero; a guard refuses
        # everyone else, see the test of ~/zero).
        assert desc.description and desc.read_only == (full != 'actuation.zero_angle'), full
    assert rig.node.describe_parameter('actuation.control_rate').floating_point_range


# --- start-up --------------------------------------------------------------------------------


def test_no_parameters_at_all_runs_the_simulated_robot(ros):
    node = ros.add(ActuatorNode(context=ros.context))
    assert node.config.channel == 'cdsm_sim' and node.simulator is not None and node.enabled
    got = []
    ros.node().create_subscription(JointState, 'cable_lengths', got.append, 10)
    ros.spin_until(lambda: got, what='cable lengths')
    assert got[-1].name == DEFAULT_CABLE_NAMES
    assert np.allclose(got[-1].position, 0.085)
    ros.spin_until(lambda: all(node.simulator.motor(n).closed_loop for n in (1, 2, 3)))


def test_disabled_start_waits_for_enable(ros):
    r = Rig(ros, **{'actuation.enable_on_start': False})
    ros.spin_until(lambda: r.cables, what='lengths while idle')
    assert not any(r.sim.motor(n).closed_loop for n in (1, 2, 3))
    r.publish('motor_commands', [0.5, 0.5, 0.5])
    ros.spin_until(lambda: r.node.refused_commands == 1)
    assert 'disabled' in r.node.last_refusal and r.node.target is None
    assert r.call('enable', True).success
    ros.spin_until(lambda: all(r.sim.motor(n).closed_loop for n in (1, 2, 3)))


def test_bus_load_refusal_stops_the_start(ros):
    with pytest.raises(BusLoadError, match=r'% of 125000 bit/s'):
        ActuatorNode(context=ros.context, parameter_overrides=overrides({
            'actuation.channel': f'test-{uuid.uuid4().hex}', 'actuation.bitrate': 125000,
            'actuation.control_rate': 500.0}))


def test_cable_names_must_match_the_motor_count(ros):
    with pytest.raises(ValueError, match='cable_names'):
        ActuatorNode(context=ros.context, parameter_overrides=overrides({
            'actuation.channel': f'test-{uuid.uuid4().hex}', 'robot.cable_names': ['a', 'b']}))


# --- commands --------------------------------------------------------------------------------


@pytest.mark.parametrize('topic, publisher, names, other', [
    ('motor_states', '_motor_pub', 'motor_names', 'cable_lengths'),
    ('cable_lengths', '_cable_pub', 'cable_names', 'motor_states')])
def test_states_go_out_only_while_someone_subscribes(ros, topic, publisher, names, other):
    channel = f'test-{uuid.uuid4().hex}'
    node = ros.add(ActuatorNode(context=ros.context, parameter_overrides=overrides(
        {'actuation.channel': channel, **FAST})))
    sent, pub = [], getattr(node, publisher)
    real = pub.publish
    pub.publish = lambda msg: sent.append(msg) or real(msg)     # a spy
    probe = ros.node('probe')
    others = []                 # the other topic subscribed: measurements are coming
    probe.create_subscription(JointState, other, others.append, 50)
    ros.spin_until(lambda: len(others) >= 20, what=f'20 {other} messages')
    assert sent == []
    got = []
    probe.create_subscription(JointState, topic, got.append, 50)
    ros.spin_until(lambda: len(got) >= 3, what=f'{topic} once subscribed')
    assert got[-1].name == getattr(node, names) and len(sent) >= 3


def test_at_rest_the_measurements_are_not_judged_again_and_the_health_is_still_logged(ros):
    """Nobody subscribed: no snapshot is judged per measurement, yet a silent drive is logged.

    The snapshot was judged and stamped 100 times a second for nobody; the control loop's
    own judgement now gives the health to log.
    """
    channel = f'test-{uuid.uuid4().hex}'
    node = ros.add(ActuatorNode(context=ros.context, parameter_overrides=overrides(
        {'actuation.channel': channel, **FAST})))
    from_receive_thread, logged = [], []
    real_snapshot = node._snapshot

    def snapshot():
        if threading.current_thread() is not threading.main_thread():   # not diagnostics
            from_receive_thread.append(1)
        return real_snapshot()
    node._snapshot = snapshot
    logger = node.get_logger()
    for level in ('info', 'warning'):
        real = getattr(logger, level)
        setattr(logger, level, lambda text, _real=real, **kw: logged.append(text) or _real(
            text, **kw))
    frames = node.simulator.tx_frames
    ros.spin_until(lambda: node.simulator.tx_frames >= frames + 120, what='20 measurements')
    node.simulator.silence(2)
    ros.spin_until(lambda: any('no cable lengths published' in t and 'motor_2' in t
                               for t in logged), what='the silent drive logged')
    node.simulator.silence(2, False)
    ros.spin_until(lambda: any('cable lengths resumed' in t for t in logged),
                   what='the drive back, logged')
    assert from_receive_thread == []


def test_drives_that_come_up_after_the_node_are_not_logged_as_silent_once_they_answer(
        ros, capfd):
    """No "no cable lengths published" warning for drives heard since the last measurement.

    Nobody subscribed, the control loop's last judgement (before the drives' first frames)
    was logged on the first measurement: "no heartbeat received yet", then "resumed".
    """
    channel = f'test-{uuid.uuid4().hex}'
    node = ros.add(ActuatorNode(context=ros.context, parameter_overrides=overrides(
        {'actuation.channel': channel, 'actuation.simulate': False,
         'actuation.enable_on_start': False, **FAST})))
    ros.spin_until(lambda: node.controller.status().ticks > 10, what='the control loop')
    with ODriveSimulator((1, 2, 3), channel=channel, encoder_rate=200.0,
                         heartbeat_rate=50.0) as sim:
        ros.spin_until(lambda: sim.tx_frames >= 300, what='a second of frames')
        assert node.controller.status().faults == ()
        assert 'no cable lengths published' not in capfd.readouterr().err


def test_motor_commands_become_can_frames_and_cable_lengths(rig):
    observer = can.Bus(interface='virtual', channel=rig.channel, receive_own_messages=False)
    try:
        target = [1.0, -1.0, 0.5]
        rig.publish('motor_commands', target)
        seen = {}

        def setpoints():
            while (msg := observer.recv(0)) is not None:
                node, frame = odrive.decode(msg)
                if isinstance(frame, odrive.SetInputPos):
                    assert msg.is_extended_id is False
                    seen[node] = frame.position
            return len(seen) == 3 and np.allclose([seen[n] for n in (1, 2, 3)], target,
                                                  atol=1e-6)
        rig.ros.spin_until(setpoints, what='Set_Input_Pos frames on the bus')
    finally:
        observer.shutdown()
    expected = rig.node.spool.angles_to_lengths(target)
    assert np.allclose(expected, [0.075, 0.095, 0.080])
    rig.wait_lengths(expected)
    msg = rig.cables[-1]
    assert msg.name == DEFAULT_CABLE_NAMES
    assert msg.header.stamp.sec > 0
    rig.ros.spin_until(lambda: np.allclose(rig.motors[-1].position, target, atol=1e-6))
    assert rig.motors[-1].name == ['motor_1', 'motor_2', 'motor_3']


def test_cable_length_commands_go_through_the_spool_mapping(rig):
    lengths = [0.080, 0.090, 0.0865]
    rig.publish('cable_length_commands', lengths)
    rig.wait_lengths(lengths)
    assert np.allclose(rig.sim_positions(), rig.node.spool.lengths_to_angles(lengths),
                       atol=1e-6)


def test_cable_length_rates_follow_the_motion(rig):
    rig.publish('motor_commands', [2.0, 0.0, 0.0])

    def moving_pair():
        # motor_states and cable_lengths of one sample share their stamp
        motors = {(m.header.stamp.sec, m.header.stamp.nanosec): m for m in rig.motors}
        for c in rig.cables:
            m = motors.get((c.header.stamp.sec, c.header.stamp.nanosec))
            if m is not None and m.velocity[0] > 0.0:
                return m, c
        return None
    motor, cable = rig.ros.spin_until(moving_pair, what='a sample while motor_1 winds')
    # L' = -s r theta'
    assert np.allclose(cable.velocity, -0.010 * np.asarray(motor.velocity), atol=1e-12)
    assert cable.velocity[0] < 0.0 and cable.velocity[1] == 0.0


REFUSALS = [
    ('motor_commands', [0.1, 0.2], 'expected 3 values, got 2'),
    ('motor_commands', [0.1, 0.2, 0.3, 0.4], 'expected 3 values, got 4'),
    ('motor_commands', [0.1, float('nan'), 0.3], r'motor_2 is not finite: nan'),
    ('motor_commands', [0.1, 0.2, float('inf')], r'motor_3 is not finite: inf'),
    ('motor_commands', [2.5, 0.2, 0.3], r'motor_1 is 2\.5 rad, outside the allowed range'),
    ('motor_commands', [0.1, -2.01, 0.3], r'motor_2 is -2\.01 rad'),
    ('cable_length_commands', [0.08, 0.08], 'expected 3 values, got 2'),
    ('cable_length_commands', [0.08, float('nan'), 0.08], 'cable length of motor_2 is not'),
    ('cable_length_commands', [0.08, 0.08, 0.2], r'cable length 0\.2 m for motor_3'),
    ('cable_length_commands', [0.03, 0.08, 0.08], r'cable length 0\.03 m for motor_1'),
]


@pytest.mark.parametrize('topic, values, match', REFUSALS,
                         ids=[f'{t}-{i}' for i, (t, _, _) in enumerate(REFUSALS)])
def test_refused_commands_keep_the_last_target(rig, topic, values, match):
    good = [0.4, -0.3, 0.2]
    rig.publish('motor_commands', good)
    rig.wait_lengths(rig.node.spool.angles_to_lengths(good))
    rig.publish(topic, values)
    rig.ros.spin_until(lambda: rig.node.refused_commands == 1, what='the refusal')
    assert topic in rig.node.last_refusal
    assert re.search(match, rig.node.last_refusal), rig.node.last_refusal
    assert np.allclose(rig.node.target, good)
    # A later valid command is still taken: the node is not stuck after a refusal.
    rig.publish('motor_commands', [0.0, 0.0, 0.0])
    rig.wait_lengths([0.085] * 3)
    assert np.allclose(rig.sim_positions(), 0.0, atol=1e-6)


# --- services --------------------------------------------------------------------------------


def test_enable_false_idles_and_true_holds_without_a_jump(rig):
    rig.publish('motor_commands', [1.0, 1.0, 1.0])
    rig.wait_lengths([0.075] * 3)
    res = rig.call('enable', False)
    assert res.success and not rig.node.enabled and rig.node.target is None
    rig.ros.spin_until(lambda: not any(rig.sim.motor(n).closed_loop for n in (1, 2, 3)))
    rig.sim.set_position(2, 0.5)  # moved by hand while idle
    assert rig.call('enable', True).success
    rig.ros.spin_until(lambda: all(rig.sim.motor(n).closed_loop for n in (1, 2, 3)))
    rig.wait_lengths([0.075, 0.080, 0.075])  # holds where it is, no jump to the old target
    assert rig.node.target is None


def test_stop_estops_and_clear_errors_recovers(rig):
    rig.ros.spin_until(lambda: rig.cables)
    res = rig.call('stop')
    assert res.success and not rig.node.enabled
    rig.ros.spin_until(lambda: all(rig.sim.motor(n).axis_error & ODriveError.ESTOP_REQUESTED
                                   for n in (1, 2, 3)), what='Estop at the drives')
    rig.ros.spin_until(lambda: rig.node.bus.faulted() == [1, 2, 3])
    res = rig.call('enable', True)
    assert not res.success and 'clear_errors' in res.message
    assert rig.call('clear_errors').success
    rig.ros.spin_until(lambda: not rig.node.bus.faulted() and all(
        rig.sim.motor(n).axis_error == 0 for n in (1, 2, 3)))
    assert rig.call('enable', True).success
    rig.ros.spin_until(lambda: all(rig.sim.motor(n).closed_loop for n in (1, 2, 3)))
    rig.publish('motor_commands', [0.5, 0.5, 0.5])
    rig.wait_lengths([0.080] * 3)


def test_zero_takes_the_current_positions_as_rest_lengths(rig):
    rig.publish('motor_commands', [1.0, -0.5, 0.25])
    rig.wait_lengths([0.075, 0.090, 0.0825])
    res = rig.call('zero')
    assert res.success and 'motor_1=1.0' in res.message
    rig.wait_lengths([0.085] * 3, what='rest lengths after zeroing')
    assert np.allclose(rig.node.spool.zero_angle, [1.0, -0.5, 0.25], atol=1e-6)
    assert np.allclose(rig.node.spool.angle_max, [2.0, 2.0, 2.0])     # absolute limits
    assert 'do not move' in res.message
    rig.publish('cable_length_commands', [0.080, 0.085, 0.085])
    rig.wait_lengths([0.080, 0.085, 0.085])
    assert np.allclose(rig.sim_positions(), [1.5, -0.5, 0.25], atol=1e-6)


def test_zero_six_times_at_the_limit_cannot_wind_past_it(rig):
    """The safety issue's attack: it used to reach about 12 rad against angle_max 2.0."""
    for _ in range(6):
        lo, hi = rig.node.spool.angle_range()
        rig.publish('motor_commands', hi)
        rig.ros.spin_until(lambda: np.allclose(rig.sim_positions(), hi, atol=1e-6),
                           what='the drives at the top of the allowed range')
        # The host zeroes on what the drives *report*: wait for the report of the arrival
        # (a report from the moment of a small overshoot past the limit is refused).
        rig.ros.spin_until(lambda: np.allclose(rig.node.bus.positions_and_velocities()[0], hi,
                                               atol=1e-5)
                           and not rig.node.bus.stale(), what='the arrival reported')
        assert rig.call('zero').success
    assert np.all(rig.sim_positions() <= 2.0 + 1e-6)
    rig.publish('motor_commands', [2.5, 0.0, 0.0])
    rig.ros.spin_until(lambda: rig.node.refused_commands >= 1, what='the refusal')
    assert 'outside the allowed range' in rig.node.last_refusal


def test_zero_is_refused_outside_the_limits(rig):
    rig.ros.spin_until(lambda: rig.cables)
    assert rig.call('enable', False).success
    rig.sim.set_position(2, 2.5)          # an idle motor turned by hand past its limit
    rig.ros.spin_until(lambda: abs(rig.node.bus.state(2).position - 2.5) < 1e-6)
    res = rig.call('zero')
    assert not res.success and 'motor_2 is at 2.5 rad' in res.message
    assert np.allclose(rig.node.spool.zero_angle, 0.0)


def test_zero_is_refused_with_a_stale_motor(rig):
    rig.ros.spin_until(lambda: rig.cables)
    rig.sim.silence(3)
    rig.ros.spin_until(lambda: rig.node.bus.stale() == [3])
    res = rig.call('zero')
    assert not res.success and 'motor_3' in res.message
    assert np.allclose(rig.node.spool.zero_angle, 0.0)


# --- stale and faulted motors ----------------------------------------------------------------


def test_stale_motor_stops_fresh_cable_lengths_and_the_node_stays_up(rig):
    rig.ros.spin_until(lambda: rig.cables)
    rig.sim.silence(2)
    rig.ros.spin_until(lambda: rig.motors and rig.motors[-1].name == ['motor_1', 'motor_3'],
                       what='motor_states without the stale motor')
    rig.ros.spin_for(0.2)  # let anything already in flight arrive
    rig.cables.clear()
    rig.ros.spin_for(0.5)
    assert rig.cables == []
    assert rig.call('clear_errors').success  # still answering
    rig.sim.silence(2, False)
    rig.ros.spin_until(lambda: rig.cables, what='cable lengths resumed')


def test_faulted_motor_stops_cable_lengths(rig):
    rig.ros.spin_until(lambda: rig.cables)
    rig.sim.raise_axis_error(1, ODriveError.DRV_FAULT)
    rig.ros.spin_until(lambda: rig.node.bus.faulted() == [1])
    rig.ros.spin_for(0.2)
    rig.cables.clear()
    rig.ros.spin_for(0.5)
    assert rig.cables == []
    assert rig.motors[-1].name == ['motor_1', 'motor_2', 'motor_3']  # encoders still valid


# --- diagnostics -----------------------------------------------------------------------------


def _status(rig, name):
    for array in reversed(rig.diags):
        for s in array.status:
            if s.name.endswith(name):
                return s
    return None


def test_diagnostics_per_motor_and_bus(rig):
    rig.ros.spin_until(lambda: rig.diags and _status(rig, 'motor_3') and all(
        _status(rig, m).level == DiagnosticStatus.OK for m in ('motor_1', 'motor_2', 'motor_3')),
        what='diagnostics OK')
    values = {kv.key: kv.value for kv in _status(rig, 'motor_1').values}
    assert values['axis_state'] == 'CLOSED_LOOP_CONTROL' and values['axis_error'] == '0x00000000'
    assert float(values['feedback_age_s']) >= 0.0
    bus = {kv.key: kv.value for kv in _status(rig, 'can bus').values}
    assert float(bus['load_fraction']) == pytest.approx(rig.node.config.bus_load().fraction,
                                                        abs=1e-4)
    assert {'send_failures', 'unknown_frames', 'rx_frames'} <= set(bus)
    rig.sim.silence(2)
    rig.sim.raise_axis_error(3, ODriveError.MOTOR_OVER_TEMP)
    rig.ros.spin_until(lambda: _status(rig, 'motor_2').level == DiagnosticStatus.STALE
                       and _status(rig, 'motor_3').level == DiagnosticStatus.ERROR)
    assert 'MOTOR_OVER_TEMP' in _status(rig, 'motor_3').message


# --- shutdown and the simulator node ---------------------------------------------------------


def test_destroy_leaves_the_motors_idle(ros):
    r = Rig(ros)
    ros.spin_until(lambda: all(r.sim.motor(n).closed_loop for n in (1, 2, 3)))
    r.node.close()
    r.node.close()
    assert r.node.bus.closed
    assert all(r.sim.motor(n).axis_state == AxisState.IDLE for n in (1, 2, 3))


def test_motor_sim_node_answers_on_its_channel(ros):
    channel = f'test-{uuid.uuid4().hex}'
    node = ros.add(MotorSimNode(context=ros.context, parameter_overrides=overrides({
        'actuation.channel': channel, 'actuation.node_ids': [4, 5]})))
    with MotorBus([4, 5], interface='virtual', channel=channel, feedback_timeout=0.2) as bus:
        ros.spin_until(lambda: not bus.stale(), what='feedback from the simulator node')
        bus.enable([5])
        ros.spin_until(lambda: bus.state(5).enabled and not bus.state(4).enabled)
    assert node.simulator.motor(5).axis_state == AxisState.IDLE


# --- review findings: each test failed before its fix ----------------------------------------


def test_drives_without_encoder_feedback_never_give_cable_lengths(rig):
    """Heartbeats alone (encoder frames muted): no position, so no cable lengths, no zero."""
    rig.ros.spin_until(lambda: rig.cables)
    for n in (1, 2, 3):
        rig.sim.mute(n, encoders=True)
    rig.ros.spin_until(lambda: rig.node.bus.stale() == [1, 2, 3], what='stale encoders')
    rig.ros.spin_for(0.1)
    rig.cables.clear()
    rig.ros.spin_for(0.3)
    assert rig.cables == []
    res = rig.call('zero')
    assert not res.success and 'no encoder frame' in res.message


def test_a_command_goes_out_at_once_from_the_callers_thread(rig, monkeypatch):
    """The command ticks the control loop itself: no wait for the next periodic tick."""
    sent = []
    real = rig.node.bus.set_positions

    def spy(positions, velocity_ff=None):
        sent.append((threading.current_thread(), np.array(positions, dtype=float)))
        return real(positions, velocity_ff)
    monkeypatch.setattr(rig.node.bus, 'set_positions', spy)
    rig.node._on_motor_command(Float64MultiArray(data=[0.1, 0.2, 0.3]))
    assert sent and sent[0][0] is threading.current_thread()
    np.testing.assert_allclose(sent[0][1], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(rig.node.target, [0.1, 0.2, 0.3])


def test_motor_states_follow_the_measurements_not_a_timer(ros):
    """One motor_states message per complete measurement (every motor's encoder frame)."""
    rig = Rig(ros, **{'actuation.encoder_rate': 0.1, 'actuation.feedback_timeout': 30.0})
    # The simulator's first measurement goes out as it starts (published if the node was
    # active by then); its next one comes 10 s later.
    rig.ros.spin_until(lambda: rig.node.bus.encoder_cycles >= 1, what='the first measurement')
    rig.ros.spin_for(0.3)
    rig.motors.clear()
    rig.ros.spin_for(0.5)              # no new measurement: nothing (the timer was 100 Hz)
    assert rig.motors == []
    injector = can.Bus(interface='virtual', channel=rig.channel, receive_own_messages=False)
    try:
        values = [0.25, -0.5, 0.75]
        for node_id, value in zip((1, 2), values):
            injector.send(odrive.encode(node_id, odrive.EncoderEstimates(value, 0.0)))
        rig.ros.spin_for(0.3)          # motor 3 has not reported: not a measurement yet
        assert rig.motors == []
        injector.send(odrive.encode(3, odrive.EncoderEstimates(values[2], 0.0)))
        rig.ros.spin_until(lambda: rig.motors, what='motor_states of the measurement')
        rig.ros.spin_for(0.3)
    finally:
        injector.shutdown()
    assert len(rig.motors) == 1
    np.testing.assert_allclose(rig.motors[0].position, values, atol=1e-6)
    rig.ros.spin_until(lambda: rig.cables, what='cable_lengths of the measurement')
    assert rig.cables[-1].header.stamp == rig.motors[0].header.stamp


def test_no_timer_wakes_the_node_more_often_than_its_diagnostics(ros):
    """Measurements come from the receive thread, changes are handed to the executor."""
    rig = Rig(ros, **{'actuation.control_rate': 500.0, 'actuation.diagnostics_period': 1.0})
    rig.ros.spin_until(lambda: rig.diags, what='the first diagnostics')
    periods = [t.timer_period_ns * 1e-9 for t in rig.node.timers if not t.is_canceled()]
    assert min(periods) == pytest.approx(1.0)   # no 500 Hz timer, no 20 Hz poll for changes


def test_changes_of_the_robot_state_are_on_diagnostics_at_once(ros):
    # A minute between periodic messages: what comes within the test's deadlines is the
    # report of a change, handed from the thread that made it to the executor.
    rig = Rig(ros, **{'actuation.diagnostics_period': 60.0})
    rig.ros.spin_until(lambda: rig.diags and _status(rig, 'safety'),
                       what='the report of the start-up (configure, activate, enable)')
    assert _status(rig, 'safety').level == DiagnosticStatus.OK
    rig.sim.raise_axis_error(2, ODriveError.MOTOR_OVER_TEMP)       # the control thread
    rig.ros.spin_until(lambda: _status(rig, 'safety').level == DiagnosticStatus.ERROR,
                       what='the safe state on /diagnostics')
    assert 'MOTOR_OVER_TEMP' in _status(rig, 'safety').message
    rig.diags.clear()
    assert rig.call('clear_errors').success                         # a service callback
    rig.ros.spin_until(lambda: rig.diags, what='the report of ~/clear_errors')
    assert 'SAFE' not in _status(rig, 'safety').message


def test_with_a_silent_drive_the_others_states_go_on(rig):
    """Motor 3 silent: motor_states of motors 1 and 2 go on, cable lengths stop."""
    rig.ros.spin_until(lambda: rig.motors and rig.cables, what='the first states')
    rig.sim.silence(3)
    rig.ros.spin_until(lambda: 3 in rig.node.bus.stale(), what='motor 3 stale')
    rig.ros.spin_for(0.1)
    rig.motors.clear()
    rig.cables.clear()
    rig.ros.spin_until(lambda: len(rig.motors) >= 5, what='states of the two that answer')
    assert {tuple(m.name) for m in rig.motors} == {tuple(rig.node.motor_names[:2])}
    assert rig.cables == []
    rig.sim.silence(3, False)
    rig.ros.spin_until(lambda: rig.cables, what='cable lengths again')
    assert tuple(rig.motors[-1].name) == tuple(rig.node.motor_names)


@pytest.mark.parametrize('name, value, match', [
    ('actuation.control_rate', 100, r"'actuation.control_rate' has the wrong type.*100\.0"),
    ('actuation.winding_sign', [1, -1, 1], r'wrong type.*decimal point'),
    ('actuation.control_rate', 50000.0, r"'actuation.control_rate'.*out of range"),
])
def test_parameter_type_and_range_errors_are_one_clear_value_error(ros, name, value, match):
    with pytest.raises(ValueError, match=match):
        ActuatorNode(context=ros.context, parameter_overrides=overrides(
            {'actuation.channel': f'test-{uuid.uuid4().hex}', name: value}))


def test_zero_stores_the_new_zero_angle_and_refuses_a_direct_set(rig):
    from rclpy.parameter import Parameter
    rig.publish('motor_commands', [1.0, -0.5, 0.25])
    rig.wait_lengths([0.075, 0.090, 0.0825])
    assert rig.call('zero').success
    stored = rig.node.get_parameter('actuation.zero_angle').value
    assert np.allclose(stored, [1.0, -0.5, 0.25], atol=1e-6)     # `ros2 param dump` saves it
    result = rig.node.set_parameters([Parameter('actuation.zero_angle', value=[0.0] * 3)])[0]
    assert not result.successful and 'only through ~/zero' in result.reason
    assert np.allclose(rig.node.spool.zero_angle, stored)


def test_diagnostics_names_carry_the_namespace(ros):
    channel = f'test-{uuid.uuid4().hex}'
    node = ros.add(ActuatorNode(context=ros.context, namespace='arm1',
                                parameter_overrides=overrides({**FAST,
                                                               'actuation.channel': channel})))
    diags = []
    ros.node('ns_probe').create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)
    ros.spin_until(lambda: diags, what='diagnostics')
    names = {s.name for s in diags[-1].status}
    assert {'/arm1/actuator_node: motor_1', '/arm1/actuator_node: can bus',
            '/arm1/actuator_node: safety'} <= names
    assert node.get_fully_qualified_name() == '/arm1/actuator_node'
