"""Motors on one CAN bus: commands out, the latest feedback of each motor in.

:class:`MotorBus` owns a ``can.Notifier`` (one receive thread) whose listener decodes frames
through a :class:`~cdsm_ros.actuation.protocols.MotorProtocol` and keeps, under a lock, the
latest :class:`MotorState` of every configured node id. Nothing here blocks without a timeout:
sends use ``send_timeout`` and failures are counted, not raised, because the caller's control
loop must go on (a motor that stops answering shows up as stale).

A complete measurement (every motor has sent an encoder frame since the last one) can be
acted on as it arrives: ``on_encoder_cycle`` is called from the receive thread at once, so a
reader need not poll the states at a rate of its own (and miss or repeat measurements). While
none completes (a silent motor), ``overdue_after`` has it called on the frames of the motors
that still answer, so a reader needs no timer for that case either.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import logging
import math
import threading
import time
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence, Tuple, Union

import can
import numpy as np

from cdsm_ros.actuation.errors import ConfigError, MotorBusError, ProtocolError
from cdsm_ros.actuation.protocols import Feedback, get_protocol, MotorProtocol

_log = logging.getLogger(__name__)

NAN = float('nan')


@dataclass(frozen=True)
class MotorState:
    """Latest known state of one motor.

    Attributes
    ----------
    node_id : int
        CAN node id.
    position : float
        Measured position [rad] (NaN before the first encoder frame).
    velocity : float
        Measured velocity [rad/s] (NaN before the first encoder frame).
    axis_state : int
        Protocol axis state code (0 before the first heartbeat).
    enabled : bool
        The drive reports closed-loop control.
    axis_error : int
        Latched error bits reported by the drive (0: none).
    disarm_reason : int
        Reason of the last disarm, when the drive has answered a Get_Error request.
    trajectory_done : bool
        The drive reports its setpoint reached.
    stamp : float
        ``time.monotonic()`` of the last frame of any kind from this motor (NaN: never).
    position_stamp : float
        ``time.monotonic()`` of the last encoder (position) frame (NaN: never).
    heartbeat_stamp : float
        ``time.monotonic()`` of the last heartbeat, the frame that carries the axis state
        (NaN: never).
    """

    node_id: int
    position: float = NAN
    velocity: float = NAN
    axis_state: int = 0
    enabled: bool = False
    axis_error: int = 0
    disarm_reason: int = 0
    trajectory_done: bool = False
    stamp: float = NAN
    position_stamp: float = NAN
    heartbeat_stamp: float = NAN

    def encoder_age(self, now: Optional[float] = None) -> float:
        """Seconds since the last encoder frame (inf: never)."""
        return _since(self.position_stamp, now)

    def heartbeat_age(self, now: Optional[float] = None) -> float:
        """Seconds since the last heartbeat (inf: never)."""
        return _since(self.heartbeat_stamp, now)

    def age(self, now: Optional[float] = None) -> float:
        """Seconds since the older of the last encoder frame and the last heartbeat."""
        now = time.monotonic() if now is None else now
        return max(self.encoder_age(now), self.heartbeat_age(now))

    def is_stale(self, timeout: float, now: Optional[float] = None) -> bool:
        """Tell whether the position is unknown or older than ``timeout`` s.

        Only the encoder frames count here (is the measured position usable?); the safety
        policy (:mod:`cdsm_ros.actuation.safety`) judges the heartbeats separately.
        """
        return self.encoder_age(now) > timeout

    @property
    def faulted(self) -> bool:
        """True when the drive reports an error."""
        return self.axis_error != 0


def _updated(state: MotorState, changes: Dict[str, Any]) -> MotorState:
    """``dataclasses.replace(state, **changes)`` for the receive thread's every frame.

    ``replace`` goes through the generic ``__init__`` (about 10 us a frame here, 1500 frames a
    second at 500 Hz with 3 motors); a copy of the instance dict is about 1 us. ``changes``
    names only fields of :class:`MotorState` (the frozen instance is not mutated).
    """
    new = object.__new__(MotorState)
    new.__dict__.update(state.__dict__, **changes)
    return new


def _since(stamp: float, now: Optional[float]) -> float:
    if math.isnan(stamp):
        return math.inf
    return (time.monotonic() if now is None else now) - stamp


@dataclass(frozen=True)
class BusStats:
    """Counters of a :class:`MotorBus` since it was opened."""

    rx_frames: int
    tx_frames: int
    send_failures: int
    unknown_frames: int
    bad_frames: int
    receive_errors: int


def open_hint(interface: str, channel: str, exc: BaseException) -> str:
    """Say how to fix a CAN interface that does not open (``''`` when there is no advice)."""
    errno = getattr(exc, 'errno', None) or getattr(exc.__cause__, 'errno', None)
    if interface != 'socketcan':
        return ''
    if errno == 97:          # EAFNOSUPPORT: the kernel has no CAN sockets
        return ('; this kernel has no SocketCAN (try `sudo modprobe can_raw`), or run the '
                'simulated drives on the virtual bus (use_sim:=true, actuation.interface: '
                'virtual)')
    if errno == 19:          # ENODEV: no such interface
        if channel.startswith('vcan'):
            return (f'; create it: sudo ip link add dev {channel} type vcan && '
                    f'sudo ip link set up {channel}')
        return f'; bring it up: sudo ip link set {channel} up type can bitrate 1000000'
    return ''


class _Listener(can.Listener):
    """Forward frames to the bus and report receive-thread errors instead of dying."""

    def __init__(self, owner: 'MotorBus'):
        self._owner = owner

    def on_message_received(self, msg: can.Message) -> None:
        try:
            self._owner._on_frame(msg)
        except Exception:  # noqa: B902 -- the receive thread must survive any bug here
            _log.exception('error handling CAN frame %s', msg)

    def on_error(self, exc: Exception) -> None:
        self._owner._on_receive_error(exc)

    def stop(self) -> None:
        pass


class MotorBus:
    """Command motors on a CAN bus and track their feedback.

    Parameters
    ----------
    node_ids : sequence of int
        CAN node id of each motor, in the configured motor order.
    bus : can.BusABC, optional
        An open bus to use (not shut down by :meth:`close`; its filters are replaced by the
        node-id filters). If None, one is made from ``interface``/``channel``/``bitrate``
        and owned.
    interface, channel : str, optional
        python-can interface and channel (both required when ``bus`` is None).
    bitrate : int, optional
        Passed to the interface when given (socketcan ignores it: the link sets its own).
    protocol : str or MotorProtocol
        Protocol name for :func:`~cdsm_ros.actuation.protocols.get_protocol`, or an instance.
    feedback_timeout : float
        A motor without an encoder frame for longer [s] is stale.
    heartbeat_timeout : float, optional
        A motor without a heartbeat for longer [s] is stale (default: ``feedback_timeout``).
    send_timeout : float
        Timeout of every ``bus.send`` [s].
    receive_timeout : float
        Poll period of the receive thread [s] (bounds how long :meth:`close` waits).
    bus_kwargs : dict, optional
        Extra keyword arguments for ``can.Bus`` (e.g. ``receive_own_messages=False``).
    clock : callable
        Monotonic clock [s] (tests can inject one).
    on_encoder_cycle : callable, optional
        Called as ``on_encoder_cycle(now)`` (``now``: this bus's clock [s]) from the receive
        thread, right after the frame that completes a measurement: every motor has sent an
        encoder frame since the previous call. It must be quick and must not block (frames
        wait behind it); an exception is logged and the frames go on.
    overdue_after : float, optional
        With ``on_encoder_cycle``: once no measurement has completed for longer than this
        [s] (a motor is silent), it is also called on the encoder frames of the others, at
        most once per ``overdue_after``, until one completes again. None: only on complete
        measurements.

    Raises
    ------
    ConfigError
        Bad node ids or timeouts.
    MotorBusError
        The interface cannot be opened (wraps ``can.CanError`` / ``OSError``).
    """

    def __init__(self, node_ids: Sequence[int], *, bus: Optional[can.BusABC] = None,
                 interface: Optional[str] = None, channel: Optional[str] = None,
                 bitrate: Optional[int] = None,
                 protocol: Union[str, MotorProtocol] = 'odrive_cansimple',
                 feedback_timeout: float = 0.5, heartbeat_timeout: Optional[float] = None,
                 send_timeout: float = 0.01,
                 receive_timeout: float = 0.05, bus_kwargs: Optional[dict] = None,
                 clock: Callable[[], float] = time.monotonic,
                 on_encoder_cycle: Optional[Callable[[float], None]] = None,
                 overdue_after: Optional[float] = None):
        ids = [int(n) for n in node_ids]
        if not ids or len(set(ids)) != len(ids):
            raise ConfigError(f'node ids must be a non-empty list of distinct ids, got {ids}')
        heartbeat_timeout = feedback_timeout if heartbeat_timeout is None else heartbeat_timeout
        if not feedback_timeout > 0 or not heartbeat_timeout > 0 or not send_timeout > 0:
            raise ConfigError('feedback_timeout, heartbeat_timeout and send_timeout must be '
                              f'> 0 s, got {feedback_timeout}, {heartbeat_timeout} and '
                              f'{send_timeout}')
        if overdue_after is not None and not overdue_after > 0:
            raise ConfigError(f'overdue_after must be > 0 s or None, got {overdue_after}')
        self.protocol: MotorProtocol = (
            get_protocol(protocol) if isinstance(protocol, str) else protocol)
        self.protocol.can_filters(ids)  # validates the ids for this protocol
        self._ids = tuple(ids)
        self.feedback_timeout = float(feedback_timeout)
        self.heartbeat_timeout = float(heartbeat_timeout)
        self.send_timeout = float(send_timeout)
        self._clock = clock
        #: The monotonic clock of every stamp in :class:`MotorState` [s].
        self.clock = clock
        self._lock = threading.Lock()
        self._states: Dict[int, MotorState] = {n: MotorState(n) for n in ids}
        # Motors with an encoder frame since the last complete measurement (receive thread).
        self._on_cycle = on_encoder_cycle
        self._cycle: set = set()
        self._cycles = 0
        self._overdue_after = overdue_after
        # Bus clock of the last complete measurement (or of opening), and of the last call
        # for an overdue one.
        self._last_cycle = self._last_overdue = clock()
        self._counts = dict.fromkeys(('rx_frames', 'tx_frames', 'send_failures',
                                      'unknown_frames', 'bad_frames', 'receive_errors'), 0)
        self._closed = False
        #: True once :meth:`close` has sent IDLE to every motor (False: never, or a send
        #: failed: the drives' state is unknown).
        self.idle_on_close = False
        self._close_lock = threading.Lock()
        # Held across the closed check and the send, so that close() (which marks the bus
        # closed before sending IDLE) can never be overtaken by a late enable or setpoint.
        self._tx_lock = threading.Lock()
        self._owns_bus = bus is None
        if bus is None:
            if not interface or not channel:
                raise ConfigError('MotorBus needs a bus, or both interface and channel')
            kwargs = dict(bus_kwargs or {})
            if bitrate:
                kwargs['bitrate'] = int(bitrate)
            try:
                bus = can.Bus(interface=interface, channel=channel, **kwargs)
            except (can.CanError, OSError, ValueError, ImportError) as exc:
                raise MotorBusError(
                    f'cannot open CAN interface {interface!r} channel {channel!r}: {exc}'
                    + open_hint(interface, channel, exc)) from exc
        self.bus = bus
        try:
            # Kernel filters (socketcan) keep the other nodes' traffic out of this process.
            bus.set_filters(self.protocol.can_filters(ids))
            self._notifier = can.Notifier(bus, [_Listener(self)], timeout=receive_timeout)
        except Exception:
            if self._owns_bus:
                bus.shutdown()
            raise
        _log.info('motor bus on %s: node ids %s, protocol %s', bus.channel_info, ids,
                  self.protocol.name)

    # --- properties and snapshots ---------------------------------------------------------

    @property
    def node_ids(self) -> tuple:
        """Configured node ids, in motor order."""
        return self._ids

    @property
    def closed(self) -> bool:
        """True after :meth:`close`."""
        return self._closed

    def state(self, node_id: int) -> MotorState:
        """Latest state of one motor (a frozen snapshot)."""
        with self._lock:
            return self._states[node_id]

    def states(self) -> List[MotorState]:
        """Latest states of all motors, in motor order."""
        with self._lock:
            return [self._states[n] for n in self._ids]

    def positions_and_velocities(self) -> Tuple[np.ndarray, np.ndarray]:
        """Positions [rad] and velocities [rad/s] of all motors, shape (n_motors,) each."""
        states = self.states()
        return (np.array([s.position for s in states]), np.array([s.velocity for s in states]))

    def stale(self, now: Optional[float] = None) -> List[int]:
        """Tell which node ids were silent too long, or never heard.

        Stale: no encoder frame within ``feedback_timeout``, or no heartbeat within
        ``heartbeat_timeout``.
        """
        now = self._clock() if now is None else now
        return [s.node_id for s in self.states()
                if s.encoder_age(now) > self.feedback_timeout
                or s.heartbeat_age(now) > self.heartbeat_timeout]

    def faulted(self) -> List[int]:
        """Node ids whose drive reports an error."""
        return [s.node_id for s in self.states() if s.faulted]

    def stats(self) -> BusStats:
        """Counters since the bus was opened."""
        with self._lock:
            return BusStats(**self._counts)

    @property
    def encoder_cycles(self) -> int:
        """Complete measurements received so far (every motor sent an encoder frame)."""
        return self._cycles

    # --- commands --------------------------------------------------------------------------

    def send(self, msg: can.Message) -> bool:
        """Send one frame with ``send_timeout``; count and log a failure, return success.

        Raises
        ------
        MotorBusError
            The bus is closed.
        """
        with self._tx_lock:
            if self._closed:
                raise MotorBusError('the motor bus is closed')
            return self._send(msg)

    def _send(self, msg: can.Message) -> bool:
        try:
            self.bus.send(msg, timeout=self.send_timeout)
        except (can.CanError, OSError) as exc:
            with self._lock:
                self._counts['send_failures'] += 1
                failures = self._counts['send_failures']
            # Logged at powers of two so a dead bus does not flood the log.
            if failures & (failures - 1) == 0:
                _log.warning('CAN send of id 0x%03X failed (%d failures so far): %s',
                             msg.arbitration_id, failures, exc)
            return False
        with self._lock:
            self._counts['tx_frames'] += 1
        return True

    def _send_all(self, frames: Iterable[can.Message]) -> int:
        failures = 0
        for msg in frames:
            failures += not self.send(msg)
        return failures

    def _targets(self, node_ids: Optional[Iterable[int]]) -> List[int]:
        targets = self._ids if node_ids is None else [int(n) for n in node_ids]
        unknown = set(targets) - set(self._ids)
        if unknown:
            raise ConfigError(f'node ids {sorted(unknown)} are not on this bus ({self._ids})')
        return list(targets)

    def set_positions(self, positions, velocity_ff=None) -> int:
        """Send one position setpoint per motor.

        Parameters
        ----------
        positions : array-like, shape (n_motors,)
            Target motor angles [rad], finite (limits are the caller's job: SpoolMapping).
        velocity_ff : array-like, shape (n_motors,), optional
            Velocity feed-forward [rad/s].

        Returns
        -------
        int
            Number of frames that could not be sent.

        Raises
        ------
        ConfigError
            Wrong shape.
        ProtocolError
            A non-finite value.
        """
        pos = np.asarray(positions, dtype=float).reshape(-1)
        vff = np.zeros_like(pos) if velocity_ff is None else np.asarray(
            velocity_ff, dtype=float).reshape(-1)
        if pos.shape != (len(self._ids),) or vff.shape != pos.shape:
            raise ConfigError(
                f'expected {len(self._ids)} positions, got {pos.size} (and {vff.size} vel_ff)')
        frames = [self.protocol.position_command(n, float(p), float(v))
                  for n, p, v in zip(self._ids, pos, vff)]
        return self._send_all(frames)

    def enable(self, node_ids: Optional[Iterable[int]] = None) -> int:
        """Closed-loop position control on the given motors (default all); failures."""
        return self._send_all(m for n in self._targets(node_ids) for m in self.protocol.enable(n))

    def disable(self, node_ids: Optional[Iterable[int]] = None) -> int:
        """Idle (no torque) on the given motors (default all); failures."""
        return self._send_all(
            m for n in self._targets(node_ids) for m in self.protocol.disable(n))

    def estop(self, node_ids: Optional[Iterable[int]] = None) -> int:
        """Emergency stop of the given motors (default all); failures."""
        return self._send_all(m for n in self._targets(node_ids) for m in self.protocol.estop(n))

    def clear_errors(self, node_ids: Optional[Iterable[int]] = None) -> int:
        """Clear latched errors of the given motors (default all); failures.

        The local error flags of a motor are cleared only when all its frames were sent (the
        next heartbeat confirms or restores them); a motor whose request did not go out
        keeps its error.
        """
        failures = 0
        for n in self._targets(node_ids):
            missed = self._send_all(self.protocol.clear_errors(n))
            failures += missed
            if not missed:
                with self._lock:
                    self._states[n] = replace(self._states[n], axis_error=0, disarm_reason=0)
        return failures

    def hold(self, positions: Dict[int, float]) -> int:
        """Send one position setpoint [rad] to each given node id (others untouched); failures.

        Raises
        ------
        ConfigError
            A node id that is not on this bus.
        ProtocolError
            A non-finite position.
        """
        targets = self._targets(positions)
        return self._send_all(self.protocol.position_command(n, float(positions[n]))
                              for n in targets)

    def request_state(self, node_ids: Optional[Iterable[int]] = None) -> int:
        """Ask the given motors (default all) to report their state now; failures."""
        return self._send_all(
            m for n in self._targets(node_ids) for m in self.protocol.request_state(n))

    def set_limits(self, velocity_limit: float, current_limit: float,
                   node_ids: Optional[Iterable[int]] = None) -> int:
        """Velocity [rad/s] and current [A] limits of the given motors (default all)."""
        return self._send_all(m for n in self._targets(node_ids)
                              for m in self.protocol.set_limits(n, velocity_limit,
                                                                current_limit))

    # --- receive ---------------------------------------------------------------------------

    def _on_frame(self, msg: can.Message) -> None:
        now = self._clock()
        node_id = self.protocol.node_of(msg)
        with self._lock:
            self._counts['rx_frames'] += 1
            if node_id not in self._states:
                self._counts['unknown_frames'] += 1
                return
        try:
            fb = self.protocol.decode_feedback(msg)
        except ProtocolError as exc:
            with self._lock:
                self._counts['unknown_frames'] += 1
            _log.debug('undecodable frame from node %s: %s', node_id, exc)
            return
        if fb is None:
            return  # a host -> drive frame (another host on the bus): not feedback
        self._apply(fb, now)

    def _apply(self, fb: Feedback, now: float) -> None:
        changes: Dict[str, Any] = {'stamp': now}
        if fb.position is not None or fb.velocity is not None:
            if not (math.isfinite(fb.position or 0.0) and math.isfinite(fb.velocity or 0.0)):
                with self._lock:
                    self._counts['bad_frames'] += 1
                return
            changes.update(position=fb.position, velocity=fb.velocity, position_stamp=now)
        if fb.axis_state is not None:
            changes['heartbeat_stamp'] = now
        for key in ('axis_state', 'enabled', 'axis_error', 'disarm_reason', 'trajectory_done'):
            value = getattr(fb, key)
            if value is not None:
                changes[key] = value
        with self._lock:
            old = self._states[fb.node_id]
            new = _updated(old, changes)
            self._states[fb.node_id] = new
        if new.axis_error and new.axis_error != old.axis_error:
            _log.warning('motor node %d reports axis error 0x%X (%s)', fb.node_id,
                         new.axis_error, self.protocol.describe_error(new.axis_error))
        if 'position_stamp' in changes:
            cycle = self._cycle
            cycle.add(fb.node_id)
            if len(cycle) == len(self._ids):
                cycle.clear()
                self._cycles += 1
                self._last_cycle = now
                if self._on_cycle is not None:
                    self._on_cycle(now)
            elif (self._overdue_after is not None and self._on_cycle is not None
                  and now - self._last_cycle > self._overdue_after
                  and now - self._last_overdue >= self._overdue_after):
                self._last_overdue = now
                self._on_cycle(now)

    def _on_receive_error(self, exc: Exception) -> None:
        with self._lock:
            self._counts['receive_errors'] += 1
            count = self._counts['receive_errors']
        if not self._closed and count & (count - 1) == 0:
            _log.error('CAN receive error (%d so far): %s', count, exc)
        if isinstance(exc, can.CanOperationError) and self._closed:
            return
        # Pace a failing interface: recv() may fail at once on every call.
        time.sleep(0.01)

    # --- lifetime --------------------------------------------------------------------------

    def close(self) -> None:
        """Make every motor idle, stop the receive thread, shut the bus down if owned.

        Safe to call more than once and from ``__del__``-like paths; never raises for bus
        failures (they are logged).
        """
        with self._close_lock:
            if self._closed:
                return
            try:
                with self._tx_lock:
                    self._closed = True       # first: no command can follow the IDLE frames
                    failures = sum(not self._send(m) for n in self._ids
                                   for m in self.protocol.disable(n))
                self.idle_on_close = failures == 0
                if failures:
                    _log.error('could not send IDLE to every motor on close (%d failures)',
                               failures)
            finally:
                self._closed = True
                self._notifier.stop(timeout=1.0)
                if self._owns_bus:
                    try:
                        self.bus.shutdown()
                    except (can.CanError, OSError) as exc:
                        _log.warning('CAN bus shutdown failed: %s', exc)

    def __enter__(self) -> 'MotorBus':
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()
