"""The actuation stack of one configuration: simulator, motor bus, control loop (no ROS).

Constructing an :class:`ActuationStack` opens nothing. The steps are explicit, in the order
of a ROS 2 hardware driver's lifecycle (the actuator node maps its transitions onto them):

=================  ===========================================================================
:meth:`open`       bus-load check, simulator (``simulate``), motor bus, control loop thread
                   (at ``thread_priority``, the process's GIL switch interval at most
                   ``switch_interval``); the drives stay idle (configure)
:meth:`enable`     every drive in closed loop, after checking their reported states (activate)
:meth:`disable`    every drive idle; the bus stays open (deactivate)
:meth:`close`      control loop stopped, every drive idle, bus closed, simulator stopped,
                   switch interval put back (cleanup, shutdown)
=================  ===========================================================================

:meth:`ActuationConfig.build <cdsm_ros.actuation.config.ActuationConfig.build>` is the
one-call form for scripts and tests: open, then enable when ``enable_on_start`` is true.
"""

from __future__ import annotations

import logging
from typing import Callable, Optional

import can

from cdsm_ros.actuation.bus_load import BusLoad
from cdsm_ros.actuation.config import ActuationConfig
from cdsm_ros.actuation.controller import ControllerStatus, MotorController
from cdsm_ros.actuation.errors import MotorBusError
from cdsm_ros.actuation.motor_bus import MotorBus
from cdsm_ros.actuation.odrive_sim import ODriveSimulator
from cdsm_ros.actuation.realtime import fifo_inherited, shorter_switch_interval
from cdsm_ros.actuation.safety import OnFault
from cdsm_ros.actuation.spool import SpoolMapping

_log = logging.getLogger(__name__)


