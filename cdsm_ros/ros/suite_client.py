"""A client of a running suite: the actuator's services, /diagnostics, topics, one move.

What the ``cdsm`` verbs for a running suite (``enable``, ``status``, ``watch``, ``move``, ...)
use instead of ``ros2``, which PyPI does not have. :class:`SuiteClient` owns a fresh rclpy
context (no signal handlers: Ctrl-C is a plain ``KeyboardInterrupt`` in the caller's thread),
one node and one executor, and spins them only while one of its methods waits, each wait
with a deadline. Close it (or use it as a context manager): the node and the context go.

Ctrl-C: while a client is open (in the main thread) SIGINT only sets a flag, and the wait in
progress raises ``KeyboardInterrupt`` between two spins, from Python code. Python's own
handler would raise it wherever the interpreter is, e.g. inside rclpy's conversion of a
message just taken, which then fails with a ``RuntimeError`` ("Unable to convert call
argument") instead.

The actuator's ``/diagnostics`` statuses are read as the typed statuses the actuator writes
(:mod:`cdsm_ros.actuator_status`: one dataclass per status, its fields the keys), so a rename
on the actuator's side renames them here too; a test runs a real
:class:`~cdsm_ros.ros.actuator_node.ActuatorNode` and checks that each key this client reads
(:data:`MOTOR_KEYS`, :data:`BUS_KEYS`, :data:`SAFETY_KEYS`) is published. The actuator's
lifecycle state comes from its ``~/get_state`` service (:meth:`SuiteClient.lifecycle_state`).
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
import math
import os
import signal
import threading
import time
from typing import Callable, Dict, Iterator, List, Optional, Sequence, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped, Vector3Stamped
from lifecycle_msgs.srv import GetState
from nav_msgs.msg import Path
from rcl_interfaces.msg import Log
import rclpy
from rclpy.client import Client
from rclpy.context import Context
from rclpy.exceptions import InvalidNamespaceException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.signals import SignalHandlerOptions
from rclpy.validate_namespace import validate_namespace
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger

from cdsm_ros import topics
from cdsm_ros.actuation.controller import RobotState
from cdsm_ros.actuator_status import actuators_in as _actuators_in
from cdsm_ros.actuator_status import ActuatorStatus, BusStatus, Level, LifecycleState
from cdsm_ros.actuator_status import MotorStatus, parse_statuses, SafetyStatus
from cdsm_ros.tip_status import parse_tip_status, TipControlState, TipControlStatus

#: Node name of the actuator whose services and diagnostics the client uses.
ACTUATOR = 'actuator_node'
#: Node name of the tip controller that ``move_tip`` sends targets to.
TIP_CONTROLLER = 'tip_controller'

#: Keys of the per-motor status ``'<actuator>: <motor name>'`` (all of them).
MOTOR_KEYS = MotorStatus.keys()
#: Name suffix and keys of the bus status ``'<actuator>: can bus'`` that this client reads.
BUS_STATUS = BusStatus.SHORT
BUS_KEYS = ('load_fraction', 'bitrate', 'send_failures', 'refused_commands', 'enabled')
#: Name suffix and keys of the safety status ``'<actuator>: safety'`` that this client reads.
SAFETY_STATUS = SafetyStatus.SHORT
SAFETY_KEYS = ('state', 'reason', 'control_period_p99_s')

#: The actuator's service per verb: (service name, type, SetBool data or None).
ACTUATOR_SERVICES = {
    'enable': ('enable', SetBool, True),
    'disable': ('enable', SetBool, False),
    'stop': ('stop', Trigger, None),
    'zero': ('zero', Trigger, None),
    'clear-errors': ('clear_errors', Trigger, None),
}

#: What ``cdsm watch`` can show: topic -> (message type, relative or absolute name).
WATCH_TOPICS = {
    'tip_pose': (PoseStamped, topics.TIP_POSE),
    'cable_lengths': (JointState, topics.CABLE_LENGTHS),
    'motor_states': (JointState, topics.MOTOR_STATES),
    'configuration': (JointState, topics.CONFIGURATION),
    'diagnostics': (DiagnosticArray, topics.DIAGNOSTICS),
    'backbone': (Path, topics.BACKBONE),
    'tip_measured': (PoseStamped, topics.TIP_MEASURED),
}

#: Move kinds: command topic and the measured topic that shows the target reached.
MOVE_TOPICS = {
    'angles': (topics.MOTOR_COMMANDS, topics.MOTOR_STATES),
    'lengths': (topics.CABLE_LENGTH_COMMANDS, topics.CABLE_LENGTHS),
}

#: A /diagnostics message received this long after a command tells whether the actuator
#: accepted it [s] (delivery and the actuator's command callback take far less).
ACCEPT_MARGIN = 0.1
#: Longest wait [s] for the /rosout line that names why a counted refusal happened.
REASON_WAIT = 0.5
#: Log stamps (the actuator's clock) may lag this client's clock by this much [s].
CLOCK_SLACK = 0.05
#: How long ``status`` waits for the tip once the actuator's diagnostics are in [s].
TIP_GRACE = 1.0
#: How long ``snapshot`` waits for the lifecycle state once the diagnostics are in [s].
LIFECYCLE_GRACE = 3.0


class NoAnswer(TimeoutError):
    """Nothing answered within the timeout; the message names what was tried."""


class BadRequest(ValueError):
    """A request the running suite cannot take (e.g. the wrong number of values)."""


def normalize_namespace(namespace: str) -> str:
    """Return ``namespace`` as an absolute ROS namespace (``''`` and ``'/'``: the root).

    Raises
    ------
    ValueError
        Not a valid ROS namespace (the reason named).
    """
    ns = namespace.strip()
    ns = '/' + ns.strip('/') if ns.strip('/') else '/'
    try:
        validate_namespace(ns)
    except InvalidNamespaceException as exc:
        why = str(exc).splitlines()[0].replace('Invalid namespace: ', '').rstrip(':')
        raise ValueError(f'namespace {namespace!r} is not a valid ROS namespace: {why}') \
            from None
    return ns


# --- plain data ------------------------------------------------------------------------------


@dataclass(frozen=True)
class TipPose:
    """The tip: position [m] and orientation (x, y, z, w) in ``frame_id``."""

    frame_id: str
    position: Tuple[float, float, float]
    orientation: Tuple[float, float, float, float]


@dataclass(frozen=True)
class Snapshot:
    """What :meth:`SuiteClient.snapshot` received (None: nothing came in time)."""

    status: Optional[ActuatorStatus]
    tip: Optional[TipPose]
    others: List[str]
    lifecycle: Optional[LifecycleState]


@dataclass(frozen=True)
class ServiceAnswer:
    """A service's answer: the fully qualified service name, success, message."""

    service: str
    success: bool
    message: str


