"""The trial runner node: plays a trial file on the running suite, then stops.

It waits (up to ``start_timeout``) until the actuator subscribes to the command topics the
trial uses, then (up to ``state_timeout``) for the actuator's lifecycle state (its
``~/get_state`` service, then its ``~/transition_event`` topic: ``lifecycle_msgs``), its
``/diagnostics`` and recent ``motor_states``. It refuses to start when the actuator is not
active (``ros2 lifecycle set /<actuator_name> activate``), reports its drives disabled (the
``enabled`` key of its ``'/<namespace>/<actuator_name>: can bus'`` status, read as a typed
:class:`~cdsm_ros.actuator_status.BusStatus`: call ``~/enable``) or sends no diagnostics; it
takes the measured motor angles (received within
``state_max_age``) as the start of the first ramp (the zero angles if none arrive; a NaN
angle is refused), then publishes the schedule's setpoint on ``motor_commands`` /
``cable_length_commands`` at ``publish_rate``. Every target was checked when the file was
loaded (limits, spool range, model), so a bad trial never moves a motor. The trial fails
when the actuator's ``refused_commands`` count grows, its drives are disabled (``~/stop``,
or the actuator's safe state after a drive fault: the error names its reason), or it leaves
the active lifecycle state, while it plays; after the last setpoint it waits for one more
diagnostics message to see the last commands accepted. :attr:`TrialRunner.state` is a
:class:`RunnerState`.

When the first ramp starts it publishes the whole schedule once on ``trial/schedule``
(``std_msgs/String``, JSON, transient-local: see :func:`schedule_json`), so a recording of
the trial holds its steps and ``cdsm report`` finds every hold from it.

When the trial has been played (or has failed), :attr:`TrialRunner.done` is true and
:meth:`TrialRunner.wait` returns; ``main`` then shuts down. Nothing calls ``sys.exit`` in a
callback.

Parameters: ``trial_file`` (path), ``publish_rate`` [Hz], ``start_timeout`` [s],
``state_timeout`` [s], ``state_max_age`` [s], ``actuator_name``, ``min_subscribers``, and the
``actuation.*`` / ``robot.*`` parameters of the limits and the model (same names and defaults
as the other nodes).
"""

from __future__ import annotations

import enum
import json
import math
import time
from typing import Callable, Dict, List, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import TransitionEvent
from lifecycle_msgs.srv import GetState
import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from cdsm_ros.actuation.controller import RobotState
from cdsm_ros.actuator_status import actuators_in, ActuatorStatus, BusStatus, LifecycleState
from cdsm_ros.actuator_status import parse_statuses, status_name
from cdsm_ros.params import TRIAL_RUNNER
from cdsm_ros.ros.node_support import actuation_parameter_docs, robot_parameter_docs
from cdsm_ros.ros.node_support import spec_parameter_docs
from cdsm_ros.ros.parameters import declare_actuation_parameters, declare_robot_parameters
from cdsm_ros.ros.parameters import declare_spec
from cdsm_ros.ros.runtime import run, Runtime
from cdsm_ros.topics import CABLE_LENGTH_COMMANDS, DIAGNOSTICS, MOTOR_COMMANDS, MOTOR_STATES
from cdsm_ros.topics import TRIAL_SCHEDULE
from cdsm_ros.trials import CABLE_LENGTHS, load_trial, MOTOR_ANGLES, Schedule, Setpoint
from cdsm_ros.trials import Trial, TrialError, TrialLimits
from cdsm_ros.trials.schedule import Phase

#: The actuation parameters the limits need (the rest belong to the actuator node).
LIMIT_PARAMS = ('motor_names', 'spool_radius', 'winding_sign', 'rest_length', 'zero_angle',
                'angle_min', 'angle_max', 'velocity_limit')
TOPIC_OF = {MOTOR_ANGLES: MOTOR_COMMANDS, CABLE_LENGTHS: CABLE_LENGTH_COMMANDS}
#: Lifecycle states in which the actuator refuses commands, and what to do.
_NOT_ACTIVE = {
    LifecycleState.UNCONFIGURED: 'ros2 lifecycle set <node> configure, then activate',
    LifecycleState.INACTIVE: 'ros2 lifecycle set <node> activate',
    LifecycleState.FINALIZED: 'it has shut down: start it again',
}
#: ``format`` of the JSON on ``trial/schedule``.
SCHEDULE_FORMAT = 'cdsm_ros/trial_schedule/1'
#: QoS of ``trial/schedule``: one latched message, so a late subscriber (a recorder) gets it.
SCHEDULE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)


