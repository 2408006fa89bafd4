"""tip_controller: tip targets in, cable_length_commands out, along a path within the limits.

Topics (relative names)
-----------------------
tip_target : geometry_msgs/PointStamped (sub)
    A tip position target [m]; ``header.frame_id`` must be ``base_frame`` (with
    ``frame_prefix``), any other (empty included) is refused with the reason.
tip_pose_target : geometry_msgs/PoseStamped (sub)
    A full pose target (position and unit quaternion), same frame rule.
cable_lengths : sensor_msgs/JointState (sub, only while a target is engaged)
    The actuator's measured cable lengths: every motion starts from them.
tip_measured (``tip_measured_topic``) : geometry_msgs/PoseStamped (sub, likewise)
    Closed loop: the tip as a tracker measures it, in ``measured_frame`` (default
    ``base_frame``), placed by ``base_in_measured_frame``.
motor_commands, cable_length_commands : std_msgs/Float64MultiArray (sub)
    Watched: a command that is not this node's releases its target (state ``idle``): it
    never fights another command source (``cdsm move --lengths``, a trial).
cable_length_commands : std_msgs/Float64MultiArray (pub)
    One command per control period while a motion runs (and while the closed loop corrects).
tip_target_error : geometry_msgs/Vector3Stamped (pub)
    Target minus tip [m] in ``base_frame`` at each control period while a target is
    approached or held; the tip is the measured one in closed loop, else the model's tip of
    the measured cable lengths. Its norm is the distance to the target.
/diagnostics : diagnostic_msgs/DiagnosticArray (pub)
    ``'<node>: tip control'`` (:class:`~cdsm_ros.tip_status.TipControlStatus`): state,
    reason, target, error, mode, path; every ``diagnostics_period`` and at once on a change.

A target is accepted only while the actuator (``actuator_name``) says on ``/diagnostics``
that it is active with its drives enabled and cable lengths come: at rest (no target, or one
reached in open loop) the node takes neither ``cable_lengths`` nor ``tip_measured`` (each
costs a 100 Hz wake for nothing), so a target subscribes to them and waits for the first
lengths, at most ``lengths_timeout`` plus ``FIRST_LENGTHS_WAIT`` (the new reader's matching);
then :func:`~cdsm_ros.tip_motion.plan_tip_motion` plans it from the measured lengths (a
straight task-space path, or a cable-space one where the straight one leaves the
workspace; tip speed at most ``speed_limit``, each cable at most ``actuation.velocity_limit``
x spool radius). An unreachable target is refused with a throttled warning naming it and
the nearest reachable tip, and nothing is commanded (the robot holds where it is). A new
target replaces the one in progress (a refused one too: the robot then holds). The motion
is aborted (no further command) if the actuator leaves the active state, disables its
drives or its cable lengths stop.

The spool mapping (``actuation.spool_radius``, ``winding_sign``, ``rest_length``,
``zero_angle``, ``angle_min``, ``angle_max``) follows the actuator's values through
``/parameter_events`` (:class:`~cdsm_ros.ros.actuator_follow.ActuatorFollower`, as the
workspace node's): after its ``~/zero`` the cable length range moves, and every motion
from then on stays inside the new one; set from anywhere else they are refused.

Closed loop: while ``tip_measured`` messages arrive (each within ``measurement_timeout``),
each one corrects the commands by ``correction_gain`` times the resolved-rate step of the
measured error (:class:`~cdsm_ros.tip_motion.TipCorrection`), and the target is held (and
corrected) after the path ends. When they stop, the model alone commands: the correction
learned so far is kept (no jump), the log and the status say so, and correction resumes
when they come back.
"""

from __future__ import annotations

from collections import deque
import math
from typing import Deque, List, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, PoseStamped, Vector3Stamped
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.subscription import Subscription
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from cdsm_ros import topics
from cdsm_ros.actuator_status import LifecycleState, parse_statuses, status_name
from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.kinematics.rotations import quaternion_to_matrix
from cdsm_ros.params import FRAMES, TIP_CONTROLLER
from cdsm_ros.ros.actuator_follow import ActuatorFollower, SPOOL_FOLLOWED
from cdsm_ros.ros.conversions import joint_positions
from cdsm_ros.ros.node_support import actuation_parameter_docs, robot_parameter_docs
from cdsm_ros.ros.node_support import spec_parameter_docs
from cdsm_ros.ros.parameters import declare_actuation_parameters, declare_robot_parameters
from cdsm_ros.ros.parameters import declare_spec
from cdsm_ros.ros.runtime import run
from cdsm_ros.tip_motion import limit_step, MotionLimits, plan_tip_motion, TipCorrection
from cdsm_ros.tip_motion import TipMotion, Unreachable
from cdsm_ros.tip_status import Level, TipControlState, TipControlStatus
from cdsm_ros.trials import TrialLimits
from cdsm_ros.workspace_box import SPOOL_PARAMS