@dataclass(frozen=True)
class MoveResult:
    """How a move ended.

    Attributes
    ----------
    outcome : str
        ``'reached'``, ``'refused'`` (the actuator refused the command, or disabled its
        drives during the move) or ``'timeout'``.
    reason : str
        Why it was refused ('' otherwise).
    names : tuple of str
        The motors (angles) or cables (lengths), in command order.
    measured : tuple of float
        The last measured values, SI, NaN where none was received after the command.
    elapsed : float
        Seconds from the command to the end.
    """

    outcome: str
    reason: str
    names: Tuple[str, ...]
    measured: Tuple[float, ...]
    elapsed: float


def parse_diagnostics(msg: DiagnosticArray, actuator: str,
                      received: float = 0.0) -> Optional[ActuatorStatus]:
    """Pick the statuses of ``actuator`` (fully qualified name) out of ``msg``, typed.

    Returns None when ``msg`` has none of them (see
    :func:`cdsm_ros.actuator_status.parse_statuses`).
    """
    return parse_statuses(msg.status, actuator, received)


def actuators_in(msg: DiagnosticArray) -> List[str]:
    """Fully qualified names of the actuators with a lifecycle or bus status in ``msg``."""
    return _actuators_in(msg.status)


def tip_of(msg: PoseStamped) -> TipPose:
    """Return the tip pose of a ``tip_pose`` message."""
    p, q = msg.pose.position, msg.pose.orientation
    return TipPose(msg.header.frame_id, (p.x, p.y, p.z), (q.x, q.y, q.z, q.w))


