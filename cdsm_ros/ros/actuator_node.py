"""The actuator node: motor angle or cable length commands in, measured cable lengths out.

Topics (relative names)
-----------------------
motor_commands : std_msgs/Float64MultiArray (sub)
    Target motor angles [rad], one per motor in ``actuation.motor_names`` order.
cable_length_commands : std_msgs/Float64MultiArray (sub)
    Target cable lengths [m], turned into motor angles through the spool mapping.
motor_states : sensor_msgs/JointState (pub)
    Measured position [rad] and velocity [rad/s] of every motor whose encoder feedback is
    fresh (a stale motor is left out of the message, never reported with an old value).
cable_lengths : sensor_msgs/JointState (pub)
    Measured cable lengths [m] and rates [m/s], names ``robot.cable_names``; published only
    while every drive is fresh (heartbeat and encoder) and none reports an error.
/diagnostics : diagnostic_msgs/DiagnosticArray (pub)
    Per motor, the CAN bus, and the robot's safety state (published at once on a change).

Services: ``~/enable`` (SetBool), ``~/stop`` (Trigger, Estop all), ``~/zero`` (Trigger: the
current positions become the zero angles, i.e. the current cables their rest lengths; the
limits do not move), ``~/clear_errors`` (Trigger).

The control loop and the safety policy run in the library
(:class:`~cdsm_ros.actuation.controller.MotorController`) on a thread of their own, on the
steady clock: a busy executor or ``use_sim_time`` cannot stop them. Any drive that faults,
goes silent (heartbeat or encoder frames, judged separately) or reports a state other than
the commanded one puts the whole robot in its safe state (``actuation.on_fault``), refuses
commands with the reason, and stays there until ``~/clear_errors`` then ``~/enable``.
Enabling discards the previous target: the drives hold where they are until the next
command, as a ros2_control forward controller does on activation.
"""

from __future__ import annotations

import math
import threading
from typing import Callable, List, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger

from cdsm_ros import topics
from cdsm_ros.actuation.config import ActuationConfig
from cdsm_ros.actuation.controller import CommandRefused, ControllerStatus, RobotState
from cdsm_ros.actuation.errors import LimitError, MotorBusError
from cdsm_ros.actuation.safety import DriveFault, FaultKind
from cdsm_ros.params import ACTUATION, ROBOT
from cdsm_ros.ros.node_support import forward_logging, spec_parameter_docs
from cdsm_ros.ros.parameters import declare_spec
from cdsm_ros.ros.runtime import run

DEFAULT_CABLE_NAMES = ROBOT['robot.cable_names'].value
#: The actuation parameters read-only on this node: all but zero_angle, which ~/zero stores.
_FIXED = [name for name in ACTUATION if name != 'actuation.zero_angle']

#: The safety policy in one line, for /diagnostics and the log.
POLICY = ('any drive faulted, silent (no heartbeat within heartbeat_timeout or no encoder '
          'frame within feedback_timeout) or in a state other than commanded makes the whole '
          'robot safe; recovery: ~/clear_errors, then ~/enable')

