"""The actuator as a managed (lifecycle) node: every transition, through its ROS services.

The drives are a :class:`~cdsm_ros.actuation.odrive_sim.ODriveSimulator` of the test's own, on a
virtual channel of its own (``actuation.simulate: false``, as under bringup): they outlive
the node's bus, so what each transition leaves them in can be seen. The transitions go
through the node's ``~/change_state`` service, as ``ros2 lifecycle set`` sends them.
"""

import uuid

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition, TransitionEvent
from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState
import numpy as np
import pytest
from rcl_interfaces.msg import Log
from ros_harness import overrides
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger
from test_actuator_node import FAST as _FAST

from cdsm_ros.actuation import ODriveSimulator
from cdsm_ros.actuation.protocols.odrive import AxisState
from cdsm_ros.actuator_status import LifecycleState, parse_statuses
from cdsm_ros.ros.actuator_node import ActuatorNode

IDS = (1, 2, 3)

# No test here is about a silence: timeouts well above a scheduling stall of a loaded
# 2-core machine (0.56 s was seen), so that a stall does not latch the safe state mid-test.
FAST = {**_FAST, 'actuation.feedback_timeout': 2.0, 'actuation.heartbeat_timeout': 2.0}


class Managed:
    """An actuator node (autostart off unless given) on drives of the test's own."""

    def __init__(self, ros, **params):
        self.ros = ros
        self.channel = f'lifecycle-{uuid.uuid4().hex}'
        self.sim = ODriveSimulator(IDS, channel=self.channel, interface='virtual',
                                   encoder_rate=FAST['actuation.encoder_rate'],
                                   heartbeat_rate=FAST['actuation.heartbeat_rate'])
        values = {'actuation.channel': self.channel, 'actuation.simulate': False,
                  'autostart': False, **FAST, **params}
        self.node = ros.add(ActuatorNode(context=ros.context,
                                         parameter_overrides=overrides(values)))
        self.fqn = self.node.get_fully_qualified_name()
        self.probe = ros.node('lifecycle_probe')
        self.diags, self.motors, self.cables, self.logs, self.events = [], [], [], [], []
        for msg_type, topic, store in (
                (DiagnosticArray, '/diagnostics', self.diags),
                (JointState, 'motor_states', self.motors),
                (JointState, 'cable_lengths', self.cables),
                (Log, '/rosout', self.logs),
                (TransitionEvent, f'{self.fqn}/transition_event', self.events)):
            self.probe.create_subscription(msg_type, topic, store.append, 100)
        self.commands = self.probe.create_publisher(Float64MultiArray, 'motor_commands', 10)
        self.clients = {
            'change_state': self.probe.create_client(ChangeState, f'{self.fqn}/change_state'),
            'get_state': self.probe.create_client(GetState, f'{self.fqn}/get_state'),
            'transitions': self.probe.create_client(GetAvailableTransitions,
                                                    f'{self.fqn}/get_available_transitions'),
            'enable': self.probe.create_client(SetBool, f'{self.fqn}/enable'),
            'stop': self.probe.create_client(Trigger, f'{self.fqn}/stop'),
        }
        ros.spin_until(lambda: self.commands.get_subscription_count(), what='subscribed')

    def close(self):
        self.sim.close()

    def change(self, label: str) -> bool:
        """Ask for a transition by its label (``ros2 lifecycle set``); return its success."""
        req = ChangeState.Request(transition=Transition(label=label))
        return self.ros.call(self.clients['change_state'], req).success

    def state(self) -> str:
        return self.ros.call(self.clients['get_state'], GetState.Request()).current_state.label

    def transitions(self):
        res = self.ros.call(self.clients['transitions'], GetAvailableTransitions.Request())
        return {t.transition.label for t in res.available_transitions}

    def enable(self, on: bool = True):
        return self.ros.call(self.clients['enable'], SetBool.Request(data=on))

    def command(self, angles):
        self.commands.publish(Float64MultiArray(data=[float(a) for a in angles]))

    def closed_loop(self):
        return [self.sim.motor(n).closed_loop for n in IDS]

    def wait_drives(self, closed_loop: bool, what: str):
        self.ros.spin_until(lambda: all(c == closed_loop for c in self.closed_loop()),
                            what=what)

    def latest(self):
        """Return the actuator's statuses of the last /diagnostics message (None: none)."""
        return parse_statuses(self.diags[-1].status, self.fqn) if self.diags else None

    def lifecycle_diag(self, state: LifecycleState):
        """Wait for a /diagnostics message whose lifecycle status says ``state``; return it."""
        def seen():
            parsed = self.latest()
            return parsed if parsed and parsed.lifecycle and \
                parsed.lifecycle.state is state else None
        return self.ros.spin_until(seen, what=f'/diagnostics saying {state}')


