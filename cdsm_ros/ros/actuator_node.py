"""The actuator node: motor angle or cable length commands in, measured cable lengths out.

Topics (relative names)
-----------------------
motor_commands : std_msgs/Float64MultiArray (sub)
    Target motor angles [rad], one per motor in ``actuation.motor_names`` order.
cable_length_commands : std_msgs/Float64MultiArray (sub)
    Target cable lengths [m], turned into motor angles through the spool mapping.
motor_states : sensor_msgs/JointState (pub, while active and subscribed)
    Measured position [rad] and velocity [rad/s] of every motor whose encoder feedback is
    fresh (a stale motor is left out of the message, never reported with an old value).
    Published as each measurement completes (every motor has sent an encoder frame since
    the last message: once per ``actuation.encoder_rate`` period), from the CAN receive
    thread, so no measurement waits for a timer or is skipped by it; while measurements do
    not complete (a silent drive), at ``actuation.control_rate`` with the fresh motors.
cable_lengths : sensor_msgs/JointState (pub, while active and subscribed)
    Measured cable lengths [m] and rates [m/s], names ``robot.cable_names``; published only
    while every drive is fresh (heartbeat and encoder) and none reports an error, with the
    stamp of the ``motor_states`` message of the same measurement.
/diagnostics : diagnostic_msgs/DiagnosticArray (pub, in every lifecycle state)
    The lifecycle state, and once configured per motor, the robot's safety state and the
    CAN bus (published at once on a change); see :mod:`cdsm_ros.actuator_status`.

Services: ``~/enable`` (SetBool; while active), ``~/stop`` (Trigger, Estop all), ``~/zero``
(Trigger: the current positions become the zero angles, i.e. the current cables their rest
lengths; the limits do not move), ``~/clear_errors`` (Trigger); the last three once
configured. Refused, with the reason, in the other states.

A managed (lifecycle) node, as ROS 2 hardware drivers are: ``ros2 lifecycle get
/actuator_node``, ``ros2 lifecycle set /actuator_node <transition>`` (``~/change_state``,
``~/get_state``, ``~/get_available_transitions``, ``~/transition_event``).

unconfigured
    Parameters declared and checked; nothing is open, no drive is touched.
configure
    Bus-load check (above ``actuation.max_bus_load`` the transition fails, the reason is
    logged and the node stays unconfigured), simulator (``actuation.simulate``), motor bus,
    control loop: the drives stay idle.
inactive
    Bus open, control loop and safety policy running, drives idle, commands refused.
activate
    Commands accepted, ``motor_states`` and ``cable_lengths`` published; with
    ``actuation.enable_on_start`` the drives are enabled (a refused enable is logged: the
    node is active with its drives idle until ``~/enable``).
deactivate
    Every drive idle, commands refused; the bus stays open.
cleanup
    Control loop stopped, every drive idle, bus closed, simulator stopped.
shutdown (from any state), error processing
    As cleanup: the drives are left idle (error processing then returns to unconfigured).

``autostart`` (default true, read-only): the node configures and activates itself as it is
created (``ros2 run``, ``bringup``, ``cdsm run``, the launch file); false leaves it
unconfigured until ``ros2 lifecycle set /actuator_node configure``, then ``activate``.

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

import functools
import threading
from typing import Callable, Dict, List, Optional, Sequence, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.experimental import EventsExecutor
from rclpy.lifecycle import LifecycleNode, State, TransitionCallbackReturn
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger

from cdsm_ros import topics
from cdsm_ros.actuation.config import ActuationConfig
from cdsm_ros.actuation.controller import CommandRefused, ControllerStatus, RobotState
from cdsm_ros.actuation.errors import LimitError, MotorBusError
from cdsm_ros.actuation.realtime import restore, set_fifo, thread_policy
from cdsm_ros.actuation.safety import DriveFault, FaultKind
from cdsm_ros.actuation.stack import ActuationStack
from cdsm_ros.actuator_status import BusStatus, Level, LifecycleState, LifecycleStatus
from cdsm_ros.actuator_status import MotorStatus, SafetyStatus, Status, status_name
from cdsm_ros.params import ACTUATION, ACTUATOR_NODE, ROBOT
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


_SUCCESS, _FAILURE, _ERROR = (TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE,
                              TransitionCallbackReturn.ERROR)


def _transition(method: Callable[['ActuatorNode', State], TransitionCallbackReturn]):
    """Log a transition callback's exception and return ERROR (rclpy would hide it)."""
    @functools.wraps(method)
    def logged(node: 'ActuatorNode', state: State) -> TransitionCallbackReturn:
        try:
            return method(node, state)
        except Exception as exc:  # noqa: B902 - error processing then makes the drives idle
            node.get_logger().error(f'{method.__name__[3:]} failed: {exc!r}')
            return _ERROR
    return logged