def schedule_json(schedule: Schedule, start_time_ns: int) -> str:
    """Return the JSON text published on ``trial/schedule`` for one played trial.

    Parameters
    ----------
    schedule : Schedule
        The schedule being played.
    start_time_ns : int
        The trial's start (time 0 of the schedule) on the runner's clock [ns].

    Returns
    -------
    str
        ``{"format", "name", "start_time_ns", "duration_s", "steps": [{"label", "kind",
        "target", "angles_rad", "ramp_begin_s", "ramp_end_s", "hold_begin_s",
        "hold_end_s"}, ...]}``; ``target`` is in the unit of the step's topic (motor
        angles [rad] or cable lengths [m]), times are seconds from the start.
    """
    steps = []
    for i, step in enumerate(schedule.trial.steps):
        begin = schedule.begin_of(i + 1)
        steps.append({'label': step.label, 'kind': step.kind,
                      'target': [float(v) for v in step.values],
                      'angles_rad': [float(v) for v in step.angles],
                      'ramp_begin_s': begin, 'ramp_end_s': begin + step.ramp_time,
                      'hold_begin_s': begin + step.ramp_time,
                      'hold_end_s': begin + step.ramp_time + step.hold_time})
    return json.dumps({'format': SCHEDULE_FORMAT, 'name': schedule.trial.name,
                       'start_time_ns': int(start_time_ns), 'duration_s': schedule.duration,
                       'steps': steps})


class RunnerState(str, enum.Enum):
    """What a :class:`TrialRunner` is doing (a str: ``RunnerState.DONE == 'done'``)."""

    WAITING = 'waiting'         # for the actuator: subscribed, active, enabled, measured
    PLAYING = 'playing'         # publishing the schedule's setpoints
    FINISHING = 'finishing'     # after the last setpoint: one more /diagnostics message
    DONE = 'done'               # the whole trial was played
    FAILED = 'failed'           # refused or stopped: see TrialRunner.error

    def __str__(self) -> str:
        return self.value


