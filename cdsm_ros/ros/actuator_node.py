"""The actuator node: motor angle or cable length commands in, measured cable lengths out.

Topics (relative names)
-----------------------
motor_commands : std_msgs/Float64MultiArray (sub)
    Target motor angles [rad], one per motor in ``actuation.motor_names`` order.
cable_length_commands : std_msgs/Float64MultiArray (sub)
    Target cable lengths [m], turned into motor angles through the spool mapping.
motor_states : sensor_msgs/JointState (pub)
    Measured position [rad] and velocity [rad/s] of every motor whose feedback is fresh
    (a stale motor is left out of the message, never reported with an old value).
cable_lengths : sensor_msgs/JointState (pub)
    Measured cable lengths [m] and rates [m/s], names ``robot.cable_names``; published only
    while every motor is fresh and none reports an error.
/diagnostics : diagnostic_msgs/DiagnosticArray (pub)

Services: ``~/enable`` (SetBool), ``~/stop`` (Trigger, Estop all), ``~/zero`` (Trigger: the
current positions become the zero angles, i.e. the current cables their rest lengths),
``~/clear_errors`` (Trigger).

Enabling (at start or through ``~/enable``) discards the previous target: the drives hold
where they are until the next command, as a ros2_control forward controller does on
activation. Commands arriving while the drives are disabled are refused.
"""

from __future__ import annotations

import math
import time
from typing import List, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger

from cdsm_ros import topics
from cdsm_ros.actuation.config import ActuationConfig
from cdsm_ros.actuation.errors import LimitError, MotorBusError
from cdsm_ros.ros.node_support import declare, spin_node
from cdsm_ros.ros.parameters import declare_actuation_parameters

DEFAULT_CABLE_NAMES = ['cable_1', 'cable_2', 'cable_3']

# Numeric parameters with a scalar range enforced by rcl (inclusive).