@pytest.fixture
def managed(ros):
    m = Managed(ros)
    yield m
    m.close()


def test_created_unconfigured_opens_nothing_and_says_why(managed):
    m = managed
    assert m.state() == 'unconfigured' and m.node.lifecycle_state is LifecycleState.UNCONFIGURED
    assert m.node.bus is None and m.node.controller is None and m.node.drives_idle
    assert {'configure', 'shutdown'} <= m.transitions()
    parsed = m.lifecycle_diag(LifecycleState.UNCONFIGURED)
    assert parsed.motors == () and parsed.bus is None and parsed.safety is None
    assert 'ros2 lifecycle set /actuator_node configure' in parsed.lifecycle.message
    res = m.enable()
    assert not res.success and 'unconfigured, not active' in res.message
    res = m.ros.call(m.clients['stop'], Trigger.Request())
    assert not res.success and 'CAN bus is closed' in res.message
    m.command([0.1, 0.1, 0.1])
    m.ros.spin_until(lambda: m.node.refused_commands == 1, what='the refusal')
    assert 'not active (lifecycle)' in m.node.last_refusal
    assert not any(m.closed_loop())


def test_every_transition_unconfigured_inactive_active_inactive_active_shutdown(managed):
    m = managed
    assert m.change('configure') and m.state() == 'inactive'
    assert m.node.bus is not None and not m.node.bus.closed
    # Inactive: bus open, drives idle, diagnostics per motor, no state topics, commands refused.
    parsed = m.lifecycle_diag(LifecycleState.INACTIVE)
    assert [s.name for s in parsed.motors] == ['motor_1', 'motor_2', 'motor_3']
    assert parsed.bus.enabled is False and 'activate' in parsed.lifecycle.message
    assert not any(m.closed_loop())
    res = m.enable()
    assert not res.success and 'inactive, not active' in res.message
    m.ros.spin_for(0.3)
    assert m.motors == [] and m.cables == []
    assert m.change('activate') and m.state() == 'active'
    m.wait_drives(True, 'enable_on_start: activate enables')
    m.ros.spin_until(lambda: m.cables and m.motors, what='the state topics while active')
    assert m.lifecycle_diag(LifecycleState.ACTIVE).lifecycle.message == 'active'
    m.ros.spin_until(lambda: m.latest().bus and m.latest().bus.enabled,
                     what='/diagnostics: enabled')
    m.command([0.5, 0.5, 0.5])
    m.ros.spin_until(lambda: m.cables and np.allclose(m.cables[-1].position, 0.080, atol=1e-6),
                     what='a command carried out')
    assert m.change('deactivate') and m.state() == 'inactive'
    m.wait_drives(False, 'deactivate idles the drives')
    refused = m.node.refused_commands
    m.command([0.0, 0.0, 0.0])
    m.ros.spin_until(lambda: m.node.refused_commands == refused + 1, what='refused inactive')
    assert m.change('activate')
    m.wait_drives(True, 'activated again')
    assert m.change('shutdown') and m.state() == 'finalized'
    m.wait_drives(False, 'shutdown leaves the drives idle')
    assert m.node.bus.closed and m.node.drives_idle
    labels = [e.goal_state.label for e in m.events]
    assert labels == ['configuring', 'inactive', 'activating', 'active', 'deactivating',
                      'inactive', 'activating', 'active', 'shuttingdown', 'finalized']