# --- one-line summaries of messages (cdsm watch) ---------------------------------------------


def _mm(p) -> str:
    return f'x={p.x * 1e3:.2f} y={p.y * 1e3:.2f} z={p.z * 1e3:.2f} mm'


def summarize(topic: str, msg) -> str:
    """Return a compact one-line text of a message of one of :data:`WATCH_TOPICS`."""
    if topic == 'tip_pose':
        return _mm(msg.pose.position)
    if topic == 'tip_measured':                 # in the tracker's frame, not the base
        return f'{_mm(msg.pose.position)} in {msg.header.frame_id}'
    if topic == 'backbone':
        if not msg.poses:
            return 'no poses'
        return (f'{len(msg.poses)} poses, tip {_mm(msg.poses[-1].pose.position)}'
                f' in {msg.header.frame_id}')
    if topic == 'diagnostics':
        groups: Dict[str, List[str]] = {}
        for s in msg.status:
            owner, sep, short = s.name.rpartition(': ')
            text = f'{short if sep else s.name} {Level.of(s.level) or s.level}'
            groups.setdefault(owner, []).append(f'{text} {s.message}'.rstrip())
        return ' || '.join((f'{owner}: ' if owner else '') + ' | '.join(items)
                           for owner, items in groups.items()) or 'no statuses'
    # JointState topics: name=value pairs (position).
    unit = {'cable_lengths': ' m', 'motor_states': ' rad'}.get(topic, '')
    digits = '{:.6f}' if unit else '{:.6g}'
    names = list(msg.name) or [f'[{i}]' for i in range(len(msg.position))]
    return ' '.join(f'{n}={digits.format(v)}' for n, v in zip(names, msg.position)) + unit


# --- the client ------------------------------------------------------------------------------