#: The actuation parameters the limits need (as the trial runner's).
LIMIT_PARAMS = ('motor_names', 'spool_radius', 'winding_sign', 'rest_length', 'zero_angle',
                'angle_min', 'angle_max', 'velocity_limit')
FRAME_PARAMS = ('base_frame', 'frame_prefix')
#: The limit parameters but the spool mapping: read-only (the spool mapping follows the
#: actuator, its ~/zero included, as the workspace node's does).
FIXED_LIMIT_PARAMS = tuple(n for n in LIMIT_PARAMS if n not in SPOOL_PARAMS)
WARN_PERIOD = 2.0          # s between repeated warnings of one kind
#: Own commands remembered to tell them from another node's (a few periods in flight).
OWN_COMMANDS = 32
#: A quaternion this far from unit norm is refused (closer ones are normalised).
QUATERNION_TOLERANCE = 1e-3
#: s a target waits for the first cable_lengths beyond lengths_timeout: the subscription
#: is made with the target, and this leaves DDS time to match the new reader (on one host,
#: as in the tests, it takes milliseconds).
FIRST_LENGTHS_WAIT = 1.0

State = TipControlState


def _pose_matrix(values, name: str) -> np.ndarray:
    """Return the 4x4 transform of ``[x, y, z, qx, qy, qz, qw]`` (ValueError naming ``name``)."""
    v = np.asarray(values, dtype=float).reshape(-1)
    if v.size != 7 or not np.all(np.isfinite(v)):
        raise ValueError(f'{name} = {list(values)!r}: expected seven finite values x, y, z '
                         '[m], qx, qy, qz, qw')
    norm = float(np.linalg.norm(v[3:]))
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        raise ValueError(f'{name}: the quaternion {v[3:].tolist()} has norm {norm:.6g}, not 1')
    out = np.eye(4)
    out[:3, :3] = quaternion_to_matrix(v[3:] / norm)
    out[:3, 3] = v[:3]
    return out


