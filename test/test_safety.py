"""The safety policy end to end: every simulated fault makes the whole robot safe.

One test per fault the simulator injects (axis error, silence, lost heartbeats only, lost
encoder frames only, 90 % frame drop, 0.6 s latency, a dead CAN interface, a drive leaving
closed loop on its own): each asserts the safe state (every drive idle, commands and enable
refused with the reason), the reason on ``/diagnostics`` and in the log (``/rosout``), and
the recovery through ``~/clear_errors`` then ``~/enable`` once the fault is gone.
"""

import math

from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
import pytest
from rcl_interfaces.msg import Log
from test_actuator_node import _status, FAST, Rig

from cdsm_ros.actuation import ActuationConfig
from cdsm_ros.actuation.controller import RobotState
from cdsm_ros.actuation.errors import ConfigError
from cdsm_ros.actuation.motor_bus import MotorState
from cdsm_ros.actuation.protocols.odrive import AxisState, ODriveError
from cdsm_ros.actuation.safety import FaultKind, judge, OnFault

IDS = (1, 2, 3)
#: A silence passes the heartbeat and the encoder timeouts alike: either may fire first.
SILENCE = ('no heartbeat', 'no encoder frame')


def silence_of(node_id: int) -> tuple:
    """Return the reasons a silence of drive ``node_id`` may be named by."""
    return tuple(f'motor_{node_id} (node {node_id}): {w}' for w in SILENCE)


class SafetyRig(Rig):
    """A :class:`Rig` that also reads the node's log from ``/rosout``."""

    def __init__(self, ros, **params):
        super().__init__(ros, **params)
        self.logs = []
        self.probe.create_subscription(Log, '/rosout', self.logs.append, 100)
        ros.spin_until(lambda: self.cables, what='cable lengths')

    def state(self):
        return self.node.controller.status().state

    def assert_safe(self, why, idle=IDS):
        """Check the safe state; ``why``: a text of the reason, or a tuple of alternatives.

        Alternatives are for a fault that passes several timeouts at once (a silence stops
        heartbeats and encoder frames alike): whichever fired first names the reason.
        """
        ros = self.ros
        ros.spin_until(lambda: self.state() is RobotState.SAFE, what='the safe state')
        reason = self.node.controller.status().reason
        if isinstance(why, tuple):
            why = next((w for w in why if w in reason), why[0])
        assert why in reason, reason
        ros.spin_until(lambda: all(not self.sim.motor(n).closed_loop for n in idle),
                       what=f'drives {idle} idle')
        ros.spin_until(lambda: (s := _status(self, 'safety')) is not None
                       and s.level == DiagnosticStatus.ERROR and why in s.message,
                       what=f'/diagnostics naming {why!r}')
        ros.spin_until(lambda: any('robot made safe' in m.msg and why in m.msg
                                   for m in self.logs), what=f'a log line naming {why!r}')
        assert not self.node.enabled and self.node.target is None
        refused = self.node.refused_commands
        self.publish('motor_commands', [0.1, 0.1, 0.1])
        ros.spin_until(lambda: self.node.refused_commands == refused + 1, what='refusal')
        assert 'safe state' in self.node.last_refusal and why in self.node.last_refusal
        res = self.call('enable', True)
        assert not res.success and '~/clear_errors' in res.message
        res = self.call('zero')
        assert not res.success and 'safe state' in res.message
        return reason

    def recover(self):
        res = self.call('clear_errors')
        assert res.success, res.message
        res = self.call('enable', True)
        assert res.success, res.message
        assert all(self.sim.motor(n).closed_loop for n in IDS)
        self.publish('motor_commands', [0.5, 0.5, 0.5])
        self.wait_lengths([0.080] * 3, what='moving again after the recovery')


@pytest.fixture
def rig(ros):
    r = SafetyRig(ros)
    r.publish('motor_commands', [0.3, 0.3, 0.3])
    r.wait_lengths([0.082] * 3)
    return r


# --- the decision, without ROS ---------------------------------------------------------------


def _state(**kw):
    base = {'node_id': 1, 'position': 0.0, 'velocity': 0.0,
            'axis_state': AxisState.CLOSED_LOOP_CONTROL, 'enabled': True, 'stamp': 10.0,
            'position_stamp': 10.0, 'heartbeat_stamp': 10.0}
    return MotorState(**{**base, **kw})