class SuiteClient:
    """A node of its own in a fresh context, to talk to a running suite.

    Parameters
    ----------
    namespace : str
        The suite's namespace (``''`` or ``'/'``: the root).
    actuator : str
        The actuator's node name in that namespace.

    Raises
    ------
    ValueError
        ``namespace`` is not a valid ROS namespace (nothing was started).
    """

    def __init__(self, namespace: str = '', actuator: str = ACTUATOR) -> None:
        self.namespace = normalize_namespace(namespace)
        self.actuator = (f'{self.namespace.rstrip("/")}/{actuator}')
        self.context = Context()
        self._interrupted = threading.Event()
        self._previous_sigint = None
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = None
        self.executor = None
        try:
            if threading.current_thread() is threading.main_thread():
                previous = signal.signal(signal.SIGINT, self._on_sigint)
                # None: a handler not set from Python; the default is the closest to it.
                self._previous_sigint = signal.SIG_DFL if previous is None else previous
            self.node = Node(f'cdsm_cli_{os.getpid()}_{id(self):x}', namespace=self.namespace,
                             context=self.context, start_parameter_services=False,
                             enable_rosout=False)
            self.executor = SingleThreadedExecutor(context=self.context)
            self.executor.add_node(self.node)
        except BaseException:
            self.close()
            raise

    # --- lifetime --------------------------------------------------------------------------

    def _on_sigint(self, signum, frame) -> None:
        self._interrupted.set()            # only a flag: spin_until raises KeyboardInterrupt

    def close(self) -> None:
        """Destroy the node and the executor, shut the context down (idempotent).

        Then Python's SIGINT handler (or the one before) is back.
        """
        executor, self.executor = self.executor, None
        node, self.node = self.node, None
        try:
            if executor is not None:
                executor.shutdown(timeout_sec=1.0)
            if node is not None:
                node.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.context)
            previous, self._previous_sigint = self._previous_sigint, None
            if previous is not None:
                signal.signal(signal.SIGINT, previous)

    def __enter__(self) -> 'SuiteClient':
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    # --- waiting ---------------------------------------------------------------------------

    def spin_until(self, done: Callable[[], object], deadline: Optional[float]) -> bool:
        """Spin until ``done()`` is true (return True) or ``time.monotonic()`` >= deadline.

        Raises ``KeyboardInterrupt`` on Ctrl-C (see the module docstring).
        """
        while not done():
            if self._interrupted.is_set():
                raise KeyboardInterrupt
            now = time.monotonic()
            if deadline is not None and now >= deadline:
                return bool(done())
            step = 0.05 if deadline is None else max(0.0, min(0.05, deadline - now))
            self.executor.spin_once(timeout_sec=step)
        return True

    # --- services --------------------------------------------------------------------------

    @contextmanager
    def _for_request(self, *entities) -> Iterator[None]:
        """Destroy the publishers, clients and subscriptions of one request when it ends."""
        try:
            yield
        finally:
            for entity in entities:
                if isinstance(entity, Publisher):
                    self.node.destroy_publisher(entity)
                elif isinstance(entity, Client):
                    self.node.destroy_client(entity)
                else:
                    self.node.destroy_subscription(entity)

    def call_service(self, name: str, srv_type, request, timeout: float):
        """Call service ``name`` (relative to the namespace); return the response.

        Raises
        ------
        NoAnswer
            No such service within ``timeout`` s, or no response within it.
        """
        deadline = time.monotonic() + timeout
        client = self.node.create_client(srv_type, name)
        with self._for_request(client):
            if not self.spin_until(client.service_is_ready, deadline):
                raise NoAnswer(f'no service {client.srv_name} within {timeout:g} s')
            future = client.call_async(request)
            if not self.spin_until(future.done, deadline):
                raise NoAnswer(f'{client.srv_name} did not answer within {timeout:g} s')
            return future.result()

    def actuator_service(self, verb: str, timeout: float) -> ServiceAnswer:
        """Call the actuator's service for ``verb`` (a key of :data:`ACTUATOR_SERVICES`)."""
        service, srv_type, data = ACTUATOR_SERVICES[verb]
        request = srv_type.Request()
        if data is not None:
            request.data = data
        name = f'{self.actuator}/{service}'
        response = self.call_service(name, srv_type, request, timeout)
        return ServiceAnswer(name, bool(response.success), response.message)

    def lifecycle_state(self, timeout: float) -> Optional[LifecycleState]:
        """Ask the actuator's lifecycle state (its ``~/get_state``); None: no answer in time."""
        try:
            response = self.call_service(f'{self.actuator}/get_state', GetState,
                                         GetState.Request(), timeout)
        except NoAnswer:
            return None
        return LifecycleState.parse(response.current_state.label)

    # --- diagnostics and the tip -----------------------------------------------------------

    def _diagnostics_sub(self, store: Callable[[DiagnosticArray], None]):
        return self.node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, store, 10)

    def status(self, timeout: float) -> Tuple[Optional[ActuatorStatus], Optional[TipPose],
                                              List[str]]:
        """Wait for the actuator's diagnostics and the tip; return what arrived.

        Returns ``(status, tip, other actuators seen)``; it waits for the tip at most
        :data:`TIP_GRACE` s after the diagnostics (no tip is published while a drive is in
        doubt), and returns at ``timeout`` with whatever came.
        """
        snap = self.snapshot(timeout, lifecycle=False)
        return snap.status, snap.tip, snap.others

    def snapshot(self, timeout: float, lifecycle: bool = True) -> 'Snapshot':
        """Wait for the diagnostics, the tip and (``lifecycle``) the lifecycle state at once.

        As :meth:`status`; the actuator's ``~/get_state`` is asked as soon as it is
        discovered, and waited for at most :data:`LIFECYCLE_GRACE` s after the diagnostics.
        """
        got: Dict[str, object] = {}
        others: List[str] = []
        client = self.node.create_client(GetState, f'{self.actuator}/get_state') \
            if lifecycle else None
        calls: List[object] = []

        def on_diag(msg: DiagnosticArray) -> None:
            parsed = parse_diagnostics(msg, self.actuator, time.monotonic())
            if parsed is not None:
                got['status'] = parsed                    # the latest
                got.setdefault('first', parsed.received)
            else:
                others.extend(a for a in actuators_in(msg) if a not in others)

        def on_tip(msg: PoseStamped) -> None:
            got['tip'] = tip_of(msg)

        def answered() -> bool:
            if client is None:
                return True
            if not calls and client.service_is_ready():
                calls.append(client.call_async(GetState.Request()))
            return bool(calls) and calls[0].done()

        subs = [self._diagnostics_sub(on_diag),
                self.node.create_subscription(PoseStamped, topics.TIP_POSE, on_tip, 10)]
        with self._for_request(*subs, *([client] if client is not None else [])):
            deadline = time.monotonic() + timeout

            def done() -> bool:
                known = answered()
                if 'status' in got and 'tip' in got and known:
                    return True
                if 'first' not in got:
                    return False
                waited = time.monotonic() - got['first']
                return waited > TIP_GRACE and (known or waited > LIFECYCLE_GRACE)
            self.spin_until(done, deadline)
        state = None
        if calls and calls[0].done() and calls[0].result() is not None:
            state = LifecycleState.parse(calls[0].result().current_state.label)
        return Snapshot(got.get('status'), got.get('tip'), others, state)

    def wait_diagnostics(self, timeout: float) -> ActuatorStatus:
        """Wait for the actuator's next /diagnostics statuses and return them.

        Raises
        ------
        NoAnswer
            None within ``timeout`` s (the message names the actuators seen instead).
        """
        got: List[ActuatorStatus] = []
        others: List[str] = []

        def on_diag(msg: DiagnosticArray) -> None:
            parsed = parse_diagnostics(msg, self.actuator, time.monotonic())
            if parsed is not None:
                got.append(parsed)
            else:
                others.extend(a for a in actuators_in(msg) if a not in others)
        with self._for_request(self._diagnostics_sub(on_diag)):
            if not self.spin_until(lambda: got, time.monotonic() + timeout):
                raise NoAnswer(self.no_diagnostics(timeout, others))
        return got[0]

    def no_diagnostics(self, timeout: float, others: Sequence[str]) -> str:
        """Say that no /diagnostics came from the actuator within ``timeout`` s."""
        seen = (f' (/diagnostics has {", ".join(others)} instead: --namespace?)'
                if others else '')
        return (f'no /diagnostics status from {self.actuator} within {timeout:g} s{seen}')

    # --- topics ----------------------------------------------------------------------------

    def watch(self, topic: str, callback: Callable[[str, Optional[float], float], None],
              count: Optional[int] = None, idle_timeout: Optional[float] = None) -> int:
        """Call ``callback(summary, stamp, receive time)`` for each message on ``topic``.

        ``topic`` is a key of :data:`WATCH_TOPICS`; ``summary`` is :func:`summarize`'s line,
        ``stamp`` the header stamp [s] (None if zero), the receive time is
        ``time.monotonic()``. Returns the number of messages after ``count`` of them; runs
        until Ctrl-C (``KeyboardInterrupt``) otherwise.

        Raises
        ------
        NoAnswer
            ``idle_timeout`` s passed without a message.
        """
        msg_type, name = WATCH_TOPICS[topic]
        seen = [0, time.monotonic()]

        def on_msg(msg) -> None:
            if count is not None and seen[0] >= count:
                return
            now = time.monotonic()
            seen[0] += 1
            seen[1] = now
            stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            callback(summarize(topic, msg), stamp or None, now)
        sub = self.node.create_subscription(msg_type, name, on_msg, 10)
        with self._for_request(sub):
            while count is None or seen[0] < count:
                deadline = None if idle_timeout is None else seen[1] + idle_timeout
                if not self.spin_until(lambda n=seen[0]: seen[0] > n or (
                        count is not None and seen[0] >= count), deadline):
                    raise NoAnswer(f'no message on {sub.topic_name} for {idle_timeout:g} s')
        return seen[0]

    # --- one move --------------------------------------------------------------------------

    def move(self, kind: str, values: Sequence[float], tolerance: float,
             timeout: float) -> MoveResult:
        """Command ``values`` once and wait until the measurements show them.

        Parameters
        ----------
        kind : str
            ``'angles'`` (motor_commands [rad], watched on motor_states) or ``'lengths'``
            (cable_length_commands [m], watched on cable_lengths).
        values : sequence of float
            One per motor, in the actuator's motor order, SI units.
        tolerance : float
            Largest difference, per motor, that counts as reached (rad or m).
        timeout : float
            Seconds for all of it: the actuator to appear, the motors to arrive.

        Returns
        -------
        MoveResult
            ``reached`` once every measured value is within ``tolerance`` of its target
            and a /diagnostics message received :data:`ACCEPT_MARGIN` s or more after the
            command shows it accepted (the actuator's ``refused_commands`` unchanged);
            ``refused`` when that count grows, the actuator logs the refusal on /rosout, or
            its drives become disabled; ``timeout`` otherwise.

        Raises
        ------
        NoAnswer
            No actuator subscribed to the command topic, or sent /diagnostics, within
            ``timeout`` (nothing was published).
        BadRequest
            ``len(values)`` is not the actuator's number of motors (nothing was published).
        """
        command_topic, state_topic = MOVE_TOPICS[kind]
        start = time.monotonic()
        deadline = start + timeout
        target = [float(v) for v in values]
        diags: List[ActuatorStatus] = []
        others: List[str] = []
        states: List[Tuple[float, Dict[str, float], List[str]]] = []
        refusals: List[Tuple[float, str]] = []
        logger = self.actuator.lstrip('/').replace('/', '.')
        prefix = f'{command_topic}: command refused ('

        def on_diag(msg: DiagnosticArray) -> None:
            parsed = parse_diagnostics(msg, self.actuator, time.monotonic())
            if parsed is not None:
                diags.append(parsed)
            else:
                others.extend(a for a in actuators_in(msg) if a not in others)

        def on_state(msg: JointState) -> None:
            states.append((time.monotonic(), dict(zip(msg.name, msg.position)),
                           list(msg.name)))
            del states[:-1]

        sent_wall = [math.inf]

        def on_log(msg: Log) -> None:
            # A new subscription can be handed the log's history (rosout keeps 10 s of it):
            # only a refusal logged after the command counts.
            stamp = msg.stamp.sec + msg.stamp.nanosec * 1e-9
            if msg.name == logger and msg.msg.startswith(prefix) and \
                    stamp >= sent_wall[0] - CLOCK_SLACK:
                reason = msg.msg[len(prefix):].rsplit('); ', 1)[0]
                refusals.append((time.monotonic(), reason))

        pub = self.node.create_publisher(Float64MultiArray, command_topic, 10)
        subs = [self._diagnostics_sub(on_diag),
                self.node.create_subscription(JointState, state_topic, on_state, 10),
                self.node.create_subscription(Log, '/rosout', on_log, 100)]
        with self._for_request(pub, *subs):
            if not self.spin_until(lambda: self._subscribed(pub), deadline):
                raise NoAnswer(f'{self.actuator} does not subscribe to {pub.topic_name} '
                               f'(waited {timeout:g} s)')
            if not self.spin_until(lambda: diags and diags[-1].bus is not None, deadline):
                raise NoAnswer(self.no_diagnostics(timeout, others))
            baseline = diags[-1]
            motor_names = [m.name for m in baseline.motors]
            if len(target) != len(motor_names):
                what = 'angle' if kind == 'angles' else 'cable length'
                raise BadRequest(f'got {len(target)} {what}(s), the actuator {self.actuator} '
                                 f'has {len(motor_names)} motors ({", ".join(motor_names)})')
            refused_before = baseline.bus.refused_commands
            del diags[:], refusals[:], states[:]
            sent_wall[0] = time.time()
            pub.publish(Float64MultiArray(data=target))
            sent = time.monotonic()

            def names() -> List[str]:
                # motor_states: the motors' names; cable_lengths: the cables', same order.
                if kind == 'angles' or not states:
                    return motor_names
                return states[-1][2] if len(states[-1][2]) == len(target) else motor_names

            def measured() -> List[float]:
                if not states:
                    return [math.nan] * len(target)
                return [states[-1][1].get(n, math.nan) for n in names()]

            def result(outcome: str, reason: str = '') -> MoveResult:
                return MoveResult(outcome, reason, tuple(names()), tuple(measured()),
                                  time.monotonic() - sent)

            reached_at: List[float] = []
            counted: List[float] = []

            def verdict() -> Optional[MoveResult]:
                if refusals:
                    return result('refused', refusals[0][1])
                late = [d for d in diags if d.received >= sent + ACCEPT_MARGIN]
                for d in diags:
                    if d.bus is not None and refused_before is not None and \
                            d.bus.refused_commands is not None and \
                            d.bus.refused_commands > refused_before:
                        # The count can arrive before the /rosout line with the reason:
                        # give that line a moment before settling for the count alone.
                        counted.append(time.monotonic())
                        if time.monotonic() - counted[0] < REASON_WAIT:
                            return None
                        return result('refused', f'the actuator refused the command '
                                      f'(refused_commands {refused_before} -> '
                                      f'{d.bus.refused_commands}; see its log for why)')
                for d in late:
                    if d.bus is not None and d.bus.enabled is False:
                        why = (d.safety.reason if d.safety is not None and d.safety.state is
                               RobotState.SAFE else 'its drives are disabled')
                        return result('refused', f'the actuator disabled its drives during '
                                      f'the move: {why}')
                if all(abs(m - t) <= tolerance for m, t in zip(measured(), target)):
                    if not reached_at:
                        reached_at.append(time.monotonic())
                    if any(d.received >= max(sent + ACCEPT_MARGIN, reached_at[0])
                           for d in late):
                        return result('reached')
                return None
            outcome: List[MoveResult] = []

            def done() -> bool:
                v = verdict()
                if v is not None:
                    outcome.append(v)
                return bool(outcome)
            if self.spin_until(done, deadline):
                return outcome[0]
            return result('timeout')

    def move_tip(self, position: Sequence[float], frame: str, timeout: float,
                 tolerance: Optional[float] = None) -> MoveResult:
        """Send one tip target to the tip controller and wait until it is there or refused.

        Parameters
        ----------
        position : sequence of float, length 3
            Target tip position [m] in ``frame``.
        frame : str
            ``header.frame_id`` of the target (the controller's base frame).
        timeout : float
            Seconds for all of it: the controller to appear, the tip to arrive.
        tolerance : float, optional
            Also reached once ``tip_target_error`` is within this [m] (default: only the
            controller's own ``tolerance`` parameter, its ``reached`` state).

        Returns
        -------
        MoveResult
            ``names`` x, y, z and ``measured`` the tip [m] (the controller's when reached,
            else target minus the latest ``tip_target_error``; NaN before one came);
            ``reached`` when the controller's status for this target says ``reached``,
            ``refused`` when it refuses, aborts or releases it (the reason), ``timeout``
            otherwise.

        Raises
        ------
        NoAnswer
            No tip controller subscribed to ``tip_target``, or sent its status, within
            ``timeout`` (nothing was published).
        """
        start = time.monotonic()
        deadline = start + timeout
        target = tuple(float(v) for v in position)
        controller = f'{self.namespace.rstrip("/")}/{TIP_CONTROLLER}'
        statuses: List[TipControlStatus] = []
        errors: List[Tuple[float, float, float]] = []

        def on_diag(msg: DiagnosticArray) -> None:
            status = parse_tip_status(msg.status, controller)
            if status is not None:
                statuses.append(status)

        def on_error(msg: Vector3Stamped) -> None:
            errors.append((msg.vector.x, msg.vector.y, msg.vector.z))
            del errors[:-1]
        pub = self.node.create_publisher(PointStamped, topics.TIP_TARGET, 10)
        subs = [self._diagnostics_sub(on_diag),
                self.node.create_subscription(Vector3Stamped, topics.TIP_TARGET_ERROR,
                                              on_error, 10)]
        with self._for_request(pub, *subs):
            if not self.spin_until(lambda: pub.get_subscription_count() > 0, deadline):
                raise NoAnswer(f'no {controller} subscribes to {pub.topic_name} (waited '
                               f'{timeout:g} s): is the suite running, with its tip controller?')
            if not self.spin_until(lambda: statuses, deadline):
                raise NoAnswer(f'no /diagnostics status from {controller} within '
                               f'{timeout:g} s')
            before = statuses[-1].targets or 0
            del statuses[:], errors[:]
            msg = PointStamped()
            msg.header.stamp = self.node.get_clock().now().to_msg()
            msg.header.frame_id = frame
            msg.point.x, msg.point.y, msg.point.z = target
            pub.publish(msg)
            sent = time.monotonic()

            def result(outcome: str, reason: str = '',
                       status: Optional[TipControlStatus] = None) -> MoveResult:
                if status is not None and status.tip is not None:
                    tip = tuple(status.tip)         # the tip the controller judged
                elif errors:
                    tip = tuple(t - e for t, e in zip(target, errors[-1]))
                else:
                    tip = (math.nan,) * 3
                return MoveResult(outcome, reason, ('x', 'y', 'z'), tip,
                                  time.monotonic() - sent)
            outcome: List[MoveResult] = []
            seen: List[bool] = []

            def verdict() -> bool:
                mine = [s for s in statuses if (s.targets or 0) > before]
                if mine and not seen:
                    seen.append(True)
                    del errors[:]         # errors from before this target was taken
                if mine:
                    s = mine[-1]
                    if s.state is TipControlState.REACHED:
                        outcome.append(result('reached', status=s))
                    elif s.state in (TipControlState.REFUSED, TipControlState.ABORTED) or (
                            s.state is TipControlState.IDLE and s.reason):
                        outcome.append(result('refused', s.reason or str(s.state)))
                    elif tolerance is not None and errors and \
                            math.dist(errors[-1], (0.0, 0.0, 0.0)) <= tolerance:
                        outcome.append(result('reached'))
                return bool(outcome)
            if self.spin_until(verdict, deadline):
                return outcome[0]
            return result('timeout')

    def _subscribed(self, pub) -> bool:
        """Tell whether the actuator's subscription to ``pub``'s topic is known and matched."""
        if pub.get_subscription_count() < 1:
            return False
        ns, name = self.actuator.rsplit('/', 1)
        return any(i.node_name == name and i.node_namespace == (ns or '/')
                   for i in self.node.get_subscriptions_info_by_topic(pub.topic_name))
