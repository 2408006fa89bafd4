"""Simulated ODrive CANSimple drives that answer on a CAN bus as real drives would.

One :class:`ODriveSimulator` plays any number of drives (node ids) on its own ``can.Bus`` on
the channel of the host (python-can ``virtual`` in tests; ``vcan0`` where the kernel has it).
Its thread runs a fixed tick while a drive moves: it handles received commands, tracks the
position setpoint with velocity and acceleration limits (a trapezoid profile), and sends
the cyclic Get_Encoder_Estimates and Heartbeat frames; while every drive stands still it
wakes only for a frame that comes and for the cyclic frames due. Fault injection covers
what the host must survive: a drive that stops answering, an axis error, dropped and
delayed frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import heapq
import itertools
import logging
import math
import random
import threading
import time
from typing import Dict, List, Optional, Sequence, Tuple

import can

from cdsm_ros.actuation.errors import ConfigError, MotorBusError, ProtocolError
from cdsm_ros.actuation.motor_bus import open_hint
from cdsm_ros.actuation.protocols import odrive
from cdsm_ros.actuation.protocols.odrive import AxisState, Cmd, ODriveError

_log = logging.getLogger(__name__)

#: Longest sleep of the simulation thread while every drive stands still [s].
REST_WAIT = 0.05


@dataclass
class SimMotor:
    """State of one simulated drive (a copy is returned by :meth:`ODriveSimulator.motor`).

    Positions in rad, velocities in rad/s.
    """

    node_id: int
    position: float = 0.0
    velocity: float = 0.0
    input_pos: float = 0.0
    axis_state: int = AxisState.IDLE
    axis_error: int = 0
    disarm_reason: int = 0
    control_mode: int = odrive.ControlMode.POSITION_CONTROL
    input_mode: int = odrive.InputMode.PASSTHROUGH
    velocity_limit: float = 20.0
    current_limit: float = 10.0
    silenced: bool = False
    mute_heartbeat: bool = False
    mute_encoder: bool = False
    received: Dict[str, int] = field(default_factory=dict)
    next_encoder: float = 0.0
    next_heartbeat: float = 0.0

    @property
    def closed_loop(self) -> bool:
        """True in CLOSED_LOOP_CONTROL."""
        return self.axis_state == AxisState.CLOSED_LOOP_CONTROL


class ODriveSimulator:
    """Simulated ODrive CANSimple 0.6 drives.

    Parameters
    ----------
    node_ids : sequence of int
        Node ids to simulate.
    channel : str, optional
        Channel to open (with ``interface``) when ``bus`` is None.
    interface : str
        python-can interface (default ``'virtual'``).
    bus : can.BusABC, optional
        Use this bus instead of opening one (not shut down by :meth:`close`).
    tick : float, optional
        Simulation period [s]; default: 5 ms, or half the period of the faster cyclic frame
        when that is shorter (a frame can only go out on a tick: 500 Hz needs 1 ms).
    encoder_rate, heartbeat_rate : float
        Cyclic Get_Encoder_Estimates and Heartbeat rates per drive [Hz]; 0 turns one off
        (RTR requests are still answered).
    velocity_limit : float
        Initial velocity limit [rad/s] (Set_Limits changes it).
    accel_limit : float
        Acceleration limit [rad/s^2].
    initial_positions : sequence of float, optional
        Start positions [rad] (default 0).
    drop_probability : float
        Probability that an outgoing frame is lost.
    delay : float
        Latency added to every outgoing frame [s].
    seed : int, optional
        Seed of the drop generator.
    start : bool
        Start the thread now (else call :meth:`start`).
    """

    def __init__(self, node_ids: Sequence[int], *, channel: Optional[str] = None,
                 interface: str = 'virtual', bus: Optional[can.BusABC] = None,
                 tick: Optional[float] = None, encoder_rate: float = 100.0,
                 heartbeat_rate: float = 10.0,
                 velocity_limit: float = 20.0, accel_limit: float = 200.0,
                 initial_positions: Optional[Sequence[float]] = None,
                 drop_probability: float = 0.0, delay: float = 0.0, seed: Optional[int] = None,
                 start: bool = True):
        ids = [int(n) for n in node_ids]
        if not ids or len(set(ids)) != len(ids):
            raise ConfigError(f'simulator node ids must be distinct, got {ids}')
        for n in ids:
            odrive.arbitration_id(n, 0)
        if encoder_rate < 0 or heartbeat_rate < 0:
            raise ConfigError('rates must be >= 0 Hz')
        if tick is None:
            tick = min(0.005, 0.5 / max(encoder_rate, heartbeat_rate, 1e-9))
        if not tick > 0:
            raise ConfigError('tick must be > 0 s')
        if not velocity_limit > 0 or not accel_limit > 0:
            raise ConfigError('velocity and acceleration limits must be > 0')
        positions = [0.0] * len(ids) if initial_positions is None else list(initial_positions)
        if len(positions) != len(ids):
            raise ConfigError(f'expected {len(ids)} initial positions, got {len(positions)}')
        self.tick = float(tick)
        self.encoder_rate = float(encoder_rate)
        self.heartbeat_rate = float(heartbeat_rate)
        self.accel_limit = float(accel_limit)
        self._motors: Dict[int, SimMotor] = {
            n: SimMotor(n, position=float(p), input_pos=float(p),
                        velocity_limit=float(velocity_limit)) for n, p in zip(ids, positions)}
        self._lock = threading.RLock()
        self._rng = random.Random(seed)
        self._drop = 0.0
        self._delay = 0.0
        self.drop_probability = drop_probability
        self.delay = delay
        self._pending: List[Tuple[float, int, can.Message]] = []
        # The last frame of each (node id, command) and its message: a drive at rest sends
        # the same cyclic frames, and encoding them again took a quarter of each tick here.
        self._sent: Dict[Tuple[int, int], Tuple[odrive.Frame, can.Message]] = {}
        self._seq = itertools.count()
        self.tx_frames = 0
        self.tx_failures = 0
        self.rx_frames = 0
        self.wakeups = 0        # passes of the thread's loop (a frame came, or it was time)
        self._owns_bus = bus is None
        if bus is None:
            if not channel:
                raise ConfigError('ODriveSimulator needs a bus or a channel')
            try:
                bus = can.Bus(interface=interface, channel=channel, receive_own_messages=False)
            except (can.CanError, OSError, ValueError, ImportError) as exc:
                raise MotorBusError(
                    f'simulator cannot open {interface!r} channel {channel!r}: {exc}'
                    + open_hint(interface, channel, exc)) from exc
        self.bus = bus
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self._closed = False
        if start:
            self.start()

    # --- fault injection and inspection ----------------------------------------------------

    @property
    def node_ids(self) -> Tuple[int, ...]:
        """Simulated node ids."""
        return tuple(self._motors)

    @property
    def drop_probability(self) -> float:
        """Probability that an outgoing frame is lost (0..1)."""
        return self._drop

    @drop_probability.setter
    def drop_probability(self, value: float) -> None:
        if not 0.0 <= value <= 1.0:
            raise ConfigError(f'drop_probability must be in [0, 1], got {value}')
        self._drop = float(value)

    @property
    def delay(self) -> float:
        """Latency added to every outgoing frame [s]."""
        return self._delay

    @delay.setter
    def delay(self, value: float) -> None:
        if not value >= 0.0:
            raise ConfigError(f'delay must be >= 0 s, got {value}')
        self._delay = float(value)

    @property
    def pending_frames(self) -> int:
        """Frames delayed by :attr:`delay` that are not on the bus yet."""
        with self._lock:
            return len(self._pending)

    def motor(self, node_id: int) -> SimMotor:
        """Return a copy of one drive's state."""
        with self._lock:
            m = self._motors[node_id]
            return SimMotor(**{**m.__dict__, 'received': dict(m.received)})

    def positions(self) -> List[float]:
        """Positions of all drives [rad], in node-id order of construction."""
        with self._lock:
            return [m.position for m in self._motors.values()]

    def silence(self, node_id: int, silent: bool = True) -> None:
        """Make a drive stop answering (and ignore commands), or bring it back."""
        with self._lock:
            self._motors[node_id].silenced = bool(silent)

    def mute(self, node_id: int, *, heartbeats: Optional[bool] = None,
             encoders: Optional[bool] = None) -> None:
        """Stop (True) or resume (False) one kind of cyclic frame of a drive; None: as is.

        The drive keeps working and answering requests: only its cyclic Heartbeat or
        Get_Encoder_Estimates frames stop, as with a misconfigured ``*_msg_rate_ms``.
        """
        with self._lock:
            m = self._motors[node_id]
            if heartbeats is not None:
                m.mute_heartbeat = bool(heartbeats)
            if encoders is not None:
                m.mute_encoder = bool(encoders)

    def disarm(self, node_id: int) -> None:
        """Drop a drive out of closed loop without an error (it reports IDLE)."""
        with self._lock:
            self._motors[node_id].axis_state = AxisState.IDLE

    def raise_axis_error(self, node_id: int, code: int = ODriveError.DRV_FAULT) -> None:
        """Latch an error on a drive: it disarms (IDLE) as a real drive does."""
        with self._lock:
            self._fault(self._motors[node_id], int(code))

    def set_position(self, node_id: int, position: float) -> None:
        """Move a drive by hand (an idle motor turned by the cable): position [rad]."""
        with self._lock:
            m = self._motors[node_id]
            m.position = m.input_pos = float(position)
            m.velocity = 0.0

    # --- thread ----------------------------------------------------------------------------

    def start(self) -> None:
        """Start the simulation thread (no-op if running)."""
        if self._closed:
            raise MotorBusError('the simulator is closed')
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name='cdsm-motor-sim', daemon=True)
            self._thread.start()

    def close(self) -> None:
        """Stop the thread and shut the bus down if owned; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if self._owns_bus:
            self.bus.shutdown()

    stop = close

    def __enter__(self) -> 'ODriveSimulator':
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def _run(self) -> None:
        now = time.monotonic()
        next_tick = now + self.tick
        with self._lock:
            for m in self._motors.values():
                m.next_encoder = m.next_heartbeat = now
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_tick:
                with self._lock:
                    self._guarded(self._step, self.tick, now)
                next_tick += self.tick
                if next_tick < now:  # fell behind (loaded machine): do not try to catch up
                    next_tick = now + self.tick
            self._flush(now)
            with self._lock:
                wake = self._wake_time(next_tick, now)
            if self._pending:
                wake = min(wake, self._pending[0][0])
            self.wakeups += 1
            try:
                msg = self.bus.recv(timeout=max(0.0, wake - time.monotonic()))
            except (can.CanError, OSError) as exc:
                if not self._stop.is_set():
                    _log.error('simulator receive failed: %s', exc)
                    time.sleep(self.tick)
                continue
            if msg is not None:
                with self._lock:
                    self._guarded(self._handle, msg, time.monotonic())
        # Commands already on the bus when close() was called still count (the host's last
        # IDLE on shutdown), as on a real bus where the drives outlive the host.
        try:
            while (msg := self.bus.recv(timeout=0.0)) is not None:
                with self._lock:
                    self._guarded(self._handle, msg, time.monotonic())
        except (can.CanError, OSError):
            pass

    def _wake_time(self, next_tick: float, now: float) -> float:
        """Return when the thread must look again if no frame comes (lock held).

        While a drive moves, at the next tick. While every drive stands still (idle, or at
        its target), a tick only sends the frames due then, so the thread sleeps until the
        next one (at most :data:`REST_WAIT` s: stop() and the fault injections are seen).
        """
        for m in self._motors.values():
            if m.velocity != 0.0 or (m.closed_loop and m.position != m.input_pos):
                return next_tick
        due = now + REST_WAIT
        for m in self._motors.values():
            if m.silenced:
                continue
            if self.encoder_rate:
                due = min(due, m.next_encoder)
            if self.heartbeat_rate:
                due = min(due, m.next_heartbeat)
        return max(next_tick, due)

    # --- drive behaviour -------------------------------------------------------------------

    def _fault(self, m: SimMotor, code: int) -> None:
        m.axis_error |= code
        m.disarm_reason = code
        m.axis_state = AxisState.IDLE

    def _step(self, dt: float, now: float) -> None:
        for m in self._motors.values():
            if m.closed_loop:
                self._track(m, dt)
            else:
                m.velocity = 0.0
            if m.silenced:
                continue
            if self.encoder_rate and now >= m.next_encoder:
                m.next_encoder = max(m.next_encoder + 1.0 / self.encoder_rate, now)
                if not m.mute_encoder:
                    self._reply(m, Cmd.GET_ENCODER_ESTIMATES, now)
            if self.heartbeat_rate and now >= m.next_heartbeat:
                m.next_heartbeat = max(m.next_heartbeat + 1.0 / self.heartbeat_rate, now)
                if not m.mute_heartbeat:
                    self._reply(m, Cmd.HEARTBEAT, now)

    def _guarded(self, fn, *args) -> None:
        # An unexpected error must not silently end the thread (the drives would go quiet
        # and look like a cable fault): log it and keep simulating.
        try:
            fn(*args)
        except Exception:  # noqa: B902 - the thread's last line of defence
            _log.exception('simulator step failed; continuing')

    def _track(self, m: SimMotor, dt: float) -> None:
        # Trapezoid: the fastest velocity that can still stop at the target, within the
        # velocity limit, reached with at most accel_limit.
        error = m.input_pos - m.position
        a = self.accel_limit
        v_stop = math.copysign(math.sqrt(2.0 * a * abs(error)), error)
        v_des = max(-m.velocity_limit, min(m.velocity_limit, v_stop))
        m.velocity += max(-a * dt, min(a * dt, v_des - m.velocity))
        new = m.position + m.velocity * dt
        if (m.input_pos - new) * error <= 0.0 and abs(m.velocity) <= a * dt * 2.0:
            new, m.velocity = m.input_pos, 0.0  # arrived: no limit cycle around the target
        m.position = new

    def _handle(self, msg: can.Message, now: float) -> None:
        self.rx_frames += 1
        if msg.is_extended_id or msg.is_error_frame:
            return
        node_id, _ = odrive.split_id(msg.arbitration_id)
        m = self._motors.get(node_id)
        if m is None or m.silenced:
            return
        try:
            _, frame = odrive.decode(msg)
        except ProtocolError as exc:
            _log.debug('simulator ignores frame: %s', exc)
            return
        name = type(frame).__name__
        m.received[name] = m.received.get(name, 0) + 1
        if isinstance(frame, odrive.Request):
            if frame.cmd in odrive.DRIVE_TO_HOST:
                self._reply(m, frame.cmd, now)
        elif isinstance(frame, odrive.SetInputPos):
            # A NaN target would make the trapezoid run at the velocity limit for ever
            # (min(limit, nan) is limit): the simulated drive keeps its last target.
            if math.isfinite(frame.position):
                m.input_pos = frame.position
            else:
                _log.warning('simulated drive %d ignores Set_Input_Pos %r', m.node_id,
                             frame.position)
        elif isinstance(frame, odrive.SetAxisState):
            if frame.state == AxisState.CLOSED_LOOP_CONTROL:
                if m.axis_error:
                    return  # a drive with a latched error refuses to arm
                m.axis_state = AxisState.CLOSED_LOOP_CONTROL
                m.input_pos = m.position  # hold where it is: no jump on enable
            else:
                m.axis_state = AxisState.IDLE
        elif isinstance(frame, odrive.Estop):
            self._fault(m, ODriveError.ESTOP_REQUESTED)
        elif isinstance(frame, odrive.ClearErrors):
            m.axis_error = 0
            m.disarm_reason = 0
        elif isinstance(frame, odrive.SetControllerMode):
            m.control_mode, m.input_mode = frame.control_mode, frame.input_mode
        elif isinstance(frame, odrive.SetLimits):
            if math.isfinite(frame.velocity_limit) and frame.velocity_limit > 0:
                m.velocity_limit = frame.velocity_limit
            if math.isfinite(frame.current_limit) and frame.current_limit >= 0:
                m.current_limit = frame.current_limit
        # Drive -> host frames of other drives and Set_Input_Vel are ignored: position only.

    def _reply(self, m: SimMotor, cmd: int, now: float) -> None:
        frame: odrive.Frame
        if cmd == Cmd.GET_ENCODER_ESTIMATES:
            frame = odrive.EncoderEstimates(m.position, m.velocity)
        elif cmd == Cmd.HEARTBEAT:
            done = abs(m.input_pos - m.position) < 1e-9 and m.velocity == 0.0
            frame = odrive.Heartbeat(m.axis_error, m.axis_state, 0, done or not m.closed_loop)
        else:
            frame = odrive.GetError(m.axis_error, m.disarm_reason)
        key = (m.node_id, cmd)
        last = self._sent.get(key)
        if last is not None and last[0] == frame:
            msg = last[1]      # the bus sends a copy: the message itself is never changed
        else:
            msg = odrive.encode(m.node_id, frame)
            self._sent[key] = (frame, msg)
        if self._drop and self._rng.random() < self._drop:
            return
        if self._delay:
            heapq.heappush(self._pending, (now + self._delay, next(self._seq), msg))
        else:
            self._transmit(msg)

    def _flush(self, now: float) -> None:
        while self._pending and self._pending[0][0] <= now:
            self._transmit(heapq.heappop(self._pending)[2])

    def _transmit(self, msg: can.Message) -> None:
        try:
            self.bus.send(msg, timeout=0.01)
            self.tx_frames += 1
        except (can.CanError, OSError) as exc:
            self.tx_failures += 1
            if not self._stop.is_set():
                _log.debug('simulator send failed: %s', exc)
