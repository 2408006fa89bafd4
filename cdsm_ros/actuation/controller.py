"""The control loop: setpoints out at a fixed rate, the safety policy applied on every tick.

:class:`MotorController` runs its own thread on the steady (monotonic) clock, so nothing
outside it (a ROS executor busy with other callbacks, simulated time, a client that calls a
service) can stop the setpoints or the safety checks. On every tick it judges the drives
(:func:`cdsm_ros.actuation.safety.judge`) and, while enabled, either sends the target or,
at the first doubt about any drive, puts the whole robot in its safe state:

- every drive idle (``on_fault: idle``), or the healthy ones holding their measured
  position and the doubtful ones idle (``on_fault: hold``);
- the target dropped and every command refused with the reason;
- latched: only :meth:`MotorController.clear_errors` then :meth:`MotorController.enable`
  (which checks the drives' reported states first) leave it.

Robot states: ``disabled`` (drives idle, commands refused), ``enabled`` (closed loop,
commands accepted), ``safe`` (the latched safe state, with its reason).

A new target does not wait for the next tick: the command itself ticks at once (judge, then
send, in the caller's thread) when the setpoint budget allows, and the periodic ticks follow
a period after it. The budget is a token bucket: at most ``rate`` setpoints per second per
motor on average (what the bus-load check counts), in bursts of at most
:data:`SETPOINT_BURST`. A periodic tick always judges the drives; it sends a target no
command has sent yet, and repeats one already sent every :data:`HOLD_REPEAT_PERIOD` while
the budget is (nearly) full, that is while commands come slower than the control rate: a
repeat never takes the setpoint of the next command. So commands at or below the control
rate each reach the drives without the wait for a tick, and none is replaced by the next
before it went out even when their arrivals bunch after a delay; faster ones are thinned to
the control rate (the target then waits for the next tick, and a newer command replaces it).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import enum
import logging
import threading
import time
from types import EllipsisType
from typing import Callable, Deque, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from cdsm_ros.actuation.errors import ActuationError, LimitError, MotorBusError
from cdsm_ros.actuation.motor_bus import MotorBus, MotorState
from cdsm_ros.actuation.safety import DriveFault, FaultKind, judge, OnFault, summary
from cdsm_ros.actuation.spool import SpoolMapping

_log = logging.getLogger(__name__)

#: Control periods kept for the statistics (about 10 s at 100 Hz; the last ones count).
PERIOD_WINDOW = 1000
#: Control periods kept for :meth:`MotorController.recent_periods` (60 s at 100 Hz; at a
#: higher control rate, 60 s of it).
PERIOD_HISTORY = 6000
#: Setpoints that may go out back to back (the token bucket's depth; the average stays at
#: the control rate): commands at the control rate that bunch after a delay of a few periods
#: are all sent. Measured with 500 Hz commands at a 500 Hz control rate (bench_paths --only
#: m3 --rates 500, twice each, on this 2-core machine): 32-79 of about 1490 commands were
#: replaced before a frame carried them with 4, 6-10 with 8. A burst of 8 setpoints for 3
#: motors is 3.2 ms of a 1 Mbit/s bus.
SETPOINT_BURST = 8
#: A target the drives already have is sent again after this long [s] (10 Hz): it corrects
#: a drive that missed a setpoint and feeds a drive-side watchdog of 0.2 s or more, without
#: a frame per motor on every tick while the robot holds (an idle suite costs little).
HOLD_REPEAT_PERIOD = 0.1


class RobotState(str, enum.Enum):
    """State of the whole robot, as :class:`MotorController` commands it."""

    DISABLED = 'disabled'
    ENABLED = 'enabled'
    SAFE = 'safe'


class CommandRefused(ActuationError, ValueError):
    """A command, enable or zero that the controller refuses (the reason is the message)."""


@dataclass(frozen=True)
class ControllerStatus:
    """A snapshot of the controller.

    Attributes
    ----------
    state : RobotState
        The robot state.
    reason : str
        Why the robot is in its safe state ('' otherwise).
    faults : tuple of DriveFault
        The doubts about the drives at the last tick (also while disabled).
    confirmed : bool
        While enabled: every drive has reported closed loop since ``~/enable``.
    ticks : int
        Control ticks since start.
    """

    state: RobotState
    reason: str
    faults: Tuple[DriveFault, ...]
    confirmed: bool
    ticks: int

    @property
    def enabled(self) -> bool:
        """True while commands are accepted."""
        return self.state is RobotState.ENABLED and self.confirmed


class MotorController:
    """Stream setpoints and keep the robot safe (see the module docstring).

    Parameters
    ----------
    bus : MotorBus
        The open motor bus (not closed by :meth:`close`).
    spool : SpoolMapping
        Angle <-> length mapping with the limits.
    rate : float
        Control rate [Hz].
    on_fault : OnFault
        What the drives do in the safe state.
    velocity_limit, current_limit : float
        Sent to the drives on enable [rad/s], [A]; ``velocity_limit`` 0 sends nothing.
    enable_timeout : float, optional
        Longest wait for the drives to report their state on :meth:`enable` [s] (default:
        the bus's heartbeat timeout).
    on_change : callable, optional
        Called with the new :class:`ControllerStatus` whenever the robot state changes
        (from the control thread or the caller's; it must not block).
    """

    def __init__(self, bus: MotorBus, spool: SpoolMapping, *, rate: float,
                 on_fault: OnFault = OnFault.IDLE, velocity_limit: float = 0.0,
                 current_limit: float = 0.0, enable_timeout: Optional[float] = None,
                 on_change: Optional[Callable[[ControllerStatus], None]] = None):
        if not rate > 0:
            raise ValueError(f'control rate must be > 0 Hz, got {rate}')
        self.bus = bus
        self.rate = float(rate)
        self.period = 1.0 / float(rate)
        self.on_fault = OnFault(on_fault)
        self.velocity_limit = float(velocity_limit)
        self.current_limit = float(current_limit)
        self.enable_timeout = float(enable_timeout or bus.heartbeat_timeout)
        self._on_change = on_change
        self._clock = bus.clock
        self._names = list(spool.names)
        self._spool = spool
        self._lock = threading.RLock()
        self._state = RobotState.DISABLED
        self._reason = ''
        self._confirmed = False
        self._faults: Tuple[DriveFault, ...] = ()
        self._target: Optional[np.ndarray] = None
        self._unsent = False                    # the target has not gone out yet
        self._last_setpoint = -float('inf')     # when a target last went out
        self._grace_until = 0.0
        self._last_send_ok = self._clock()
        self._ticks = 0
        self._periods: Deque[float] = deque(maxlen=max(PERIOD_HISTORY, int(60 * self.rate)))
        self._last_tick: Optional[float] = None
        self._due = self._clock()               # the next periodic tick
        self._tokens = float(SETPOINT_BURST)    # setpoints that may go out now
        self._token_time = self._clock()
        self._wake = threading.Event()          # the schedule moved (a command ticked)
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None

    # --- snapshots ---------------------------------------------------------------------------

    @property
    def spool(self) -> SpoolMapping:
        """The active spool mapping (changed by :meth:`zero`)."""
        return self._spool

    @property
    def target(self) -> Optional[np.ndarray]:
        """Target motor angles [rad], shape (n_motors,), or None (the drives hold)."""
        with self._lock:
            return None if self._target is None else self._target.copy()

    def status(self) -> ControllerStatus:
        """Return the current :class:`ControllerStatus`."""
        with self._lock:
            return ControllerStatus(self._state, self._reason, self._faults,
                                    self._confirmed, self._ticks)

    def period_stats(self) -> Dict[str, float]:
        """Control periods of the last ticks [s]: ``p50``, ``p99``, ``max`` (NaN: none yet)."""
        periods = self.recent_periods(PERIOD_WINDOW)
        if periods.size == 0:
            return {'p50': float('nan'), 'p99': float('nan'), 'max': float('nan')}
        return {'p50': float(np.percentile(periods, 50)),
                'p99': float(np.percentile(periods, 99)), 'max': float(periods.max())}

    def recent_periods(self, count: Optional[int] = None) -> np.ndarray:
        """Return the last ``count`` control periods [s], oldest first, shape (<= count,).

        ``count`` None: every period kept (the last minute at least).
        """
        with self._lock:
            periods = list(self._periods)
        if count is None:
            return np.array(periods, dtype=float)
        return np.array(periods[-count:] if count > 0 else [], dtype=float)

    # --- the loop ----------------------------------------------------------------------------

    def start(self) -> None:
        """Start the control thread (no-op if it runs)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name='cdsm-control',
                                            daemon=True)
            self._thread.start()

    def close(self, timeout: float = 1.0) -> None:
        """Stop the control thread (the bus's own close makes the drives idle)."""
        self._stop.set()
        self._wake.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)

    def _run(self) -> None:
        with self._lock:
            self._due = self._clock()
        while not self._stop.is_set():
            with self._lock:
                due = self._due
            self._wake.clear()
            wait = due - self._clock()
            if wait > 0 and self._wake.wait(wait):
                continue                # a command ticked: the next tick is due later
            now = self._clock()
            try:
                self._tick(now, periodic=True)
            except Exception:  # noqa: B902 - the loop must outlive any bug in one tick
                _log.exception('control tick failed')

    def tick(self, now: Optional[float] = None) -> None:
        """One control step: judge the drives, then send the target or make the robot safe."""
        self._tick(self._clock() if now is None else now, periodic=False)

    def _tick(self, now: float, periodic: bool) -> None:
        with self._lock:
            if periodic and now < self._due:
                return                  # a command ticked meanwhile
            changed = self._step(now, command=False)
            if periodic:
                self._due += self.period
                if self._due < now:     # fell behind: no burst of late ticks
                    self._due = now + self.period
        self._notify(changed)

    def _refill(self, now: float) -> float:
        """Return the setpoints the budget allows at ``now`` (call with the lock held)."""
        self._tokens = min(float(SETPOINT_BURST),
                           self._tokens + (now - self._token_time) * self.rate)
        self._token_time = now
        return self._tokens

    def _step(self, now: float, command: bool) -> Optional[ControllerStatus]:
        """Judge the drives, then send the target or make the robot safe (lock held).

        ``command``: a new target's own tick (the caller checked the budget).
        """
        if self._last_tick is not None:
            self._periods.append(now - self._last_tick)
        self._last_tick = now
        self._ticks += 1
        faults = self._judge(now)
        self._faults = tuple(faults)
        if self.bus.closed:
            return None
        changed = None
        if self._state is RobotState.ENABLED:
            silent = now - self._last_send_ok
            if faults:
                changed = self._go_safe(summary(faults), faults)
            elif silent > self.bus.feedback_timeout:
                changed = self._go_safe(
                    f'CAN sends failing for {silent:.3g} s (timeout '
                    f'{self.bus.feedback_timeout:g} s)', [])
            elif self._target is not None:
                # A target not sent yet goes now (a periodic tick, a period after the last
                # tick, always has the budget); one already sent is repeated only while the
                # budget is nearly full, so a repeat never takes the next command's setpoint.
                tokens = self._refill(now)
                if command or self._unsent or (
                        tokens >= SETPOINT_BURST - 0.5
                        and now - self._last_setpoint >= HOLD_REPEAT_PERIOD):
                    self._tokens = max(0.0, tokens - 1.0)
                    self._unsent = False
                    self._last_setpoint = now
                    self._send(lambda: self.bus.set_positions(self._target), now)
                else:
                    self._last_send_ok = now    # the drives hold the target they have
            else:
                self._last_send_ok = now
        else:
            # Disabled or safe: a drive in closed loop that should be idle is told again.
            armed = [f.node_id for f in faults if f.kind is FaultKind.WRONG_STATE]
            if armed:
                self.bus.disable(armed)
                self._grace_until = now + self.bus.heartbeat_timeout
        return changed

    def _expected(self, now: float) -> Optional[bool]:
        if now < self._grace_until:
            return None
        if self._state is RobotState.ENABLED:
            return True if self._confirmed else None
        if self._state is RobotState.SAFE and self.on_fault is OnFault.HOLD:
            return None               # healthy drives hold in closed loop, the others idle
        return False

    def doubts(self, states: Sequence[MotorState], now: float) -> List[DriveFault]:
        """Return the doubts about ``states`` at ``now``, the state left unjudged.

        What a reader of a snapshot (the node publishing it) needs: faults and silences,
        with this controller's timeouts and the protocol's names.
        """
        return self._judge(now, expect=None, states=states)

    def _judge(self, now: float, expect: Union[Optional[bool], EllipsisType] = ...,
               states: Optional[Sequence[MotorState]] = None) -> List[DriveFault]:
        proto = self.bus.protocol
        return judge(self.bus.states() if states is None else states, self._names, now=now,
                     heartbeat_timeout=self.bus.heartbeat_timeout,
                     encoder_timeout=self.bus.feedback_timeout,
                     expect_closed_loop=self._expected(now) if expect is ... else expect,
                     describe_error=proto.describe_error, describe_state=proto.describe_state)

    def _send(self, send: Callable[[], int], now: float) -> None:
        try:
            if send() == 0:
                self._last_send_ok = now
        except MotorBusError:
            pass                      # closed under us: close() already idled the drives

    def _go_safe(self, reason: str, faults: List[DriveFault]) -> ControllerStatus:
        """Make every drive safe and latch the reason (call with the lock held)."""
        self._state, self._reason = RobotState.SAFE, reason
        self._target, self._confirmed = None, False
        try:
            if self.on_fault is OnFault.HOLD:
                doubtful = {f.node_id for f in faults} or set(self.bus.node_ids)
                now = self._clock()
                hold = {s.node_id: s.position for s in self.bus.states()
                        if s.node_id not in doubtful
                        and s.encoder_age(now) <= self.bus.feedback_timeout}
                if hold:
                    self.bus.hold(hold)
                others = [n for n in self.bus.node_ids if n not in hold]
                if others:
                    self.bus.disable(others)
            else:
                self.bus.disable()
        except MotorBusError:
            pass
        _log.error('robot made safe (%s): %s', self.on_fault.value, reason)
        return ControllerStatus(self._state, reason, tuple(faults), False, self._ticks)

    def _notify(self, status: Optional[ControllerStatus]) -> None:
        if status is not None and self._on_change is not None:
            self._on_change(status)

    # --- commands ----------------------------------------------------------------------------

    def _refusal(self) -> Optional[str]:
        if self._state is RobotState.SAFE:
            return (f'the robot is in its safe state ({self._reason}): call ~/clear_errors, '
                    'then ~/enable')
        if self._state is RobotState.DISABLED:
            return 'drives are disabled: call ~/enable first'
        if not self._confirmed:
            return 'drives are being enabled: wait for ~/enable to answer'
        return None

    def command_angles(self, angles) -> np.ndarray:
        """Set the target motor angles [rad], shape (n_motors,).

        Raises
        ------
        CommandRefused
            The robot is not enabled (the reason says why).
        LimitError
            A value outside the limits, non-finite, or the wrong number of values.
        """
        return self._command(angles, lambda spool, v: spool.check_angles(v))

    def command_lengths(self, lengths) -> np.ndarray:
        """Set the target cable lengths [m], shape (n_motors,) (see :meth:`command_angles`)."""
        return self._command(lengths, lambda spool, v: spool.angles_for_lengths(v))

    def _command(self, values, to_angles) -> np.ndarray:
        changed = None
        with self._lock:
            refusal = self._refusal()
            if refusal:
                raise CommandRefused(refusal)
            arr = np.asarray(values, dtype=float)
            if arr.shape != (self._spool.n_motors,):
                raise LimitError(f'expected {self._spool.n_motors} values, got {arr.size}')
            target = np.array(to_angles(self._spool, arr), dtype=float)
            self._target, self._unsent = target, True
            # Out now, through a whole tick (the drives judged first), if the budget allows;
            # else the next periodic tick sends it (unless a newer command replaces it).
            now = self._clock()
            if not self.bus.closed and self._refill(now) >= 1.0:
                changed = self._step(now, command=True)
                self._due = now + self.period
                self._wake.set()
        self._notify(changed)
        return target.copy()

    def _wait_reports(self, since: float, what: Callable[[], bool]) -> bool:
        """Wait until every drive sent a heartbeat after ``since`` and ``what()`` holds."""
        deadline = self._clock() + self.enable_timeout
        while self._clock() < deadline and not self._stop.is_set():
            if all(s.heartbeat_stamp >= since for s in self.bus.states()) and what():
                return True
            time.sleep(0.002)
        return False

    def _late(self, since: float, want_closed_loop: Optional[bool]) -> str:
        late = []
        for name, s in zip(self._names, self.bus.states()):
            if not s.heartbeat_stamp >= since:
                late.append(f'{name}: no heartbeat')
            elif want_closed_loop is not None and s.enabled != want_closed_loop:
                late.append(f'{name}: {self.bus.protocol.describe_state(s.axis_state)}')
        return ', '.join(late)

    def enable(self) -> str:
        """Put every drive in closed loop, after checking their reported states.

        Asks every drive for its state, refuses when any is in doubt, arms them, and returns
        once every drive reports closed loop (within ``enable_timeout``). The previous target
        is dropped: the drives hold where they are until the next command.

        Returns
        -------
        str
            What was done, for the service answer.

        Raises
        ------
        CommandRefused
            In the safe state, a drive in doubt, or a drive that did not arm in time (then
            the robot goes safe).
        """
        with self._lock:
            if self._state is RobotState.SAFE:
                raise CommandRefused(f'the robot is in its safe state ({self._reason}): call '
                                     '~/clear_errors first')
            if self._state is RobotState.ENABLED:
                return 'already in closed loop'
        asked = self._clock()
        self.bus.request_state()
        # Wait for a report of every drive newer than the request, showing it idle as
        # commanded: a stale report still in flight (latency) would show the old state.
        fresh = self._wait_reports(
            asked, lambda: not self._judge(self._clock(), expect=False))
        with self._lock:
            faults = self._judge(self._clock(), expect=False)
            if not fresh or faults:
                doubt = summary(faults) or self._late(asked, None)
                raise CommandRefused(f'cannot enable: {doubt}')
            failures = 0
            if self.velocity_limit > 0:
                failures += self.bus.set_limits(self.velocity_limit, self.current_limit)
            self._target, self._confirmed = None, False
            self._state, self._reason = RobotState.ENABLED, ''
            self._last_send_ok = self._clock()
            armed = self._clock()
            failures += self.bus.enable()
            self.bus.request_state()
        ok = self._wait_reports(armed, lambda: all(s.enabled for s in self.bus.states()))
        with self._lock:
            if self._state is not RobotState.ENABLED:
                raise CommandRefused(f'enable failed: {self._reason}')
            if not ok:
                status = self._go_safe(
                    f'drives did not report closed loop within {self.enable_timeout:g} s '
                    f'of ~/enable ({self._late(armed, True)})', [])
            else:
                self._confirmed = True
                status = None
        self._notify(status)
        if status is not None:
            raise CommandRefused(f'enable failed: {status.reason}')
        self._notify(self.status())
        return 'closed loop' + (f' ({failures} frames not sent)' if failures else '')

    def disable(self) -> str:
        """Idle every drive (the safe state, if latched, stays latched)."""
        with self._lock:
            self._target, self._confirmed = None, False
            if self._state is not RobotState.SAFE:
                self._state = RobotState.DISABLED
            self._grace_until = self._clock() + self.bus.heartbeat_timeout
            failures = self.bus.disable()
            status = self.status()
        self._notify(status)
        message = 'idle' if status.state is not RobotState.SAFE else (
            'idle; the robot stays in its safe state until ~/clear_errors')
        return message + (f' ({failures} frames not sent)' if failures else '')

    def stop(self) -> str:
        """Estop every drive and latch the safe state."""
        with self._lock:
            self._state, self._reason = RobotState.SAFE, 'Estop requested (~/stop)'
            self._target, self._confirmed = None, False
            failures = self.bus.estop()
            status = self.status()
        _log.warning('Estop sent to every motor')
        self._notify(status)
        return 'Estop sent to every motor' + (
            f' ({failures} frames not sent)' if failures else '')

    def clear_errors(self) -> str:
        """Clear the drives' errors and the latched safe state (the drives stay as they are).

        Returns
        -------
        str
            What was done and what the drives are doing now.
        """
        with self._lock:
            failures = self.bus.clear_errors()
            was_safe = self._state is RobotState.SAFE
            if was_safe and not failures:
                self._state, self._reason = RobotState.DISABLED, ''
                self._grace_until = self._clock() + self.bus.heartbeat_timeout
                # Holding drives (on_fault: hold) are idled now: enable re-arms them all.
                self.bus.disable()
            status = self.status()
        self._notify(status)
        if failures:
            return f'errors not cleared: {failures} frames not sent'
        if status.state is RobotState.ENABLED:
            return 'errors cleared; the drives stay in closed loop'
        return 'errors cleared; the drives are idle until ~/enable'

    def zero(self) -> Tuple[np.ndarray, SpoolMapping]:
        """Take the current positions as the zero angles (the current cables as rest lengths).

        The angle limits and the cable length range do not move
        (:meth:`SpoolMapping.rezeroed`).

        Returns
        -------
        positions : ndarray, shape (n_motors,)
            The new zero angles [rad].
        spool : SpoolMapping
            The new mapping.

        Raises
        ------
        CommandRefused
            The safe state, a drive in doubt, or positions outside the limits.
        """
        with self._lock:
            if self._state is RobotState.SAFE:
                raise CommandRefused(f'cannot zero in the safe state ({self._reason}): call '
                                     '~/clear_errors first')
            faults = self._judge(self._clock(), expect=None)
            if faults:
                raise CommandRefused(f'cannot zero: {summary(faults)}')
            positions, _ = self.bus.positions_and_velocities()
            try:
                spool = self._spool.rezeroed(positions)
            except LimitError as exc:
                raise CommandRefused(f'cannot zero: {exc}') from None
            self._spool = spool
            return positions, spool