class TrialRunner(Node):
    """Play one trial (see the module docstring).

    Parameters
    ----------
    node_name : str
        ROS node name.
    trial : Trial, optional
        An already validated trial (then ``trial_file`` is not read).
    on_progress : callable, optional
        Called with each :class:`~cdsm_ros.trials.Setpoint` published.
    before_log : callable, optional
        Called (no arguments) before the runner logs that the trial failed or was done, so a
        progress line rewritten in place can be ended first.
    ready : callable, optional
        Extra start condition (e.g. a recorder has subscribed), polled while waiting.
    **kwargs
        Passed to ``rclpy.node.Node``.

    Raises
    ------
    TrialError
        The trial file is refused (no motor has moved).
    """

    def __init__(self, node_name: str = 'trial_runner', trial: Optional[Trial] = None,
                 on_progress: Optional[Callable[[Setpoint], None]] = None,
                 ready: Optional[Callable[[], bool]] = None,
                 before_log: Optional[Callable[[], None]] = None, **kwargs):
        super().__init__(node_name, **kwargs)
        self._before_log = before_log
        try:
            self._setup(trial, on_progress, ready)
        except Exception:
            self.destroy_node()       # nothing half-open stays behind a refused trial
            raise

    def _setup(self, trial: Optional[Trial], on_progress, ready) -> None:
        own = declare_spec(self, TRIAL_RUNNER)
        trial_file = own['trial_file']
        self.publish_rate = own['publish_rate']
        self.start_timeout = own['start_timeout']
        self.state_timeout = own['state_timeout']
        self.state_max_age = own['state_max_age']
        self.actuator_name = own['actuator_name']
        self.min_subscribers = own['min_subscribers']
        # The actuator's diagnostics carry its fully qualified name; a relative
        # actuator_name is in this node's namespace, as a topic name would be.
        ns = self.get_namespace().rstrip('/')
        self._actuator_fqn = (self.actuator_name if self.actuator_name.startswith('/')
                              else f'{ns}/{self.actuator_name}')
        params = declare_actuation_parameters(self, LIMIT_PARAMS)
        params.update(declare_robot_parameters(self, read_only=True))
        self.limits = TrialLimits.from_params(params)
        if trial is None:
            if not trial_file:
                raise TrialError('parameter trial_file is empty: name a trial YAML '
                                 '(e.g. config/trials/circle.yaml)')
            trial = load_trial(trial_file, self.limits)
        self.trial = trial
        Schedule(trial, self.limits)          # ramp speeds from the zero angles: refuse early
        self._on_progress = on_progress
        self._ready = ready
        kinds = {s.kind for s in trial.steps}
        self._pubs: Dict[str, object] = {
            kind: self.create_publisher(Float64MultiArray, TOPIC_OF[kind], 10)
            for kind in (MOTOR_ANGLES, CABLE_LENGTHS) if kind in kinds}
        # Created now, so a recorder discovers it before the start; published at the start.
        self._schedule_pub = self.create_publisher(String, TRIAL_SCHEDULE, SCHEDULE_QOS)
        # motor name -> (position [rad], receive time [s]); only recent values start a ramp.
        self._measured: Dict[str, Tuple[float, float]] = {}
        self.create_subscription(JointState, MOTOR_STATES, self._on_states, 10)
        # The actuator's latest statuses with a bus status (so, configured), typed, with
        # their receive time.
        self._status: Optional[ActuatorStatus] = None
        self._other_actuators: List[str] = []
        self._refused_at_start: Optional[int] = None
        self._done_at: Optional[float] = None
        self.create_subscription(DiagnosticArray, DIAGNOSTICS, self._on_diagnostics, 10)
        # The actuator's lifecycle state: asked once (~/get_state), then followed on
        # ~/transition_event (an answer older than the last event does not count).
        self.actuator_lifecycle: Optional[LifecycleState] = None
        self._transitions = 0
        self._get_state = self.create_client(GetState, f'{self._actuator_fqn}/get_state')
        self._get_state_call = None
        self.create_subscription(TransitionEvent, f'{self._actuator_fqn}/transition_event',
                                 self._on_transition, 10)
        self.schedule: Optional[Schedule] = None
        self.state = RunnerState.WAITING
        self.error: Optional[str] = None
        self.last: Optional[Setpoint] = None
        self.published = 0
        self._created = self._now()
        self._subscribed_at: Optional[float] = None
        self._t0 = 0.0
        self._timer = self.create_timer(1.0 / self.publish_rate, self._tick)
        self.get_logger().info(f'trial {trial.name!r}: {len(trial.steps)} steps, '
                               f'{trial.duration:.1f} s; waiting for the actuator')

    # --- state -----------------------------------------------------------------------------

    @property
    def done(self) -> bool:
        """True once the trial has been played or has failed."""
        return self.state in (RunnerState.DONE, RunnerState.FAILED)

    @property
    def ok(self) -> bool:
        """True when the whole trial was played."""
        return self.state is RunnerState.DONE

    @property
    def command_topics(self) -> List[str]:
        """Fully qualified names of the command topics this trial publishes on."""
        return [p.topic_name for p in self._pubs.values()]

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_states(self, msg: JointState) -> None:
        now = self._now()
        for name, position in zip(msg.name, msg.position):
            self._measured[name] = (float(position), now)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        parsed = parse_statuses(msg.status, self._actuator_fqn, self._now())
        if parsed is None:
            self._other_actuators.extend(a for a in actuators_in(msg.status)
                                         if a not in self._other_actuators)
            return
        if parsed.bus is None:
            return          # not configured: the lifecycle state says why
        self._status = parsed
        if self.state in (RunnerState.PLAYING, RunnerState.FINISHING):
            self._check_playing()

    def _on_transition(self, msg: TransitionEvent) -> None:
        self._transitions += 1
        self.actuator_lifecycle = state = LifecycleState.parse(msg.goal_state.label)
        if self.state in (RunnerState.PLAYING, RunnerState.FINISHING) and \
                state is not LifecycleState.ACTIVE:
            self._left_active(f'transition {msg.transition.label!r} to {state}')

    def _left_active(self, how: str) -> None:
        self._fail(f'the actuator {self.actuator_name!r} left the active lifecycle state '
                   f'while the trial played ({self._where()}; {how}): the rest of the trial '
                   'was not played')

    def _ask_lifecycle(self) -> None:
        if self._get_state_call is not None or not self._get_state.service_is_ready():
            return
        asked = self._transitions
        self._get_state_call = self._get_state.call_async(GetState.Request())

        def answered(future) -> None:
            response = future.result()
            if response is not None and self._transitions == asked:
                self.actuator_lifecycle = LifecycleState.parse(response.current_state.label)
        self._get_state_call.add_done_callback(answered)

    def _check_playing(self) -> None:
        bus, safety = self._status.bus, self._status.safety
        refused, received = bus.refused_commands, self._status.received
        lifecycle = self._status.lifecycle
        if lifecycle is not None and lifecycle.state not in (None, LifecycleState.ACTIVE):
            # A deactivation disables the drives: its status may come before its transition
            # event (another topic), and the lifecycle is the reason.
            self._left_active(f'{lifecycle.state} on /diagnostics')
        elif bus.enabled is False:
            why = (f'it went to its safe state: {safety.reason}'
                   if safety is not None and safety.state is RobotState.SAFE
                   else '~/stop or ~/enable false?')
            self._fail(f'the actuator {self.actuator_name!r} disabled its drives while the '
                       f'trial played ({self._where()}; {why}): the rest of the trial was '
                       'not played')
        elif refused is not None and self._refused_at_start is not None \
                and refused > self._refused_at_start:
            self._fail(f'the actuator {self.actuator_name!r} refused '
                       f'{refused - self._refused_at_start} command(s) while the trial played '
                       f'(refused_commands {self._refused_at_start} -> {refused}, '
                       f'{self._where()}): see its log for why')
        elif self.state is RunnerState.FINISHING and received > self._done_at:
            self._finish()

    def _where(self) -> str:
        return 'before the first setpoint' if self.last is None else f'at {self.last.label}'

    def _fail(self, reason: str) -> None:
        if self.done:
            return
        self.state, self.error = RunnerState.FAILED, reason
        self._timer.cancel()
        self._log_begins()
        self.get_logger().error(reason)

    def _log_begins(self) -> None:
        if self._before_log is not None:
            self._before_log()

    # --- playing ---------------------------------------------------------------------------

    def _subscribed(self) -> bool:
        return all(p.get_subscription_count() >= self.min_subscribers
                   for p in self._pubs.values())

    def _tick(self) -> None:
        now = self._now()
        if self.state is RunnerState.WAITING:
            self._wait(now)
        if self.state is RunnerState.FINISHING:
            if now - self._done_at > self.state_timeout:
                self._fail(f'no /diagnostics from the actuator {self.actuator_name!r} within '
                           f'state_timeout = {self.state_timeout:g} s after the last setpoint: '
                           'cannot tell whether it accepted the last commands')
            return
        if self.state is not RunnerState.PLAYING:
            return
        sp = self.schedule.at(now - self._t0)
        msg = Float64MultiArray()
        msg.data = [float(v) for v in sp.values]
        self._pubs[sp.kind].publish(msg)
        self.published += 1
        if self.last is None or sp.step != self.last.step:
            self.get_logger().debug(f'{sp.label}: {sp.kind} {msg.data}')
        self.last = sp
        if self._on_progress is not None:
            self._on_progress(sp)
        if sp.phase is Phase.DONE:
            # Done once a diagnostics message received after the last setpoint shows it
            # accepted (refused_commands unchanged).
            self.state, self._done_at = RunnerState.FINISHING, now

    def _finish(self) -> None:
        self.state = RunnerState.DONE
        self._timer.cancel()
        self._log_begins()
        self.get_logger().info(f'trial {self.trial.name!r} done: {self.published} '
                               'setpoints published')

    def _wait(self, now: float) -> None:
        if not (self._subscribed() and (self._ready is None or self._ready())):
            if now - self._created > self.start_timeout:
                topics = ', '.join(TOPIC_OF[k] for k in self._pubs)
                self._fail(f'no actuator after {self.start_timeout:g} s: nothing subscribes '
                           f'to {topics} (is the suite running, in the same ROS_DOMAIN_ID '
                           'and namespace?)')
            return
        if self._subscribed_at is None:
            self._subscribed_at = now
        waited = now - self._subscribed_at
        timed_out = waited >= self.state_timeout
        self._ask_lifecycle()
        lifecycle = self.actuator_lifecycle
        if lifecycle in _NOT_ACTIVE:
            self._fail(f'the actuator {self.actuator_name!r} is {lifecycle} (lifecycle state), '
                       f'not active: it would refuse every command; {_NOT_ACTIVE[lifecycle]}'
                       .replace('<node>', self._actuator_fqn))
            return
        if self._status is None:
            if timed_out:
                others = (f'; /diagnostics has {self._other_actuators} (set actuator_name)'
                          if self._other_actuators else '')
                name = status_name(self._actuator_fqn, BusStatus.SHORT)
                self._fail(f'no /diagnostics status {name!r} from '
                           f'the actuator within state_timeout = {self.state_timeout:g} s (it '
                           'publishes one every actuation.diagnostics_period): cannot tell '
                           f'whether it accepts commands{others}')
            return
        if lifecycle is not LifecycleState.ACTIVE:
            if timed_out:
                self._fail(f'the actuator {self.actuator_name!r} is not active after '
                           f'state_timeout = {self.state_timeout:g} s: '
                           + (f'still {lifecycle} (lifecycle state)' if lifecycle else
                              f'no answer from {self._get_state.srv_name} (lifecycle_msgs/'
                              'GetState): is it a cdsm_ros actuator_node?'))
            return
        enabled, refused = self._status.bus.enabled, self._status.bus.refused_commands
        if enabled is not True:
            shown = {True: 'true', False: 'false', None: '?'}[enabled]
            self._fail(f'the actuator {self.actuator_name!r} reports its drives disabled '
                       f'(enabled = {shown!r}): it would refuse every command; call '
                       f'~/enable first (ros2 service call /{self.actuator_name}/enable '
                       "std_srvs/srv/SetBool '{data: true}')")
            return
        names = list(self.limits.spool.names)
        recent = {n: self._measured[n][0] for n in names if n in self._measured
                  and now - self._measured[n][1] <= self.state_max_age}
        have = len(recent) == len(names)
        if not have and not timed_out:
            return
        start = None
        if have:
            bad = [n for n in names if not math.isfinite(recent[n])]
            if bad:
                self._fail(f'motor_states reports {bad[0]} at {recent[bad[0]]!r} rad: the '
                           'first ramp cannot start from a motor angle that is not finite '
                           '(is the encoder working?)')
                return
            start = np.array([recent[n] for n in names])
        else:
            missing = [n for n in names if n not in recent]
            self.get_logger().warning(f'no recent motor_states for {missing} (within '
                                      f'state_max_age = {self.state_max_age:g} s): the first '
                                      'ramp starts from the zero angles')
        try:
            self.schedule = Schedule(self.trial, self.limits, start)
        except ValueError as exc:           # TrialError: a ramp too fast from the start
            self._fail(str(exc))
            return
        self._refused_at_start = refused
        self.state, self._t0 = RunnerState.PLAYING, now
        self._schedule_pub.publish(String(data=schedule_json(
            self.schedule, int(round(now * 1e9)))))

    def wait(self, executor, timeout: Optional[float] = None) -> bool:
        """Spin ``executor`` until :attr:`done` (or ``timeout`` s of wall time); return ok."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while not self.done and (deadline is None or time.monotonic() < deadline):
            executor.spin_once(timeout_sec=0.05)
        return self.ok


#: The parameters as the node declares them, for ``trial_runner --help`` (a test compares
#: them with the node's declarations).
HELP_PARAMETERS = {'trial_runner': [
    *spec_parameter_docs(TRIAL_RUNNER),
    *actuation_parameter_docs(LIMIT_PARAMS),
    *robot_parameter_docs(read_only=True),
]}


def main(args: Optional[List[str]] = None) -> int:
    """Play ``trial_file`` and exit: 0 when played or stopped, 1 when refused or failed.

    Ctrl-C or SIGTERM stops the trial at once (the actuator holds the last setpoint) and
    exits 0 after a clean shutdown. ``--help`` prints the usage and exits 0; an unknown
    argument before ``--ros-args`` exits 2.
    """
    def finish(rt: Runtime) -> int:
        node = rt.nodes[0]
        if not node.done:
            where = f'at {node.last.progress()}' if node.last is not None else \
                'before the first setpoint'
            node.get_logger().warning(f'stopped ({rt.stop.reason}) {where}; the actuator '
                                      'holds the last setpoint')
        return 0 if node.ok or not node.done else 1
    # A refused trial or bad parameters (ParameterException is no ValueError): one FATAL
    # line and status 1 (run's start-up errors).
    return run([TrialRunner], args, command='trial_runner', module=__name__,
               done=lambda nodes: nodes[0].done, period=0.05, finish=finish)