class ActuatorNode(Node):
    """Motors on CAN behind ROS topics and services (see the module docstring).

    Parameters
    ----------
    node_name : str
        ROS node name.
    **kwargs
        Passed to ``rclpy.node.Node`` (``context=``, ``parameter_overrides=``, ...).

    Raises
    ------
    ConfigError, BusLoadError (ValueError)
        Invalid parameters or a bus load above ``actuation.max_bus_load``.
    MotorBusError (RuntimeError)
        The CAN interface cannot be opened.
    """

    def __init__(self, node_name: str = 'actuator_node', **kwargs):
        super().__init__(node_name, **kwargs)
        self._stack = None
        try:
            self._setup()
        except Exception:
            self.destroy_node()  # nothing half-open stays behind a failed start
            raise

    def _setup(self) -> None:
        params = declare_actuation_parameters(self)
        self.cable_names = list(declare(
            self, 'robot.cable_names', DEFAULT_CABLE_NAMES,
            'cable names in sensor_msgs/JointState, one per motor, same order', read_only=True))
        self.config = ActuationConfig.from_params(params)
        if len(self.cable_names) != self.config.n_motors:
            raise ValueError(f'robot.cable_names has {len(self.cable_names)} names for '
                             f'{self.config.n_motors} motors (one cable per motor)')
        self.motor_names = list(self.config.motor_names)
        self._stack = self.config.build()
        self.bus = self._stack.bus
        self.simulator = self._stack.simulator
        self.spool = self._stack.spool
        self._enabled = self.config.enable_on_start
        self._target: Optional[np.ndarray] = None
        self.refused_commands = 0
        self.last_refusal = ''
        self._was_unhealthy = False

        # Commands in a group of their own: in the control timer's group a slow 100 Hz
        # timer on a loaded multi-threaded executor could starve them. They only replace
        # the target array (one reference assignment), which the timer reads.
        commands = MutuallyExclusiveCallbackGroup()
        self.create_subscription(Float64MultiArray, topics.MOTOR_COMMANDS,
                                 self._on_motor_command, 10, callback_group=commands)
        self.create_subscription(Float64MultiArray, topics.CABLE_LENGTH_COMMANDS,
                                 self._on_length_command, 10, callback_group=commands)
        self._motor_pub = self.create_publisher(JointState, topics.MOTOR_STATES, 10)
        self._cable_pub = self.create_publisher(JointState, topics.CABLE_LENGTHS, 10)
        self._diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        self.create_service(SetBool, '~/enable', self._on_enable)
        self.create_service(Trigger, '~/stop', self._on_stop)
        self.create_service(Trigger, '~/zero', self._on_zero)
        self.create_service(Trigger, '~/clear_errors', self._on_clear_errors)
        self._control_timer = self.create_timer(1.0 / self.config.control_rate, self._on_control)
        self._diag_timer = self.create_timer(self.config.diagnostics_period, self._on_diagnostics)
        self.get_logger().info(
            f'{self.config.n_motors} motors on {self.config.interface}:{self.config.channel} '
            f'({"simulated in this node" if self.simulator else "drives on the bus"}, '
            f'{"enabled" if self._enabled else "disabled until ~/enable"}), bus load '
            f'{self._stack.load.summary()}')

    # --- state -----------------------------------------------------------------------------

    @property
    def enabled(self) -> bool:
        """True while the node commands closed loop and streams setpoints."""
        return self._enabled

    @property
    def target(self) -> Optional[np.ndarray]:
        """Last valid target motor angles [rad], shape (n_motors,), or None (hold)."""
        return None if self._target is None else self._target.copy()

    def _health(self, states=None, now: Optional[float] = None):
        """Return the names of the stale and of the faulted motors (of ``states``, at ``now``).

        Without arguments: a fresh snapshot of the bus, now.
        """
        now = time.monotonic() if now is None else now
        states = self.bus.states() if states is None else states
        stale, faulted = [], []
        for name, s in zip(self.motor_names, states):
            if s.is_stale(self.bus.feedback_timeout, now):
                stale.append(name)
            elif s.faulted:
                faulted.append(name)
        return stale, faulted

    # --- commands --------------------------------------------------------------------------

    def _refuse(self, topic: str, reason: str) -> None:
        self.refused_commands += 1
        self.last_refusal = f'{topic}: command refused ({reason}); keeping the last valid target'
        self.get_logger().warning(self.last_refusal, throttle_duration_sec=1.0)

    def _accept(self, topic: str, msg: Float64MultiArray, to_angles) -> None:
        if not self._enabled:
            self._refuse(topic, 'drives are disabled: call ~/enable first')
            return
        values = np.asarray(msg.data, dtype=float)
        if values.shape != (self.config.n_motors,):
            self._refuse(topic, f'expected {self.config.n_motors} values, got {values.size}')
            return
        try:
            target = to_angles(values)
        except LimitError as exc:
            self._refuse(topic, str(exc))
            return
        # Only the control timer sends: setpoints go out at control_rate whatever the topic
        # rate, so the bus load stays what check_bus_load budgeted.
        self._target = np.array(target, dtype=float)

    def _on_motor_command(self, msg: Float64MultiArray) -> None:
        self._accept(topics.MOTOR_COMMANDS, msg, self.spool.check_angles)

    def _on_length_command(self, msg: Float64MultiArray) -> None:
        self._accept(topics.CABLE_LENGTH_COMMANDS, msg, self.spool.check_lengths)

    def _send_target(self) -> None:
        if self._enabled and self._target is not None and not self.bus.closed:
            self.bus.set_positions(self._target)

    # --- timers ----------------------------------------------------------------------------

    def _on_control(self) -> None:
        if self.bus.closed:
            return
        self._send_target()
        self._publish_states()

    def _publish_states(self) -> None:
        now = time.monotonic()
        states = self.bus.states()
        fresh = [i for i, s in enumerate(states)
                 if not s.is_stale(self.bus.feedback_timeout, now)]
        stamp = self.get_clock().now().to_msg()
        if fresh:
            msg = JointState()
            msg.header.stamp = stamp
            msg.name = [self.motor_names[i] for i in fresh]
            msg.position = [float(states[i].position) for i in fresh]
            msg.velocity = [float(states[i].velocity) for i in fresh]
            self._motor_pub.publish(msg)
        # The same snapshot as motor_states: cable lengths come from states judged healthy.
        stale, faulted = self._health(states, now)
        if stale or faulted:
            self._was_unhealthy = True
            self.get_logger().warning(
                f'no cable lengths published: stale motors {stale}, faulted motors {faulted}',
                throttle_duration_sec=1.0)
            return
        if self._was_unhealthy:
            self._was_unhealthy = False
            self.get_logger().info('all motors fresh and without errors: cable lengths resumed')
        pos = np.array([s.position for s in states])
        vel = np.array([s.velocity for s in states])
        msg = JointState()
        msg.header.stamp = stamp
        msg.name = list(self.cable_names)
        msg.position = self.spool.angles_to_lengths(pos).tolist()
        msg.velocity = self.spool.velocities_to_length_rates(vel).tolist()
        self._cable_pub.publish(msg)

    def _on_diagnostics(self) -> None:
        if self.bus.closed:
            return
        now = time.monotonic()
        proto = self.bus.protocol
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        prefix = f'{self.get_name()}: '
        for name, s in zip(self.motor_names, self.bus.states()):
            age = s.age(now)
            status = DiagnosticStatus(name=prefix + name, hardware_id=f'can node {s.node_id}')
            if s.is_stale(self.bus.feedback_timeout, now):
                status.level = DiagnosticStatus.STALE
                status.message = 'no feedback' if math.isinf(age) else f'silent for {age:.2f} s'
            elif s.faulted:
                status.level = DiagnosticStatus.ERROR
                status.message = f'axis error {proto.describe_error(s.axis_error)}'
            elif self._enabled and not s.enabled:
                status.level = DiagnosticStatus.WARN
                status.message = f'not in closed loop ({proto.describe_state(s.axis_state)})'
            else:
                status.level = DiagnosticStatus.OK
                status.message = 'closed loop' if s.enabled else 'idle'
            status.values = [
                KeyValue(key='node_id', value=str(s.node_id)),
                KeyValue(key='axis_state', value=proto.describe_state(s.axis_state)),
                KeyValue(key='axis_error', value=f'0x{s.axis_error:08X}'),
                KeyValue(key='feedback_age_s', value=f'{age:.4f}'),
                KeyValue(key='position_rad', value=f'{s.position:.6f}'),
            ]
            array.status.append(status)
        stats = self.bus.stats()
        load = self._stack.load
        bus = DiagnosticStatus(name=prefix + 'can bus',
                               hardware_id=f'{self.config.interface}:{self.config.channel}')
        bad = stats.send_failures or stats.receive_errors
        bus.level = DiagnosticStatus.WARN if bad else DiagnosticStatus.OK
        bus.message = (f'{stats.send_failures} send failures, {stats.receive_errors} receive '
                       'errors' if bad else 'ok')
        bus.values = [
            KeyValue(key='load_fraction', value=f'{load.fraction:.4f}'),
            KeyValue(key='bitrate', value=str(self.config.bitrate)),
            KeyValue(key='send_failures', value=str(stats.send_failures)),
            KeyValue(key='unknown_frames', value=str(stats.unknown_frames)),
            KeyValue(key='bad_frames', value=str(stats.bad_frames)),
            KeyValue(key='receive_errors', value=str(stats.receive_errors)),
            KeyValue(key='rx_frames', value=str(stats.rx_frames)),
            KeyValue(key='tx_frames', value=str(stats.tx_frames)),
            KeyValue(key='refused_commands', value=str(self.refused_commands)),
            KeyValue(key='enabled', value=str(self._enabled).lower()),
        ]
        array.status.append(bus)
        self._diag_pub.publish(array)

    # --- services --------------------------------------------------------------------------

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response):
        try:
            if request.data:
                faulted = self.bus.faulted()
                if faulted:
                    response.success = False
                    response.message = (f'motors with node ids {faulted} report errors: call '
                                        '~/clear_errors first')
                    return response
                self._target = None  # hold where the drives are: no jump on enable
                failures = self._stack.enable()
                self._enabled = True
            else:
                self._enabled = False
                self._target = None
                failures = self.bus.disable()
        except MotorBusError as exc:
            response.success, response.message = False, str(exc)
            return response
        response.success = failures == 0
        response.message = (('closed loop' if request.data else 'idle')
                            + (f' ({failures} frames not sent)' if failures else ''))
        return response

    def _trigger(self, response: Trigger.Response, failures: int, what: str):
        response.success = failures == 0
        response.message = what + (f' ({failures} frames not sent)' if failures else '')
        return response

    def _on_stop(self, request: Trigger.Request, response: Trigger.Response):
        self._enabled = False
        self._target = None
        try:
            failures = self.bus.estop()
        except MotorBusError as exc:
            response.success, response.message = False, str(exc)
            return response
        self.get_logger().warning('Estop sent to every motor')
        return self._trigger(response, failures, 'Estop sent to every motor')

    def _on_zero(self, request: Trigger.Request, response: Trigger.Response):
        stale, _ = self._health()
        if stale:
            response.success = False
            response.message = f'cannot zero: no fresh position from {stale}'
            return response
        positions, _ = self.bus.positions()
        try:
            spool = self.spool.rezeroed(positions)
        except LimitError as exc:        # e.g. a non-finite position: nothing changes
            response.success, response.message = False, f'cannot zero: {exc}'
            return response
        self.spool = self._stack.spool = spool
        response.success = True
        response.message = ('zero angles set to ' + ', '.join(
            f'{n}={p:.6f} rad' for n, p in zip(self.motor_names, positions))
            + '; the current cable lengths are the rest lengths')
        self.get_logger().info(response.message)
        return response

    def _on_clear_errors(self, request: Trigger.Request, response: Trigger.Response):
        try:
            failures = self.bus.clear_errors()
        except MotorBusError as exc:
            response.success, response.message = False, str(exc)
            return response
        return self._trigger(response, failures, 'errors cleared (drives stay idle until '
                             '~/enable)')

    # --- lifetime --------------------------------------------------------------------------

    def close(self) -> None:
        """Stop the timers, make the motors idle and stop the simulator (idempotent)."""
        for timer in (getattr(self, '_control_timer', None), getattr(self, '_diag_timer', None)):
            if timer is not None:
                timer.cancel()
        if self._stack is not None:
            self._stack.close()

    def destroy_node(self):
        """Motors idle through the driver, then the ROS node goes."""
        self.close()
        return super().destroy_node()


def main(args: Optional[List[str]] = None) -> int:
    """Run the actuator node (``ros2 run cdsm_ros actuator_node``)."""
    return spin_node(ActuatorNode, args=args)


if __name__ == '__main__':
    raise SystemExit(main())