#: Doubts that make a measured position unusable (a drive in the wrong state still measures).
_NO_MEASUREMENT = (FaultKind.FAULTED, FaultKind.NO_HEARTBEAT, FaultKind.NO_ENCODER)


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
        # zero_angle is writable only for the node itself: ~/zero stores the new zero there,
        # so that `ros2 param get/dump` show (and save) the calibration in use.
        params = declare_spec(self, ACTUATION, _FIXED)
        params.update(declare_spec(self, ACTUATION, ['actuation.zero_angle'], read_only=False))
        self._storing_zero = False
        self.add_on_set_parameters_callback(self._guard_zero_angle)
        self.cable_names = list(declare_spec(self, ROBOT, ['robot.cable_names'],
                                             read_only=True)['robot.cable_names'])
        self.config = ActuationConfig.from_params(params)
        if len(self.cable_names) != self.config.n_motors:
            raise ValueError(f'robot.cable_names has {len(self.cable_names)} names for '
                             f'{self.config.n_motors} motors (one cable per motor)')
        self.motor_names = list(self.config.motor_names)
        self.refused_commands = 0
        self.accepted_commands = 0
        self.last_refusal = ''
        self._was_unhealthy = False
        # Set by the control thread on a change of the robot state; the state timer (in the
        # executor) then publishes /diagnostics at once.
        self._state_changed = threading.Event()
        # The library logs with `logging`: its lines (the safe state and its reason, send
        # failures) go to this node's ROS logger, so /rosout and the console show them once,
        # under this node's name.
        self._log_bridge = forward_logging('cdsm_ros.actuation', self.get_logger())
        self._stack = self.config.build(on_change=self._on_robot_state)
        self.bus = self._stack.bus
        self.simulator = self._stack.simulator
        self.controller = self._stack.controller

        # Commands in a group of their own: in the state timer's group a busy executor could
        # starve them. They only replace the controller's target (under its lock).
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
        # The steady clock: drives do not run on simulated time, so use_sim_time (allowed,
        # for the stamps) must not stop the state topics or /diagnostics.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._state_timer = self.create_timer(1.0 / self.config.control_rate,
                                              self._on_state_timer, clock=steady)
        self._diag_timer = self.create_timer(self.config.diagnostics_period,
                                             self._on_diagnostics, clock=steady)
        status = self.controller.status()
        self.get_logger().info(
            f'{self.config.n_motors} motors on {self.config.interface}:{self.config.channel} '
            f'({"simulated in this node" if self.simulator else "drives on the bus"}, '
            f'{self._describe(status)}), bus load {self._stack.load.summary()}; '
            f'on fault: {self.config.on_fault}')
        if self.get_parameter('use_sim_time').value:
            self.get_logger().info('use_sim_time: stamps follow /clock; the control loop and '
                                   'the state topics run on the steady clock')

    # --- state -----------------------------------------------------------------------------

    @property
    def enabled(self) -> bool:
        """True while the robot accepts commands (closed loop confirmed, not safe)."""
        return self.controller.status().enabled

    @property
    def target(self) -> Optional[np.ndarray]:
        """Last valid target motor angles [rad], shape (n_motors,), or None (hold)."""
        return self.controller.target

    @property
    def spool(self):
        """The active spool mapping (``~/zero`` replaces it)."""
        return self.controller.spool

    @staticmethod
    def _describe(status: ControllerStatus) -> str:
        if status.state is RobotState.SAFE:
            return f'SAFE STATE: {status.reason}'
        return 'enabled' if status.enabled else 'disabled until ~/enable'

    def _on_robot_state(self, status: ControllerStatus) -> None:
        # Runs in the control thread or a service callback (the controller logs the safe
        # state itself): wake the diagnostics.
        self._state_changed.set()

    # --- commands --------------------------------------------------------------------------

    def _refuse(self, topic: str, reason: str) -> None:
        self.refused_commands += 1
        self.last_refusal = f'{topic}: command refused ({reason}); keeping the last valid target'
        self.get_logger().warning(self.last_refusal, throttle_duration_sec=1.0)

    def _accept(self, topic: str, msg: Float64MultiArray, command: Callable) -> None:
        try:
            # Only the control loop sends: setpoints go out at control_rate whatever the
            # topic rate, so the bus load stays what check_bus_load budgeted.
            command(np.asarray(msg.data, dtype=float))
        except (CommandRefused, LimitError) as exc:
            self._refuse(topic, str(exc))
        else:
            self.accepted_commands += 1

    def _on_motor_command(self, msg: Float64MultiArray) -> None:
        self._accept(topics.MOTOR_COMMANDS, msg, self.controller.command_angles)

    def _on_length_command(self, msg: Float64MultiArray) -> None:
        self._accept(topics.CABLE_LENGTH_COMMANDS, msg, self.controller.command_lengths)

    # --- timers ----------------------------------------------------------------------------

    def _on_state_timer(self) -> None:
        if self.bus.closed:
            return
        self._publish_states()
        if self._state_changed.is_set():
            self._state_changed.clear()
            self._on_diagnostics()

    def _snapshot(self) -> Tuple[list, float, List[DriveFault]]:
        now = self.bus.clock()
        states = self.bus.states()
        return states, now, self.controller.doubts(states, now)

    def _publish_states(self) -> None:
        states, now, faults = self._snapshot()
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
        doubts = [f for f in faults if f.kind in _NO_MEASUREMENT]
        if doubts:
            if not self._was_unhealthy:
                self.get_logger().warning('no cable lengths published: '
                                          + '; '.join(str(f) for f in doubts))
            self._was_unhealthy = True
            return
        if self._was_unhealthy:
            self._was_unhealthy = False
            self.get_logger().info('all motors fresh and without errors: cable lengths resumed')
        spool = self.controller.spool
        msg = JointState()
        msg.header.stamp = stamp
        msg.name = list(self.cable_names)
        msg.position = spool.angles_to_lengths([s.position for s in states]).tolist()
        msg.velocity = spool.velocities_to_length_rates([s.velocity for s in states]).tolist()
        self._cable_pub.publish(msg)

    def _on_diagnostics(self) -> None:
        if self.bus.closed:
            return
        states, now, faults = self._snapshot()
        status = self.controller.status()
        proto = self.bus.protocol
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        # The fully qualified name: two arms in two namespaces must not collide here.
        prefix = f'{self.get_fully_qualified_name()}: '
        for name, s in zip(self.motor_names, states):
            mine = [f for f in faults if f.node_id == s.node_id]
            mine += [f for f in status.faults if f.node_id == s.node_id
                     and f.kind is FaultKind.WRONG_STATE]
            diag = DiagnosticStatus(name=prefix + name, hardware_id=f'can node {s.node_id}')
            if any(f.kind in (FaultKind.NO_HEARTBEAT, FaultKind.NO_ENCODER) for f in mine):
                diag.level = DiagnosticStatus.STALE
            elif mine:
                diag.level = DiagnosticStatus.ERROR
            else:
                diag.level = DiagnosticStatus.OK
            diag.message = '; '.join(f.detail for f in mine) or (
                'closed loop' if s.enabled else 'idle')
            diag.values = [
                KeyValue(key='node_id', value=str(s.node_id)),
                KeyValue(key='axis_state', value=proto.describe_state(s.axis_state)),
                KeyValue(key='axis_error', value=f'0x{s.axis_error:08X}'),
                KeyValue(key='feedback_age_s', value=_age(s.age(now))),
                KeyValue(key='heartbeat_age_s', value=_age(s.heartbeat_age(now))),
                KeyValue(key='encoder_age_s', value=_age(s.encoder_age(now))),
                KeyValue(key='position_rad', value=f'{s.position:.6f}'),
            ]
            array.status.append(diag)
        # Safety first: a reader of the bus status (the trial runner) then knows the reason.
        array.status.append(self._safety_status(prefix, status))
        array.status.append(self._bus_status(prefix, status))
        self._diag_pub.publish(array)

    def _bus_status(self, prefix: str, status: ControllerStatus) -> DiagnosticStatus:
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
            KeyValue(key='enabled', value=str(status.enabled).lower()),
        ]
        return bus

    def _safety_status(self, prefix: str, status: ControllerStatus) -> DiagnosticStatus:
        safety = DiagnosticStatus(name=prefix + 'safety', hardware_id='robot')
        safety.level = (DiagnosticStatus.ERROR if status.state is RobotState.SAFE
                        else DiagnosticStatus.OK)
        safety.message = self._describe(status)
        periods = self.controller.period_stats()
        safety.values = [
            KeyValue(key='state', value=status.state.value),
            KeyValue(key='reason', value=status.reason),
            KeyValue(key='on_fault', value=self.config.on_fault),
            KeyValue(key='policy', value=POLICY),
            KeyValue(key='control_period_p50_s', value=f'{periods["p50"]:.6f}'),
            KeyValue(key='control_period_p99_s', value=f'{periods["p99"]:.6f}'),
            KeyValue(key='control_period_max_s', value=f'{periods["max"]:.6f}'),
        ]
        return safety

    # --- services --------------------------------------------------------------------------

    def _answer(self, response, action: Callable[[], str]):
        try:
            response.message = action()
            response.success = 'frames not sent' not in response.message
        except (CommandRefused, MotorBusError) as exc:
            response.success, response.message = False, str(exc)
        self._state_changed.set()
        return response

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response):
        return self._answer(response, self.controller.enable if request.data
                            else self.controller.disable)

    def _on_stop(self, request: Trigger.Request, response: Trigger.Response):
        return self._answer(response, self.controller.stop)

    def _on_zero(self, request: Trigger.Request, response: Trigger.Response):
        def zero() -> str:
            positions, spool = self.controller.zero()
            self._store_zero(positions)
            lo, hi = spool.length_range()
            message = ('zero angles set to ' + ', '.join(
                f'{n}={p:.6f} rad' for n, p in zip(self.motor_names, positions))
                + '; the current cable lengths are the rest lengths; the angle limits and '
                'the cable length range do not move (cable lengths now allowed: '
                + ', '.join(f'{n} [{a:.6g}, {b:.6g}] m'
                            for n, a, b in zip(self.motor_names, lo, hi)) + ')')
            self.get_logger().info(message)
            return message
        return self._answer(response, zero)

    def _guard_zero_angle(self, params: List[Parameter]) -> SetParametersResult:
        if self._storing_zero or all(p.name != 'actuation.zero_angle' for p in params):
            return SetParametersResult(successful=True)
        return SetParametersResult(
            successful=False, reason='actuation.zero_angle changes only through ~/zero (the '
                                     'drives must be where the new zero says): call ~/zero, '
                                     'or restart with a new params file')

    def _store_zero(self, positions) -> None:
        self._storing_zero = True
        try:
            self.set_parameters([Parameter('actuation.zero_angle',
                                           value=[float(p) for p in positions])])
        finally:
            self._storing_zero = False

    def _on_clear_errors(self, request: Trigger.Request, response: Trigger.Response):
        return self._answer(response, self.controller.clear_errors)

    # --- lifetime --------------------------------------------------------------------------

    @property
    def drives_idle(self) -> bool:
        """True once :meth:`close` has sent IDLE to every drive."""
        return self.bus.idle_on_close if self._stack is not None else False

    def close(self) -> None:
        """Stop the timers and the control loop, make the motors idle, stop the simulator.

        Idempotent; the drives are idle when it returns.
        """
        for timer in (getattr(self, '_state_timer', None), getattr(self, '_diag_timer', None)):
            if timer is not None:
                timer.cancel()
        if self._stack is not None:
            self._stack.close()
        bridge = getattr(self, '_log_bridge', None)
        if bridge is not None:
            bridge.close()

    def destroy_node(self):
        """Motors idle through the driver, then the ROS node goes."""
        self.close()
        return super().destroy_node()


def _age(age: float) -> str:
    return 'inf' if math.isinf(age) else f'{age:.4f}'


#: The parameters as the node declares them, for ``actuator_node --help`` (a test compares
#: them with the node's declarations).
HELP_PARAMETERS = {'actuator_node': [
    *spec_parameter_docs(ACTUATION, _FIXED),
    *spec_parameter_docs(ACTUATION, ['actuation.zero_angle'], read_only=False),
    *spec_parameter_docs(ROBOT, ['robot.cable_names'], read_only=True),
]}


def main(args: Optional[List[str]] = None) -> int:
    """Run the actuator node (``ros2 run cdsm_ros actuator_node``; ``--help``)."""
    return run([ActuatorNode], args, command='actuator_node')


if __name__ == '__main__':
    raise SystemExit(main())