def test_cleanup_closes_the_bus_and_a_new_configure_keeps_the_zero(managed):
    m = managed
    assert m.change('configure') and m.change('activate')
    m.wait_drives(True, 'active')
    m.command([0.5, -0.5, 0.25])
    m.ros.spin_until(lambda: np.allclose(m.sim.positions(), [0.5, -0.5, 0.25], atol=1e-5),
                     what='the motors at the command')
    m.ros.spin_until(lambda: m.motors and np.allclose(m.motors[-1].position,
                                                      [0.5, -0.5, 0.25], atol=1e-5),
                     what='the positions measured')
    zero = m.ros.call(m.probe.create_client(Trigger, f'{m.fqn}/zero'), Trigger.Request())
    assert zero.success, zero.message
    assert m.change('deactivate') and m.change('cleanup') and m.state() == 'unconfigured'
    assert m.node.bus.closed and m.node.drives_idle and not any(m.closed_loop())
    m.lifecycle_diag(LifecycleState.UNCONFIGURED)
    old = m.node.bus
    assert m.change('configure') and m.change('activate')      # a new stack, a new bus
    assert m.node.bus is not old and not m.node.bus.closed
    assert np.allclose(m.node.spool.zero_angle, [0.5, -0.5, 0.25], atol=1e-5)
    m.wait_drives(True, 'active again after cleanup')


@pytest.mark.parametrize('steps', [[], ['configure'], ['configure', 'activate']],
                         ids=['unconfigured', 'inactive', 'active'])
def test_shutdown_from_each_state_leaves_the_drives_idle(managed, steps):
    m = managed
    assert all(m.change(s) for s in steps)
    if steps[-1:] == ['activate']:
        m.wait_drives(True, 'active')
    assert m.change('shutdown') and m.state() == 'finalized'
    m.wait_drives(False, f'idle after shutdown from {steps}')
    assert m.node.drives_idle
    assert 'shut down, drives idle' in m.lifecycle_diag(LifecycleState.FINALIZED).lifecycle.message


def test_a_bus_load_over_budget_fails_configure_with_the_reason(ros):
    m = Managed(ros, **{'actuation.bitrate': 125000, 'actuation.control_rate': 500.0})
    try:
        assert not m.change('configure')
        assert m.state() == 'unconfigured' and m.node.bus is None
        m.ros.spin_until(lambda: any('configure failed, still unconfigured' in g.msg
                                     and '% of 125000 bit/s' in g.msg for g in m.logs),
                         what='the reason on /rosout')
        assert not any(m.closed_loop())
    finally:
        m.close()


def test_a_bus_that_fails_under_the_node_goes_through_error_processing(managed):
    m = managed
    assert m.change('configure') and m.change('activate')
    m.wait_drives(True, 'active')
    m.node.bus.close()                   # the motor bus fails (it sends IDLE as it closes)
    assert not m.change('deactivate')    # the idle frames cannot go out: an error
    assert m.state() == 'unconfigured'   # on_error closed the rest
    m.ros.spin_until(lambda: any('error processing' in g.msg for g in m.logs),
                     what='error processing logged')
    m.wait_drives(False, 'drives idle after the error')
    assert m.change('configure') and m.change('activate')        # and it can start again
    m.wait_drives(True, 'active after the error')


def test_autostart_is_the_default_and_read_only(ros):
    channel = f'lifecycle-{uuid.uuid4().hex}'
    node = ros.add(ActuatorNode(context=ros.context, parameter_overrides=overrides(
        {'actuation.channel': channel, **FAST})))
    assert node.lifecycle_state is LifecycleState.ACTIVE and node.enabled
    desc = node.describe_parameter('autostart')
    assert desc.read_only and 'ros2 lifecycle set' in desc.description
    probe = ros.node('autostart_probe')
    got = ros.call(probe.create_client(GetState, '/actuator_node/get_state'), GetState.Request())
    assert got.current_state.label == 'active'
    ros.spin_until(lambda: all(node.simulator.motor(n).axis_state ==
                               AxisState.CLOSED_LOOP_CONTROL for n in IDS))