class TipController(Node):
    """Move the tip to targets (see the module docstring)."""

    #: Its executor (:func:`~cdsm_ros.ros.runtime.node_executor`): while engaged it takes
    #: cable_lengths and tip_measured (100 Hz each), which the EventsExecutor hands over for
    #: a fraction of the SingleThreadedExecutor's CPU (its wait-set rebuild in Python on
    #: every wake); the node uses no guard condition or coroutine (the pinned rclpy's
    #: EventsExecutor has neither). The control timer, like those subscriptions, exists
    #: only while a target is approached or held.
    EXECUTOR = staticmethod(EventsExecutor)

    def __init__(self, node_name: str = 'tip_controller', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        own = declare_spec(self, TIP_CONTROLLER)
        params = declare_actuation_parameters(self, FIXED_LIMIT_PARAMS)
        # Not read_only in the descriptor (that would refuse the follower's updates too):
        # _validate refuses every set of them but the ones its ActuatorFollower makes.
        params.update(declare_actuation_parameters(self, SPOOL_PARAMS, read_only=False))
        params.update(declare_robot_parameters(self, read_only=True))
        frames = declare_spec(self, FRAMES, FRAME_PARAMS, read_only=True)
        limits = TrialLimits.from_params(params)      # one motor per cable, checked
        self._limit_params = params
        self.model: RobotModel = limits.model
        self.spool = limits.spool
        self.cable_names = list(params['robot.cable_names'])
        self.velocity_limit = limits.velocity_limit
        self.control_rate = float(own['control_rate'])
        self.base_frame = frames['frame_prefix'] + frames['base_frame']
        self.measured_frame = own['measured_frame'] or self.base_frame
        self._base_in_measured = _pose_matrix(own['base_in_measured_frame'],
                                              'base_in_measured_frame')
        self._measured_to_base = np.linalg.inv(self._base_in_measured)
        self._set_tunables(own)
        self.limits()                                  # refuse bad values now
        self._follower = ActuatorFollower(self, own['actuator_name'], SPOOL_FOLLOWED)
        self.actuator = self._follower.actuator_fqn

        self.state = State.IDLE
        self.reason = ''
        self.mode = 'model'
        self.targets = 0
        self.refused = 0
        self.target: Optional[np.ndarray] = None
        self.motion: Optional[TipMotion] = None
        self.error: Optional[np.ndarray] = None         # target - tip [m], (3,), judged
        self._errors: Deque[Tuple[float, np.ndarray]] = deque()   # closed loop: (t, error)
        self.correction = TipCorrection(self.model, self.correction_gain,
                                        self.measurement_timeout)
        self._command: Optional[np.ndarray] = None      # the last command published
        self._own: Deque[Tuple[float, ...]] = deque(maxlen=OWN_COMMANDS)
        self._lengths: Optional[np.ndarray] = None
        self._lengths_at = -math.inf
        self._active: Optional[bool] = None             # from the actuator's /diagnostics
        self._enabled: Optional[bool] = None
        self._measured: Optional[np.ndarray] = None     # tip in base_frame [m], (3,)
        self._measured_at = -math.inf
        self._measured_new = False
        self._corrected_at: Optional[float] = None
        self._closed = False
        #: A target waiting for the first cable_lengths: (position, orientation, topic,
        #: deadline [s]).
        self._pending: Optional[Tuple[np.ndarray, Optional[np.ndarray], str, float]] = None
        self._inputs: List[Subscription] = []           # cable_lengths, tip_measured

        self._cmd_pub = self.create_publisher(Float64MultiArray, topics.CABLE_LENGTH_COMMANDS,
                                              10)
        self._err_pub = self.create_publisher(Vector3Stamped, topics.TIP_TARGET_ERROR, 10)
        self._diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        self.create_subscription(PointStamped, topics.TIP_TARGET, self._on_point, 10)
        self.create_subscription(PoseStamped, topics.TIP_POSE_TARGET, self._on_pose, 10)
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_diagnostics, 10)
        self.create_subscription(Float64MultiArray, topics.CABLE_LENGTH_COMMANDS,
                                 self._on_length_command, 10)
        self.create_subscription(Float64MultiArray, topics.MOTOR_COMMANDS,
                                 self._on_motor_command, 10)
        self.measured_topic = own['tip_measured_topic']
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._on_set)
        self._timer = self.create_timer(1.0 / self.control_rate, self._tick)
        self._timer.cancel()                            # runs only while engaged
        self.create_timer(float(own['diagnostics_period']), self._publish_status)
        self.get_logger().info(
            f'tip targets on {topics.TIP_TARGET} / {topics.TIP_POSE_TARGET} in '
            f'{self.base_frame}; speed limit {self.speed_limit:g} m/s, cable speed limit '
            f'{self.limits().cable_speed.tolist()} m/s, {self.control_rate:g} Hz; closed loop '
            + (f'on {self.measured_topic} ({self.measured_frame})' if self.measured_topic
               else 'off'))

    # --- parameters ----------------------------------------------------------------------------

    def _set_tunables(self, values) -> None:
        self.speed_limit = float(values['speed_limit'])
        self.tolerance = float(values['tolerance'])
        self.reached_window = float(values['reached_window'])
        self.correction_gain = float(values['correction_gain'])
        self.measurement_timeout = float(values['measurement_timeout'])
        self.lengths_timeout = float(values['lengths_timeout'])

    def _validate(self, changes: List[Parameter]) -> SetParametersResult:
        """Refuse a spool parameter set from outside, or one the limits refuse."""
        refused = self._follower.refusal(changes)
        if refused is not None:
            return refused
        if any(p.name in SPOOL_FOLLOWED for p in changes):
            values = {**self._limit_params, **{p.name: p.value for p in changes
                                               if p.name in self._limit_params}}
            try:
                TrialLimits.from_params(values)
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _on_set(self, changes: List[Parameter]) -> None:
        followed = {p.name: p.value for p in changes if p.name in SPOOL_FOLLOWED}
        if followed:
            # The actuator's new mapping (a ~/zero): every motion and solve from now on
            # keeps inside its cable length range, as the actuator judges commands.
            self._limit_params.update(followed)
            self.spool = TrialLimits.from_params(self._limit_params).spool
        names = {'speed_limit', 'tolerance', 'reached_window', 'correction_gain',
                 'measurement_timeout', 'lengths_timeout'}
        if any(p.name in names for p in changes):
            self._set_tunables({n: self.get_parameter(n).value for n in names})
            self.correction.gain = self.correction_gain
            self.correction.max_dt = self.measurement_timeout

    def limits(self) -> MotionLimits:
        """Return the motion limits in use (speed limit, control rate, cable speeds)."""
        return MotionLimits.of(self.spool, self.velocity_limit, self.control_rate,
                               self.speed_limit)

    # --- inputs --------------------------------------------------------------------------------

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_lengths(self, msg: JointState) -> None:
        try:
            lengths = joint_positions(msg, self.cable_names)
        except ValueError as exc:
            self.get_logger().warning(f'cable_lengths ignored: {exc}',
                                      throttle_duration_sec=WARN_PERIOD)
            return
        self._lengths, self._lengths_at = lengths, self._now()

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        parsed = parse_statuses(msg.status, self.actuator)
        if parsed is None:
            return
        if parsed.lifecycle is not None:
            self._active = parsed.lifecycle.state is LifecycleState.ACTIVE
        if parsed.bus is not None:
            self._enabled = parsed.bus.enabled
        elif parsed.lifecycle is not None:
            self._enabled = False           # not configured: nothing is enabled

    def _on_measured(self, msg: PoseStamped) -> None:
        if msg.header.frame_id != self.measured_frame:
            self.get_logger().warning(
                f'{self.measured_topic} ignored: frame {msg.header.frame_id!r}, expected '
                f'{self.measured_frame!r} (measured_frame)', throttle_duration_sec=WARN_PERIOD)
            return
        p = msg.pose.position
        point = np.array([p.x, p.y, p.z, 1.0])
        if not np.all(np.isfinite(point)):
            return
        self._measured = (self._measured_to_base @ point)[:3]
        self._measured_at = self._now()
        self._measured_new = True

    def _on_length_command(self, msg: Float64MultiArray) -> None:
        if tuple(msg.data) not in self._own:
            self._release(f'another node commanded {topics.CABLE_LENGTH_COMMANDS}')

    def _on_motor_command(self, msg: Float64MultiArray) -> None:
        self._release(f'another node commanded {topics.MOTOR_COMMANDS}')

    # --- targets -------------------------------------------------------------------------------

    def _on_point(self, msg: PointStamped) -> None:
        p = msg.point
        self._on_target(np.array([p.x, p.y, p.z]), None, msg.header.frame_id,
                        topics.TIP_TARGET)

    def _on_pose(self, msg: PoseStamped) -> None:
        p, q = msg.pose.position, msg.pose.orientation
        quat = np.array([q.x, q.y, q.z, q.w])
        norm = float(np.linalg.norm(quat))
        if not (abs(norm - 1.0) <= QUATERNION_TOLERANCE):
            self.targets += 1
            self.target = np.array([p.x, p.y, p.z])
            self._refuse(f'{topics.TIP_POSE_TARGET}: the orientation quaternion '
                         f'{quat.tolist()} has norm {norm:.6g}, not 1')
            return
        self._on_target(np.array([p.x, p.y, p.z]), quat / norm, msg.header.frame_id,
                        topics.TIP_POSE_TARGET)

    def _watch(self, on: bool) -> None:
        """Take cable_lengths and tip_measured (on), or drop them and what they said."""
        if on and not self._inputs:
            self._inputs.append(self.create_subscription(
                JointState, topics.CABLE_LENGTHS, self._on_lengths, 10))
            if self.measured_topic:
                self._inputs.append(self.create_subscription(
                    PoseStamped, self.measured_topic, self._on_measured, 10))
        elif not on and self._inputs:
            for sub in self._inputs:
                self.destroy_subscription(sub)
            self._inputs = []
            self._lengths, self._lengths_at = None, -math.inf
            self._measured, self._measured_at, self._measured_new = None, -math.inf, False

    def _stop(self) -> None:
        """Stop the control timer and the inputs only it needs."""
        self._timer.cancel()
        self._pending = None
        self._watch(False)

    def _actuator_ready(self) -> str:
        """Return why the actuator takes no command now ('' when it does)."""
        if self._active is not True:
            return (f'the actuator {self.actuator} is not active (its /diagnostics lifecycle)'
                    if self._active is False else
                    f'no /diagnostics from the actuator {self.actuator} yet')
        if self._enabled is not True:
            return f'the actuator {self.actuator} reports its drives disabled (call ~/enable)'
        return ''

    def _ready(self) -> str:
        """Return why no command may be sent now ('' when one may)."""
        why = self._actuator_ready()
        if why:
            return why
        age = self._now() - self._lengths_at
        if self._lengths is None or age > self.lengths_timeout:
            return (f'no measured {topics.CABLE_LENGTHS} within lengths_timeout = '
                    f'{self.lengths_timeout:g} s')
        return ''

    def _on_target(self, position: np.ndarray, orientation, frame: str, topic: str) -> None:
        self.targets += 1
        self.target = position
        self.motion = None                  # a new target replaces the old one
        if frame != self.base_frame:
            self._refuse(f'{topic}: frame {frame!r} is not the base frame {self.base_frame!r}'
                         ' (base_frame, frame_prefix): targets are in the base frame')
            return
        why = self._actuator_ready()
        if why:
            self._refuse(f'{topic}: target {_mm(position)} refused: {why}')
            return
        if self._ready():                   # no fresh lengths (none taken at rest): wait
            self._watch(True)
            self._pending = (position, orientation, topic,
                             self._now() + self.lengths_timeout + FIRST_LENGTHS_WAIT)
            self._set_state(State.MOVING, f'waiting for {topics.CABLE_LENGTHS}', force=True)
            self._timer.reset()
            return
        self._plan(position, orientation, topic)

    def _plan(self, position: np.ndarray, orientation, topic: str) -> None:
        """Plan the motion to an accepted target from the fresh measured lengths."""
        assert self._lengths is not None
        start = self._lengths - self.correction.offset       # where the model stands
        try:
            motion = plan_tip_motion(self.model, self.spool, self.limits(), start, position,
                                     orientation)
        except Unreachable as exc:
            self._refuse(f'{topic}: {exc}; the robot holds where it is')
            return
        except ValueError as exc:
            self._refuse(f'{topic}: {exc}')
            return
        self.motion = motion
        self._command = self._lengths.copy()
        self.error = None
        self._errors.clear()
        self._set_state(State.MOVING, '', force=True)
        self.get_logger().info(
            f'tip target {_mm(position)}: {motion.mode} path of {1e3 * motion.path_length:.2f}'
            f' mm' + (f' ({motion.fallback})' if motion.fallback else ''))
        self._timer.reset()

    def _refuse(self, reason: str) -> None:
        self.refused += 1
        self.motion = None
        self._stop()
        self.get_logger().warning(reason, throttle_duration_sec=WARN_PERIOD)
        self._set_state(State.REFUSED, reason, force=True)

    def _release(self, why: str) -> None:
        if (self.motion is None and self._pending is None) \
                or self.state in (State.REFUSED, State.ABORTED, State.IDLE):
            return
        self.motion = None
        self._stop()
        self.get_logger().info(f'{why}: the tip target is released')
        self._set_state(State.IDLE, f'released: {why}')

    def _abort(self, why: str) -> None:
        self.motion = None
        self._stop()
        self.get_logger().warning(f'tip motion aborted: {why}')
        self._set_state(State.ABORTED, why)

    def _set_state(self, state: TipControlState, reason: str, force: bool = False) -> None:
        changed = (state, reason) != (self.state, self.reason)
        self.state, self.reason = state, reason
        if changed or force:         # a new target is reported at once, even if refused alike
            self._publish_status()

    # --- control -------------------------------------------------------------------------------

    def _fresh(self, now: float) -> bool:
        return self._measured is not None and now - self._measured_at <= \
            self.measurement_timeout

    def _note_mode(self, closed: bool) -> None:
        if closed == self._closed:
            return
        self._closed = closed
        self.mode = 'closed loop' if closed else 'model'
        if closed:
            self.get_logger().info(f'{self.measured_topic} fresh: closed loop (gain '
                                   f'{self.correction_gain:g} 1/s)')
        else:
            self.get_logger().warning(
                f'{self.measured_topic} stale (none within measurement_timeout = '
                f'{self.measurement_timeout:g} s): the model alone commands, the correction '
                f'learned so far ({_mm(self.correction.offset)} in cable space) is held')
        self._publish_status()

    def _tick(self) -> None:
        if self._pending is not None:
            self._start_pending()
            return
        motion = self.motion
        if motion is None:
            self._stop()
            return
        why = self._ready()
        if why:
            self._abort(why)
            return
        now = self._now()
        closed = self._fresh(now)
        self._note_mode(closed)
        q_model = motion.step()
        assert self._lengths is not None and self._command is not None
        if closed and self._measured_new:
            dt = (now - self._corrected_at) if self._corrected_at is not None else 0.0
            reference = self.model.forward(q_model, backbone=False).tip[:3, 3]
            self.correction.update(q_model, reference, self._measured, dt,
                                   self.spool.length_range())
        self._corrected_at = now if closed else None
        fresh_measurement = self._measured_new
        self._measured_new = False
        wanted = limit_step(self._command, q_model + self.correction.offset, self.limits(),
                            self.spool)
        if not np.array_equal(wanted, self._command) or motion.steps == 1:
            self._publish_command(wanted)
        tip = self._measured if closed else self._model_tip(self._lengths)
        if tip is not None:
            error = motion.target - tip
            msg = Vector3Stamped()
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.header.frame_id = self.base_frame
            msg.vector.x, msg.vector.y, msg.vector.z = (float(v) for v in error)
            self._err_pub.publish(msg)
            self.error = self._judged(error, now, closed, fresh_measurement)
        if not motion.done:
            return
        # Once reached, it stays so until the error is twice the tolerance (a noisy tracker
        # must not make the state flicker).
        bound = self.tolerance * (2.0 if self.state is State.REACHED else 1.0)
        near = self.error is not None and float(np.linalg.norm(self.error)) <= bound
        self._set_state(State.REACHED if near else State.SETTLING, '')
        if near and not closed:
            self._stop()             # the actuator holds the last command

    def _start_pending(self) -> None:
        """Plan the waiting target once lengths came; refuse it at its deadline."""
        assert self._pending is not None
        position, orientation, topic, deadline = self._pending
        why = self._ready()
        if why and self._now() < deadline and not self._actuator_ready():
            return
        self._pending = None
        if why:
            self._refuse(f'{topic}: target {_mm(position)} refused: {why}')
        else:
            self._plan(position, orientation, topic)

    def _judged(self, error: np.ndarray, now: float, closed: bool, fresh: bool) -> np.ndarray:
        """Return the error that decides reached: in closed loop the window's mean."""
        if not closed:
            self._errors.clear()        # the model's tip has no noise to average
            return error
        if fresh or not self._errors:
            self._errors.append((now, error))
        while len(self._errors) > 1 and self._errors[0][0] < now - self.reached_window:
            self._errors.popleft()
        return np.mean([e for _, e in self._errors], axis=0)

    def _model_tip(self, lengths: np.ndarray) -> Optional[np.ndarray]:
        try:
            return self.model.forward(lengths, backbone=False).tip[:3, 3]
        except ValueError:
            return None

    def _publish_command(self, lengths: np.ndarray) -> None:
        data = [float(v) for v in lengths]
        self._own.append(tuple(data))
        self._command = lengths
        self._cmd_pub.publish(Float64MultiArray(data=data))

    # --- status --------------------------------------------------------------------------------

    def status(self) -> TipControlStatus:
        """Return the status of the next ``/diagnostics`` message."""
        level = Level.WARN if self.state in (State.REFUSED, State.ABORTED) else Level.OK
        age = self._now() - self._measured_at
        message = f'{self.state}' + (f': {self.reason}' if self.reason else '')
        return TipControlStatus(
            level=level, message=message, hardware_id=self.base_frame, state=self.state,
            reason=self.reason, target=None if self.target is None else tuple(self.target),
            tip=None if self.error is None or self.target is None else
            tuple(self.target - self.error),
            error_m=None if self.error is None else float(np.linalg.norm(self.error)),
            mode=self.mode, path=self.motion.mode if self.motion is not None else '',
            targets=self.targets, refused=self.refused,
            measurement_age_s=age if math.isfinite(age) else math.inf)

    def _publish_status(self) -> None:
        s = self.status()
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [DiagnosticStatus(
            name=status_name(self.get_fully_qualified_name(), s.SHORT),
            level=bytes([s.level.code]), message=s.message, hardware_id=s.hardware_id,
            values=[KeyValue(key=k, value=v) for k, v in s.to_values()])]
        self._diag_pub.publish(array)


def _mm(p) -> str:
    return '(' + ', '.join(f'{1e3 * float(v):.2f}' for v in p) + ') mm'


#: The parameters as the node declares them, for ``tip_controller --help``.
HELP_PARAMETERS = {'tip_controller': [
    *spec_parameter_docs(TIP_CONTROLLER),
    *actuation_parameter_docs(FIXED_LIMIT_PARAMS),
    *actuation_parameter_docs(SPOOL_PARAMS, read_only=False),
    *robot_parameter_docs(read_only=True),
    *spec_parameter_docs(FRAMES, FRAME_PARAMS, read_only=True),
]}


def main(args=None) -> int:
    """Run tip_controller (``--help`` for the usage)."""
    return run([TipController], args, command='tip_controller')


if __name__ == '__main__':
    raise SystemExit(main())