class ActuatorNode(LifecycleNode):
    """Motors on CAN behind ROS topics and services, a managed node (see the module docstring).

    Constructing it declares and checks the parameters and opens nothing; with ``autostart``
    (the default) it then configures (opens the bus) and activates (enables the drives when
    ``actuation.enable_on_start``) before it returns.

    Parameters
    ----------
    node_name : str
        ROS node name.
    **kwargs
        Passed to ``rclpy.lifecycle.LifecycleNode`` (``context=``, ``parameter_overrides=``,
        ...).

    Raises
    ------
    ConfigError, BusLoadError (ValueError)
        Invalid parameters, or (``autostart``) a bus load above ``actuation.max_bus_load``.
    MotorBusError (RuntimeError)
        (``autostart``) The CAN interface cannot be opened.
    """

    #: The executor the node runs on (:func:`cdsm_ros.ros.runtime.node_executor`): rclpy's
    #: EventsExecutor hands a command to its callback in about half the time of the
    #: SingleThreadedExecutor, with less CPU, and keeps up with 1 kHz commands
    #: (bench/bench_paths.py). Rclpy 7.1's EventsExecutor has no guard conditions and does not
    #: await coroutine callbacks: this node uses neither.
    EXECUTOR = EventsExecutor

    def __init__(self, node_name: str = 'actuator_node', **kwargs):
        super().__init__(node_name, **kwargs)
        self._stack: Optional[ActuationStack] = None
        self._active = False
        self._closed = False            # close() ran: no more reports
        # Executor threads raised to thread_priority: native id -> (policy, priority) before.
        self._raised_threads: Dict[int, Optional[Tuple[int, int]]] = {}
        self._configure_error: Optional[BaseException] = None
        self._raise_configure_error = False
        try:
            self._setup()
            if self.autostart:
                self._start()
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
        self.autostart = bool(declare_spec(self, ACTUATOR_NODE)['autostart'])
        # Checked now (all read-only, but zero_angle, which on_configure reads again): a bad
        # value is refused before anything could open.
        self.config = ActuationConfig.from_params(params)
        if len(self.cable_names) != self.config.n_motors:
            raise ValueError(f'robot.cable_names has {len(self.cable_names)} names for '
                             f'{self.config.n_motors} motors (one cable per motor)')
        self.motor_names = list(self.config.motor_names)
        self.refused_commands = 0
        self.accepted_commands = 0
        self.last_refusal = ''
        self._was_unhealthy = False
        # Control ticks done by the previous measurement nobody subscribed to (None: none yet).
        self._judged_after: Optional[int] = None
        # A change of the robot or lifecycle state, in any thread, is handed to the executor,
        # which publishes /diagnostics at once (_report_change): no timer polls for it.
        self._report_lock = threading.Lock()
        self._report_pending = False
        # The library logs with `logging`: its lines (the safe state and its reason, send
        # failures) go to this node's ROS logger, so /rosout and the console show them once,
        # under this node's name.
        self._log_bridge = forward_logging('cdsm_ros.actuation', self.get_logger())

        # Commands in a group of their own: in the timers' group a busy executor could
        # starve them. They only replace the controller's target (under its lock); outside
        # the active state they are refused (and counted).
        commands = MutuallyExclusiveCallbackGroup()
        self.create_subscription(Float64MultiArray, topics.MOTOR_COMMANDS,
                                 self._on_motor_command, 10, callback_group=commands)
        self.create_subscription(Float64MultiArray, topics.CABLE_LENGTH_COMMANDS,
                                 self._on_length_command, 10, callback_group=commands)
        # The state topics are active-only (lifecycle publishers); /diagnostics is an
        # ordinary publisher: it says in every state why the node is not active.
        self._motor_pub = self.create_lifecycle_publisher(JointState, topics.MOTOR_STATES, 10)
        self._cable_pub = self.create_lifecycle_publisher(JointState, topics.CABLE_LENGTHS,
                                                          10)
        self._diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        self.create_service(SetBool, '~/enable', self._on_enable)
        self.create_service(Trigger, '~/stop', self._on_stop)
        self.create_service(Trigger, '~/zero', self._on_zero)
        self.create_service(Trigger, '~/clear_errors', self._on_clear_errors)
        # The steady clock: drives do not run on simulated time, so use_sim_time (allowed,
        # for the stamps) must not stop the state topics or /diagnostics.
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._diag_timer = self.create_timer(self.config.diagnostics_period,
                                             self._on_diagnostics, clock=self._steady)
        # The first report, once the node spins: the changes of a start in the constructor
        # (autostart) came before the node had an executor to hand them to.
        self._first_report = self.create_timer(0.0, self._on_first_report, clock=self._steady)
        if self.get_parameter('use_sim_time').value:
            self.get_logger().info('use_sim_time: stamps follow /clock; the control loop and '
                                   'the state topics run on the steady clock')

    # --- state -----------------------------------------------------------------------------

    @property
    def lifecycle_state(self) -> LifecycleState:
        """The node's lifecycle state (a transition's own state while one runs)."""
        return LifecycleState.parse(self._state_machine.current_state[1])

    @property
    def bus(self):
        """Return the motor bus once configured (closed after cleanup), else None."""
        return self._stack.bus if self._stack is not None else None

    @property
    def simulator(self):
        """Return the simulated drives of ``actuation.simulate`` while configured, or None."""
        return self._stack.simulator if self._stack is not None else None

    @property
    def controller(self):
        """Return the control loop (MotorController) once configured, else None."""
        return self._stack.controller if self._stack is not None else None

    @property
    def _open(self) -> bool:
        return self._stack is not None and self._stack.is_open

    @property
    def enabled(self) -> bool:
        """True while the robot accepts commands (active, closed loop confirmed, not safe)."""
        return self._active and self._open and self.controller.status().enabled

    @property
    def target(self) -> Optional[np.ndarray]:
        """Last valid target motor angles [rad], shape (n_motors,), or None (hold)."""
        return self.controller.target if self._open else None

    @property
    def spool(self):
        """The active spool mapping (``~/zero`` replaces it; the configured one until open)."""
        return self._stack.spool if self._stack is not None else self.config.spool

    @staticmethod
    def _describe(status: ControllerStatus) -> str:
        if status.state is RobotState.SAFE:
            return f'SAFE STATE: {status.reason}'
        return 'enabled' if status.enabled else 'disabled until ~/enable'

    def _on_robot_state(self, status: ControllerStatus) -> None:
        # Runs in the control thread or a service callback (the controller logs the safe
        # state itself).
        self._report_change()

    def _report_change(self) -> None:
        """Have the executor publish ``/diagnostics`` at once; callable from any thread.

        A task: ``create_task`` may be called from any thread on both executors the node
        runs on (the EventsExecutor of the pinned rclpy has no guard conditions), and the
        task runs once, in the executor's thread. Changes coalesce while one report waits.
        Never raises (the control thread calls it): without an executor, or with one shut
        down, the next periodic message reports the change.
        """
        with self._report_lock:
            if self._report_pending or self._closed:
                return
            executor = self.executor
            if executor is None:
                return
            self._report_pending = True
        try:
            executor.create_task(self._on_change)
        except Exception:  # noqa: B902 - an executor shutting down: the periodic one reports
            with self._report_lock:
                self._report_pending = False

    def _on_change(self) -> None:
        if self._closed:              # destroyed since the report was handed over
            return
        self._prioritise_caller()
        self._on_diagnostics()

    def _on_first_report(self) -> None:
        self._first_report.cancel()
        self._on_change()

    def _not_active(self) -> str:
        """Why commands and ~/enable are refused outside the active state."""
        state = self.lifecycle_state
        name = self.get_fully_qualified_name()
        if state is LifecycleState.FINALIZED:
            return f'{name} is finalized (shut down): restart it'
        return (f'{name} is {state.value}, not active (lifecycle): ros2 lifecycle set {name} '
                + ('configure, then activate' if not self._open else 'activate'))

    def _not_configured(self) -> str:
        name = self.get_fully_qualified_name()
        return (f'{name} is {self.lifecycle_state.value}: its CAN bus is closed and it '
                f'drives nothing (ros2 lifecycle set {name} configure)')

    # --- lifecycle -------------------------------------------------------------------------

    def _start(self) -> None:
        """``autostart``: configure, then activate; a failure raises its reason."""
        self._raise_configure_error = True
        try:
            if self.trigger_configure() != _SUCCESS:
                raise self._configure_error or RuntimeError(
                    'configure failed (see the log above)')
        finally:
            self._raise_configure_error = False
            self._configure_error = None
        if self.trigger_activate() != _SUCCESS:
            raise RuntimeError('activate failed (see the log above)')

    def _current_config(self) -> ActuationConfig:
        """Read the configuration from the parameters (``~/zero`` may have moved zero_angle)."""
        return ActuationConfig.from_params(
            {name: self.get_parameter('actuation.' + name).value
             for name in self.config.to_params()})

    @_transition
    def on_configure(self, state: State) -> TransitionCallbackReturn:
        """Open the stack: bus-load check, simulator, motor bus, control loop; drives idle."""
        stack = None
        try:
            config = self._current_config()
            stack = ActuationStack(config, on_change=self._on_robot_state,
                                   on_encoder_cycle=self._on_measurement)
            stack.open()
        except Exception as exc:  # noqa: B902 - any reason fails the transition, named
            if stack is not None:
                stack.close()
            self._configure_error = exc
            if not self._raise_configure_error:     # autostart raises it instead
                self.get_logger().error(f'configure failed, still unconfigured: {exc}')
            return _FAILURE
        self.config, self._stack = config, stack
        self._judged_after = None         # a new control loop counts its ticks from 0
        self.get_logger().info(
            f'{config.n_motors} motors on {config.interface}:{config.channel} '
            f'({"simulated in this node" if stack.simulator else "drives on the bus"}, '
            f'drives idle until activate), bus load {stack.load.summary()}; '
            f'on fault: {config.on_fault}'
            + (f'; threads at SCHED_FIFO {config.thread_priority}'
               if config.thread_priority and not stack.priority_problem else ''))
        self._report_change()
        return super().on_configure(state)

    @_transition
    def on_activate(self, state: State) -> TransitionCallbackReturn:
        """Accept commands, publish the state topics; enable with ``enable_on_start``."""
        result = super().on_activate(state)           # the lifecycle publishers
        if result != _SUCCESS:
            return result
        self._active = True
        if self.config.enable_on_start:
            try:
                self.controller.enable()
            except CommandRefused as exc:
                self.get_logger().error(f'actuation.enable_on_start: {exc}')
            except MotorBusError as exc:
                self.get_logger().error(f'activate: the motor bus failed: {exc}')
                return _ERROR
        self.get_logger().info(f'active: {self._describe(self.controller.status())}')
        self._report_change()
        return _SUCCESS

    @_transition
    def on_deactivate(self, state: State) -> TransitionCallbackReturn:
        """Refuse commands, stop the state topics, idle every drive (the bus stays open)."""
        self._active = False
        result = super().on_deactivate(state)
        try:
            message = self.controller.disable()
        except MotorBusError as exc:
            self.get_logger().error(f'deactivate: the motor bus failed: {exc}')
            return _ERROR
        self.get_logger().info(f'inactive: drives {message}')
        self._report_change()
        return result

    def _close_stack(self) -> None:
        """Close the stack (drives idle); keep it for drives_idle."""
        self._active = False
        for pub in (getattr(self, '_motor_pub', None), getattr(self, '_cable_pub', None)):
            if pub is not None:
                pub.on_deactivate(None)      # error processing and shutdown skip deactivate
        if self._stack is not None:
            self._stack.close()
        for tid, saved in self._raised_threads.items():
            if saved is not None:
                restore(saved, tid)
        self._raised_threads.clear()

    @_transition
    def on_cleanup(self, state: State) -> TransitionCallbackReturn:
        """Close the stack: control loop stopped, drives idle, bus closed, simulator stopped."""
        self._close_stack()
        self.get_logger().info('unconfigured: drives idle, CAN bus closed')
        self._report_change()
        return super().on_cleanup(state)

    @_transition
    def on_shutdown(self, state: State) -> TransitionCallbackReturn:
        """From any state: close the stack, so the drives are left idle."""
        self._close_stack()
        return super().on_shutdown(state)

    @_transition
    def on_error(self, state: State) -> TransitionCallbackReturn:
        """After a transition failed with an error: close the stack (drives idle)."""
        self._close_stack()
        self.get_logger().error(f'error processing (after {state.label}): drives idle, CAN '
                                'bus closed; unconfigured')
        self._report_change()
        return super().on_error(state)

    # --- commands --------------------------------------------------------------------------

    def _refuse(self, topic: str, reason: str) -> None:
        self.refused_commands += 1
        self.last_refusal = f'{topic}: command refused ({reason}); keeping the last valid target'
        self.get_logger().warning(self.last_refusal, throttle_duration_sec=1.0)

    def _accept(self, topic: str, msg: Float64MultiArray, command: Callable) -> None:
        if not (self._active and self._open):
            self._refuse(topic, self._not_active())
            return
        self._prioritise_caller()
        try:
            # Judged and sent at once, thinned to control_rate setpoints per second (the
            # controller's budget), so the bus load stays what check_bus_load counted.
            command(np.asarray(msg.data, dtype=float))
        except (CommandRefused, LimitError) as exc:
            self._refuse(topic, str(exc))
        else:
            self.accepted_commands += 1

    def _on_motor_command(self, msg: Float64MultiArray) -> None:
        self._accept(topics.MOTOR_COMMANDS, msg, lambda v: self.controller.command_angles(v))

    def _on_length_command(self, msg: Float64MultiArray) -> None:
        self._accept(topics.CABLE_LENGTH_COMMANDS, msg,
                     lambda v: self.controller.command_lengths(v))

    # --- timers ----------------------------------------------------------------------------

    def _on_measurement(self, now: float) -> None:
        # The CAN receive thread (the only one that publishes the states), right after the
        # frame that completed a measurement, or, while one is overdue (a drive silent), on
        # the others' frames every two encoder periods: _publish_snapshot then sends the
        # fresh motors only, and no cable lengths once a drive is in doubt.
        if self._active:
            self._publish_snapshot()

    def _prioritise_caller(self) -> None:
        """Run the calling executor thread at ``thread_priority``, as the stack's threads.

        A command's callback sends its setpoint at once, so the threads that spin this node
        are on the control path too (see :mod:`cdsm_ros.actuation.realtime`). Once per
        thread; :meth:`_close_stack` puts them back.
        """
        priority = self.config.thread_priority
        if not priority or self._stack is None or self._stack.priority_problem:
            return
        tid = threading.get_native_id()
        if tid in self._raised_threads:
            return
        saved = thread_policy()
        problem = set_fifo(priority)
        self._raised_threads[tid] = None if problem else saved
        if problem:
            self.get_logger().warning(f'executor thread {tid}: {problem}')

    def _snapshot(self) -> Tuple[list, float, List[DriveFault]]:
        now = self.bus.clock()
        states = self.bus.states()
        return states, now, self.controller.doubts(states, now)

    def _publish_snapshot(self) -> None:
        cables = self._cable_pub.get_subscription_count()
        motors = self._motor_pub.get_subscription_count()
        if not (cables or motors):
            # At rest nobody listens (a bag, the trial runner, `ros2 topic echo` would): no
            # snapshot to judge, the health is logged from the control loop's judgement, once
            # it made one after the previous measurement (so it saw that one's frames: its
            # judgements before the drives' first frames said "not received yet").
            status = self.controller.status()
            if self._judged_after is not None and status.ticks > self._judged_after:
                self._unusable(status.faults)
            self._judged_after = status.ticks
            return
        states, now, faults = self._snapshot()
        stamp = self.get_clock().now().to_msg()
        # The same snapshot for both: cable lengths come from states judged healthy. They go
        # first: the kinematics node (the tip pose) waits for them.
        doubts = self._unusable(faults)
        if not doubts:
            positions = [s.position for s in states]
            velocities = [s.velocity for s in states]
            if cables:
                spool = self.controller.spool
                msg = JointState()
                msg.header.stamp = stamp
                msg.name = self.cable_names
                msg.position = spool.angles_to_lengths(positions).tolist()
                msg.velocity = spool.velocities_to_length_rates(velocities).tolist()
                self._cable_pub.publish(msg)
            fresh = range(len(states))
        else:
            timeout = self.bus.feedback_timeout
            fresh = [i for i, s in enumerate(states) if not s.is_stale(timeout, now)]
            positions = [states[i].position for i in fresh]
            velocities = [states[i].velocity for i in fresh]
        if fresh and motors:
            msg = JointState()
            msg.header.stamp = stamp
            msg.name = [self.motor_names[i] for i in fresh] if doubts else self.motor_names
            msg.position = positions
            msg.velocity = velocities
            self._motor_pub.publish(msg)

    def _unusable(self, faults: Sequence[DriveFault]) -> List[DriveFault]:
        """Return the faults that make the measured positions unusable, logging the changes.

        Logged once when the measurements stop being usable, and once when they resume.
        """
        doubts = [f for f in faults if f.kind in _NO_MEASUREMENT]
        if not doubts:
            if self._was_unhealthy:
                self._was_unhealthy = False
                self.get_logger().info('all motors fresh and without errors: cable lengths '
                                       'resumed')
        elif not self._was_unhealthy:
            self._was_unhealthy = True
            self.get_logger().warning('no cable lengths published: '
                                      + '; '.join(str(f) for f in doubts))
        return doubts

    def statuses(self) -> List[Status]:
        """Return the statuses of the next ``/diagnostics`` message, typed, in order.

        Once configured, each motor, the safety state and the CAN bus; then, always, the
        lifecycle status (see :mod:`cdsm_ros.actuator_status`).
        """
        if not self._open:
            return [self._lifecycle_status()]
        out: List[Status] = []
        states, now, faults = self._snapshot()
        status = self.controller.status()
        proto = self.bus.protocol
        for name, s in zip(self.motor_names, states):
            mine = [f for f in faults if f.node_id == s.node_id]
            mine += [f for f in status.faults if f.node_id == s.node_id
                     and f.kind is FaultKind.WRONG_STATE]
            if any(f.kind in (FaultKind.NO_HEARTBEAT, FaultKind.NO_ENCODER) for f in mine):
                level = Level.STALE
            elif mine:
                level = Level.ERROR
            else:
                level = Level.OK
            out.append(MotorStatus(
                name=name, level=level, hardware_id=f'can node {s.node_id}',
                message='; '.join(f.detail for f in mine) or (
                    'closed loop' if s.enabled else 'idle'),
                node_id=s.node_id, axis_state=proto.describe_state(s.axis_state),
                axis_error=s.axis_error, feedback_age_s=s.age(now),
                heartbeat_age_s=s.heartbeat_age(now), encoder_age_s=s.encoder_age(now),
                position_rad=s.position))
        # Safety first: a reader of the bus status (the trial runner) then knows the reason.
        out.append(self._safety_status(status))
        out.append(self._bus_status(status))
        out.append(self._lifecycle_status())
        return out

    def _on_diagnostics(self) -> None:
        with self._report_lock:
            # Cleared here too: a report whose task never ran (its executor shut down) must
            # not hold back the reports of later changes.
            self._report_pending = False
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        # The fully qualified name: two arms in two namespaces must not collide here.
        fqn = self.get_fully_qualified_name()
        array.status = [_to_msg(fqn, s) for s in self.statuses()]
        self._diag_pub.publish(array)

    def _lifecycle_status(self) -> LifecycleStatus:
        state = self.lifecycle_state
        name = self.get_fully_qualified_name()
        if state is LifecycleState.ACTIVE:
            return LifecycleStatus(level=Level.OK, message='active', state=state)
        if state is LifecycleState.FINALIZED:
            return LifecycleStatus(level=Level.WARN, state=state,
                                   message='finalized: shut down, drives idle, CAN bus closed')
        if self._open:
            why = ('inactive: CAN bus open, drives idle, commands refused; ros2 lifecycle set '
                   f'{name} activate')
        else:
            why = (f'{state.value}: CAN bus closed, no drive driven; ros2 lifecycle set {name} '
                   'configure, then activate')
        return LifecycleStatus(level=Level.WARN, message=why, state=state)

    def _bus_status(self, status: ControllerStatus) -> BusStatus:
        stats = self.bus.stats()
        bad = stats.send_failures or stats.receive_errors
        return BusStatus(
            level=Level.WARN if bad else Level.OK,
            message=(f'{stats.send_failures} send failures, {stats.receive_errors} receive '
                     'errors' if bad else 'ok'),
            hardware_id=f'{self.config.interface}:{self.config.channel}',
            load_fraction=self._stack.load.fraction, bitrate=self.config.bitrate,
            send_failures=stats.send_failures, unknown_frames=stats.unknown_frames,
            bad_frames=stats.bad_frames, receive_errors=stats.receive_errors,
            rx_frames=stats.rx_frames, tx_frames=stats.tx_frames,
            refused_commands=self.refused_commands,
            enabled=self._active and status.enabled)

    def _safety_status(self, status: ControllerStatus) -> SafetyStatus:
        periods = self.controller.period_stats()
        return SafetyStatus(
            level=Level.ERROR if status.state is RobotState.SAFE else Level.OK,
            message=self._describe(status), hardware_id='robot', state=status.state,
            reason=status.reason, on_fault=self.config.on_fault, policy=POLICY,
            control_period_p50_s=periods['p50'], control_period_p99_s=periods['p99'],
            control_period_max_s=periods['max'])

    # --- services --------------------------------------------------------------------------

    def _answer(self, response, action: Callable[[], str], needs_active: bool = False):
        if not self._open or (needs_active and not self._active):
            response.success = False
            response.message = self._not_active() if needs_active else self._not_configured()
            return response
        try:
            response.message = action()
            response.success = 'frames not sent' not in response.message
        except (CommandRefused, MotorBusError) as exc:
            response.success, response.message = False, str(exc)
        self._report_change()
        return response

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response):
        return self._answer(response, lambda: self.controller.enable() if request.data
                            else self.controller.disable(), needs_active=True)

    def _on_stop(self, request: Trigger.Request, response: Trigger.Response):
        return self._answer(response, lambda: self.controller.stop())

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
        return self._answer(response, lambda: self.controller.clear_errors())

    # --- lifetime --------------------------------------------------------------------------

    @property
    def drives_idle(self) -> bool:
        """True once :meth:`close` (or cleanup) has sent IDLE to every drive it opened.

        True for a node that never opened its bus (it armed nothing); False while open.
        """
        if self._stack is None:
            return True
        return not self._stack.is_open and self._stack.idle_on_close

    def close(self) -> None:
        """Shut down from any lifecycle state: drives idle, bus closed, simulator stopped.

        Idempotent; the drives are idle when it returns (as far as IDLE reached them:
        :attr:`drives_idle`).
        """
        if self.lifecycle_state in (LifecycleState.UNCONFIGURED, LifecycleState.INACTIVE,
                                    LifecycleState.ACTIVE):
            try:
                self.trigger_shutdown()
            except Exception as exc:  # noqa: B902 - the drives must be made idle anyway
                self.get_logger().error(f'shutdown transition failed: {exc!r}')
        self._close_stack()         # whatever the transition did (a no-op once closed)
        self._closed = True
        timer = getattr(self, '_diag_timer', None)
        if timer is not None:
            timer.cancel()
        bridge, self._log_bridge = getattr(self, '_log_bridge', None), None
        if bridge is not None:
            bridge.close()

    def destroy_node(self):
        """Motors idle through the driver (the shutdown transition), then the ROS node goes."""
        self.close()
        result = super().destroy_node()
        # rclpy's lifecycle state machine holds the rcl node: until it goes (at garbage
        # collection) the node lives on, and a new node of the same name gets no /rosout.
        self._state_machine.destroy_when_not_in_use()
        return result


def _to_msg(actuator: str, status: Status) -> DiagnosticStatus:
    """Return one typed status as a ``diagnostic_msgs/DiagnosticStatus`` of ``actuator``."""
    short = status.name if isinstance(status, MotorStatus) else status.SHORT
    return DiagnosticStatus(
        name=status_name(actuator, short), level=bytes([status.level.code]),
        message=status.message, hardware_id=status.hardware_id,
        values=[KeyValue(key=k, value=v) for k, v in status.to_values()])


#: The parameters as the node declares them, for ``actuator_node --help`` (a test compares
#: them with the node's declarations).
HELP_PARAMETERS = {'actuator_node': [
    *spec_parameter_docs(ACTUATION, _FIXED),
    *spec_parameter_docs(ACTUATION, ['actuation.zero_angle'], read_only=False),
    *spec_parameter_docs(ROBOT, ['robot.cable_names'], read_only=True),
    *spec_parameter_docs(ACTUATOR_NODE),
]}


def main(args: Optional[List[str]] = None) -> int:
    """Run the actuator node (``ros2 run cdsm_ros actuator_node``; ``--help``)."""
    return run([ActuatorNode], args, command='actuator_node')


if __name__ == '__main__':
    raise SystemExit(main())