@pytest.mark.parametrize('state, expect, kinds', [
    (_state(), True, []),
    (_state(axis_error=1, enabled=False, axis_state=1), True, [FaultKind.FAULTED]),
    (_state(heartbeat_stamp=9.0), True, [FaultKind.NO_HEARTBEAT]),
    (_state(position_stamp=9.0), True, [FaultKind.NO_ENCODER]),
    (_state(heartbeat_stamp=math.nan), True, [FaultKind.NO_HEARTBEAT]),
    (_state(enabled=False, axis_state=1), True, [FaultKind.WRONG_STATE]),
    (_state(), False, [FaultKind.WRONG_STATE]),
    (_state(enabled=False, axis_state=1), None, []),
])
def test_judge_names_each_doubt(state, expect, kinds):
    faults = judge([state], ['m'], now=10.2, heartbeat_timeout=0.5, encoder_timeout=0.5,
                   expect_closed_loop=expect)
    assert [f.kind for f in faults] == kinds


def test_a_faulted_drive_whose_heartbeats_stopped_is_still_in_doubt():
    # The defect: staleness judged on the age of any frame, so encoder frames alone kept a
    # drive whose error heartbeat never arrived "OK, closed loop".
    s = _state(heartbeat_stamp=9.0, position_stamp=10.19, stamp=10.19)
    faults = judge([s], ['m'], now=10.2, heartbeat_timeout=0.5, encoder_timeout=0.5,
                   expect_closed_loop=True)
    assert [f.kind for f in faults] == [FaultKind.NO_HEARTBEAT]
    assert 'no heartbeat for 1.2 s' in str(faults[0])


def test_config_refuses_timeouts_shorter_than_two_periods_and_unknown_on_fault():
    with pytest.raises(ConfigError, match=r'heartbeat_timeout = 0\.15 s is shorter than two '
                                          r'periods of actuation\.heartbeat_rate = 10\.0 Hz'):
        ActuationConfig(heartbeat_timeout=0.15)
    with pytest.raises(ConfigError, match=r"on_fault must be one of \['idle', 'hold'\], "
                                          r"got 'brake'"):
        ActuationConfig(on_fault='brake')
    assert ActuationConfig(on_fault='hold').on_fault == 'hold'


# --- one test per injected fault -------------------------------------------------------------


def test_axis_error_of_one_drive_makes_every_drive_idle(rig):
    rig.sim.raise_axis_error(2, ODriveError.DRV_FAULT)
    rig.assert_safe('motor_2 (node 2): axis error DRV_FAULT')
    assert _status(rig, 'motor_2').level == DiagnosticStatus.ERROR
    rig.recover()


def test_a_silent_drive_makes_every_drive_idle(rig):
    rig.sim.silence(3)
    rig.assert_safe(silence_of(3), idle=(1, 2))
    assert _status(rig, 'motor_3').level == DiagnosticStatus.STALE
    res = rig.call('clear_errors')
    assert res.success
    res = rig.call('enable', True)     # still silent: refused, with the reason
    assert not res.success and 'motor_3' in res.message
    rig.sim.silence(3, False)
    rig.recover()


def test_lost_heartbeats_only(rig):
    rig.sim.mute(1, heartbeats=True)
    reason = rig.assert_safe('motor_1 (node 1): no heartbeat')
    assert 'encoder' not in reason
    rig.sim.mute(1, heartbeats=False)
    rig.recover()


def test_lost_encoder_frames_only(rig):
    rig.sim.mute(2, encoders=True)
    reason = rig.assert_safe('motor_2 (node 2): no encoder frame')
    assert 'heartbeat' not in reason
    rig.sim.mute(2, encoders=False)
    rig.recover()


def test_a_fault_whose_heartbeat_never_arrives(rig):
    """Defect 1: the error latched while the heartbeats stopped; encoders keep coming."""
    rig.sim.mute(3, heartbeats=True)
    rig.sim.raise_axis_error(3, ODriveError.DRV_FAULT)
    rig.assert_safe('motor_3 (node 3): no heartbeat')
    assert 3 in rig.node.bus.stale()
    rig.ros.spin_for(0.2)
    rig.cables.clear()
    rig.ros.spin_for(0.3)
    assert rig.cables == []                # no cable lengths from a drive in doubt
    rig.sim.mute(3, heartbeats=False)
    rig.recover()


def test_ninety_percent_frame_drop(rig):
    rig.sim.drop_probability = 0.9
    rig.assert_safe(SILENCE)
    rig.sim.drop_probability = 0.0
    rig.recover()