class ActuationStack:
    """Simulator (optional), motor bus, spool mapping and control loop of one configuration.

    Nothing is opened until :meth:`open`; :meth:`close` stops the control loop, makes the
    motors idle, then stops the simulator, and is safe to call twice (or before ``open``).

    Parameters
    ----------
    config : ActuationConfig
        The configuration.
    bus : can.BusABC, optional
        Use this bus for the motors instead of opening ``interface``/``channel``.
    on_change : callable, optional
        Passed to :class:`~cdsm_ros.actuation.controller.MotorController`.
    on_encoder_cycle : callable, optional
        Passed to :class:`~cdsm_ros.actuation.motor_bus.MotorBus`: called from the receive
        thread on every complete measurement, and every two encoder periods while none
        completes (``overdue_after``: the motors that still answer).

    Attributes
    ----------
    load : BusLoad or None
        Worst-case bus load, once :meth:`open` has checked it.
    simulator : ODriveSimulator or None
        The simulated drives (``simulate``), while open.
    bus : MotorBus or None
        The motor bus, once opened (it stays, closed, after :meth:`close`).
    controller : MotorController or None
        The control loop, once opened.
    priority_problem : str or None
        Why ``thread_priority`` could not be applied by :meth:`open` (see
        :mod:`cdsm_ros.actuation.realtime`); None when it was, or when it is 0.
    """

    def __init__(self, config: ActuationConfig, bus: Optional[can.BusABC] = None,
                 on_change: Optional[Callable[[ControllerStatus], None]] = None,
                 on_encoder_cycle: Optional[Callable[[float], None]] = None):
        self.config = config
        self._can_bus = bus
        self._on_change = on_change
        self._on_encoder_cycle = on_encoder_cycle
        self.load: Optional[BusLoad] = None
        self.simulator: Optional[ODriveSimulator] = None
        self.bus: Optional[MotorBus] = None
        self.controller: Optional[MotorController] = None
        #: Why ``thread_priority`` could not be applied at :meth:`open` (None: applied, or 0).
        self.priority_problem: Optional[str] = None
        self._release_switch: Callable[[], None] = lambda: None

    @property
    def is_open(self) -> bool:
        """True between :meth:`open` and :meth:`close`."""
        return self.bus is not None and not self.bus.closed

    def open(self) -> 'ActuationStack':  # noqa: A003 - io's and python-can's name
        """Check the bus load, start the simulator, open the motor bus, start the control loop.

        The drives are left as they are (idle after power-up): :meth:`enable` arms them.

        Returns
        -------
        ActuationStack
            ``self``, for ``stack = ActuationStack(cfg).open()``.

        Raises
        ------
        BusLoadError, ConfigError
            (ValueErrors) The worst-case bus load is above ``max_bus_load``, or bad values.
        MotorBusError
            (RuntimeError) The CAN interface cannot be opened, or the stack was closed.
        """
        if self.is_open:
            return self
        if self.bus is not None:
            raise MotorBusError('this actuation stack was closed: build a new one')
        config = self.config
        self.load = config.bus_load()          # before anything opens: refuse, open nothing
        # A control tick due waits for the GIL at most this long (see realtime).
        self._release_switch = shorter_switch_interval(config.switch_interval)
        # Every thread started here (simulator, receive, control loop) inherits the priority.
        try:
            with fifo_inherited(config.thread_priority) as problem:
                self.priority_problem = problem
                self._start_threads(config)
        except BaseException:
            self._release_switch()
            raise
        _log.info('actuation: %d motors, bus load %s', config.n_motors, self.load.summary())
        return self

    def _start_threads(self, config: ActuationConfig) -> None:
        if config.simulate:
            # Started first, so the drives listen before the host sends its first command.
            self.simulator = ODriveSimulator(
                config.node_ids, channel=config.channel, interface=config.interface,
                encoder_rate=config.encoder_rate, heartbeat_rate=config.heartbeat_rate,
                velocity_limit=config.velocity_limit or 20.0, accel_limit=config.accel_limit)
        try:
            kwargs = {'receive_own_messages': False} if config.interface == 'virtual' else {}
            self.bus = MotorBus(
                config.node_ids, bus=self._can_bus, interface=config.interface,
                channel=config.channel,
                bitrate=config.bitrate if config.interface != 'virtual' else None,
                protocol=config.protocol, feedback_timeout=config.feedback_timeout,
                heartbeat_timeout=config.heartbeat_timeout,
                send_timeout=config.send_timeout, bus_kwargs=kwargs,
                on_encoder_cycle=self._on_encoder_cycle,
                # Two encoder periods without a complete measurement: a drive is silent.
                overdue_after=2.0 / config.encoder_rate)
        except Exception:
            if self.simulator is not None:
                self.simulator.close()
                self.simulator = None
            raise
        self.controller = MotorController(
            self.bus, config.spool, rate=config.control_rate,
            on_fault=OnFault.parse(config.on_fault), velocity_limit=config.velocity_limit,
            current_limit=config.current_limit, on_change=self._on_change)
        self.controller.start()

    def _opened(self) -> MotorController:
        if not self.is_open or self.controller is None:
            raise MotorBusError('the actuation stack is not open: call open() first')
        return self.controller

    def enable(self) -> str:
        """Put every drive in closed loop (:meth:`MotorController.enable`).

        Raises
        ------
        CommandRefused
            A drive in doubt, the safe state, or drives that did not arm in time.
        MotorBusError
            The stack is not open.
        """
        return self._opened().enable()

    def disable(self) -> str:
        """Idle every drive (:meth:`MotorController.disable`); the bus stays open.

        Raises
        ------
        MotorBusError
            The stack is not open.
        """
        return self._opened().disable()

    @property
    def spool(self) -> SpoolMapping:
        """The active spool mapping (``~/zero`` replaces it); the configured one until open."""
        return self.controller.spool if self.controller is not None else self.config.spool

    @property
    def idle_on_close(self) -> bool:
        """True once :meth:`close` has sent IDLE to every drive, or if nothing was opened."""
        return self.bus.idle_on_close if self.bus is not None else True

    def close(self) -> None:
        """Control loop stopped, motors idle, receive thread stopped, simulator stopped."""
        try:
            if self.controller is not None:
                self.controller.close()
            if self.bus is not None:
                self.bus.close()
        finally:
            if self.simulator is not None:
                self.simulator.close()
            self._release_switch()

    def __enter__(self) -> 'ActuationStack':
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()