def test_latency_of_0_6_s(rig):
    rig.sim.delay = 0.6
    rig.assert_safe(SILENCE)
    rig.call('clear_errors')
    res = rig.call('enable', True)         # the drives answer too late to be trusted
    assert not res.success
    rig.sim.delay = 0.0
    # Drained: every frame sent late is on the bus (a heartbeat from the safe state, still
    # IDLE, that came after the next ~/enable would make the robot safe again).
    rig.ros.spin_until(lambda: rig.sim.pending_frames == 0 and not rig.node.bus.stale(),
                       what='the late frames drained')
    rig.recover()


def test_a_drive_leaving_closed_loop_on_its_own(rig):
    rig.sim.disarm(1)
    rig.assert_safe('motor_1 (node 1): reports IDLE, commanded closed loop')


def test_a_dead_can_interface(rig):
    # The host's own interface fails every send and receive (bus-off, unplugged adapter).
    # The IDLE frames cannot reach the drives then: only their own CAN watchdog can stop them
    # (the README says so); the host still goes safe, refuses everything and says why.
    rig.node.bus.bus.shutdown()
    rig.assert_safe(SILENCE + ('CAN sends failing',), idle=())
    assert rig.node.bus.stats().send_failures > 0 or rig.node.bus.stats().receive_errors > 0


def test_enable_right_after_stop_is_refused(rig):
    assert rig.call('stop').success
    res = rig.call('enable', True)         # before any heartbeat shows the Estop
    assert not res.success and 'Estop requested' in res.message
    rig.ros.spin_until(lambda: all(rig.sim.motor(n).axis_error for n in IDS))
    rig.recover()


def test_enable_with_a_silent_drive_is_refused(ros):
    r = SafetyRig(ros, **{'actuation.enable_on_start': False})
    r.sim.silence(2)
    r.ros.spin_until(lambda: 2 in r.node.bus.stale(), what='drive 2 stale')
    res = r.call('enable', True)
    assert not res.success and any(w in res.message for w in silence_of(2)), res.message
    assert not any(r.sim.motor(n).closed_loop for n in IDS)


def test_hold_keeps_the_healthy_drives_where_they_are(ros):
    r = SafetyRig(ros, **{'actuation.on_fault': OnFault.HOLD.value})
    r.publish('motor_commands', [0.3, -0.2, 0.1])
    r.wait_lengths([0.082, 0.087, 0.084])
    r.sim.raise_axis_error(2)
    r.assert_safe('motor_2 (node 2): axis error DRV_FAULT', idle=(2,))
    assert r.sim.motor(1).closed_loop and r.sim.motor(3).closed_loop
    r.ros.spin_for(0.2)
    assert np.allclose(r.sim_positions()[[0, 2]], [0.3, 0.1], atol=1e-5)
    r.recover()


def test_use_sim_time_does_not_stop_the_control_loop(ros):
    r = SafetyRig(ros, use_sim_time=True)       # nothing publishes /clock
    assert r.node.get_parameter('use_sim_time').value
    r.motors.clear()
    r.publish('motor_commands', [0.5, 0.5, 0.5])
    r.wait_lengths([0.080] * 3, what='a command carried out under use_sim_time')
    r.ros.spin_until(lambda: len(r.motors) >= 20, what='motor_states under use_sim_time')
    r.sim.silence(1)
    r.assert_safe(silence_of(1), idle=(2, 3))


def test_the_trial_fails_when_a_drive_faults(ros):
    from test_trial_e2e import LONG, runner_for
    r = SafetyRig(ros, **FAST)
    runner = runner_for(ros, LONG)
    ros.spin_until(lambda: runner.state == 'playing' and runner.published, timeout=20.0,
                   what='playing')
    r.sim.raise_axis_error(1)
    ros.spin_until(lambda: runner.done, timeout=20.0, what='runner failed')
    assert not runner.ok and 'motor_1 (node 1): axis error DRV_FAULT' in runner.error


def test_the_safe_state_is_logged_once_under_the_node_name(rig):
    rig.sim.raise_axis_error(1)
    rig.assert_safe('motor_1 (node 1): axis error DRV_FAULT')
    rig.ros.spin_for(0.3)
    lines = [m for m in rig.logs if 'robot made safe' in m.msg]
    assert len(lines) == 1 and lines[0].name == 'actuator_node' and lines[0].level == Log.ERROR


def test_drives_idle_tells_whether_close_reached_every_drive(ros):
    ok = SafetyRig(ros)
    ok.node.close()
    assert ok.node.drives_idle and not any(ok.sim.motor(n).closed_loop for n in IDS)
    dead = SafetyRig(ros)
    dead.node.bus.bus.shutdown()          # IDLE cannot reach the drives any more
    dead.node.close()
    assert not dead.node.drives_idle
