"""The actuation stack from a plain dict of parameters, without ROS.

:class:`ActuationConfig` holds the ``actuation:`` block of ``config/cdsm.yaml`` (its defaults
*are* that block: they and the ranges come from the spec the node declares its ROS parameters
from, :data:`cdsm_ros.params.ACTUATION`), validates it,
and is what an :class:`~cdsm_ros.actuation.stack.ActuationStack` (simulator if requested,
motor bus, spool mapping, bus load budget) is made from. ``cdsm run``, the bringup and the
actuator node all go through here.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
import logging
import math
import numbers
from pathlib import Path
from typing import Any, Callable, Dict, Mapping, Optional, Tuple, TYPE_CHECKING, Union

import can

from cdsm_ros.actuation.bus_load import BusLoad, check_bus_load
from cdsm_ros.actuation.controller import CommandRefused, ControllerStatus
from cdsm_ros.actuation.errors import ConfigError
from cdsm_ros.actuation.protocols import available_protocols
from cdsm_ros.actuation.safety import OnFault
from cdsm_ros.actuation.spool import SpoolMapping
from cdsm_ros.params.actuation import ACTUATION
from cdsm_ros.params.spec import PER_MOTOR

if TYPE_CHECKING:
    from cdsm_ros.actuation.stack import ActuationStack

_log = logging.getLogger(__name__)

PREFIX = ACTUATION.prefix

#: Default of every parameter by local name (``'control_rate'``), from the spec
#: (:data:`cdsm_ros.params.actuation.ACTUATION`): the ``actuation:`` block of config/cdsm.yaml.
DEFAULTS: Dict[str, Any] = ACTUATION.defaults(local=True)

# What __post_init__ checks, by kind, from the spec's types, ranges and length rules.
_STRINGS = ACTUATION.local_names(lambda p: p.type == 'str' and p.name != 'actuation.on_fault')
_FLAGS = ACTUATION.local_names(lambda p: p.type == 'bool')
_INTEGERS = ACTUATION.local_names(lambda p: p.type == 'int')
_RANGED = ACTUATION.local_names(lambda p: p.type in ('int', 'float') and p.has_range)
_PER_MOTOR = ACTUATION.local_names(lambda p: p.type == 'float[]' and p.length == PER_MOTOR)
_NODE_IDS = ACTUATION['actuation.node_ids']


def _list(name: str, value, kind) -> tuple:
    if isinstance(value, (str, bytes)) or not hasattr(value, '__iter__'):
        raise ConfigError(f'actuation.{name}: expected a list, got {value!r}')
    try:
        out = tuple(kind(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f'actuation.{name}: {exc}') from None
    return out


@dataclass(frozen=True)
class ActuationConfig:
    """Validated actuation parameters (SI units; see :data:`~cdsm_ros.params.ACTUATION`).

    The fields are the spec's entries by local name, in its order (a test checks it); their
    defaults and the ranges checked come from the spec.
    """

    interface: str = DEFAULTS['interface']
    channel: str = DEFAULTS['channel']
    bitrate: int = DEFAULTS['bitrate']
    protocol: str = DEFAULTS['protocol']
    node_ids: Tuple[int, ...] = tuple(DEFAULTS['node_ids'])
    motor_names: Tuple[str, ...] = tuple(DEFAULTS['motor_names'])
    simulate: bool = DEFAULTS['simulate']
    enable_on_start: bool = DEFAULTS['enable_on_start']
    control_rate: float = DEFAULTS['control_rate']
    thread_priority: int = DEFAULTS['thread_priority']
    switch_interval: float = DEFAULTS['switch_interval']
    feedback_timeout: float = DEFAULTS['feedback_timeout']
    heartbeat_timeout: float = DEFAULTS['heartbeat_timeout']
    on_fault: str = DEFAULTS['on_fault']
    spool_radius: Tuple[float, ...] = tuple(DEFAULTS['spool_radius'])
    winding_sign: Tuple[float, ...] = tuple(DEFAULTS['winding_sign'])
    rest_length: Tuple[float, ...] = tuple(DEFAULTS['rest_length'])
    zero_angle: Tuple[float, ...] = tuple(DEFAULTS['zero_angle'])
    angle_min: Tuple[float, ...] = tuple(DEFAULTS['angle_min'])
    angle_max: Tuple[float, ...] = tuple(DEFAULTS['angle_max'])
    encoder_rate: float = DEFAULTS['encoder_rate']
    heartbeat_rate: float = DEFAULTS['heartbeat_rate']
    max_bus_load: float = DEFAULTS['max_bus_load']
    velocity_limit: float = DEFAULTS['velocity_limit']
    current_limit: float = DEFAULTS['current_limit']
    accel_limit: float = DEFAULTS['accel_limit']
    send_timeout: float = DEFAULTS['send_timeout']
    diagnostics_period: float = DEFAULTS['diagnostics_period']
    spool: SpoolMapping = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        set_ = object.__setattr__
        for name in _STRINGS:
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ConfigError(f'actuation.{name} must be a non-empty string')
        if self.protocol not in available_protocols():
            raise ConfigError(f'actuation.protocol {self.protocol!r} is not one of '
                              f'{available_protocols()}')
        set_(self, 'node_ids', _list('node_ids', self.node_ids, int))
        set_(self, 'motor_names', _list('motor_names', self.motor_names, str))
        n = len(self.node_ids)
        if n == 0 or len(set(self.node_ids)) != n:
            raise ConfigError(f'actuation.node_ids must be distinct and non-empty, got '
                              f'{list(self.node_ids)}')
        bad = [i for i in self.node_ids if not _NODE_IDS.in_range(i)]
        if bad:
            raise ConfigError(f'actuation.node_ids must be in {_NODE_IDS.minimum}..'
                              f'{_NODE_IDS.maximum}, got {bad}')
        if len(self.motor_names) != n or len(set(self.motor_names)) != n:
            raise ConfigError(f'actuation.motor_names: expected {n} distinct names (one per '
                              f'node id), got {list(self.motor_names)}')
        for name in _PER_MOTOR:
            values = _list(name, getattr(self, name), float)
            if len(values) != n:
                raise ConfigError(f'actuation.{name}: expected {n} values (one per motor), '
                                  f'got {len(values)}')
            set_(self, name, values)
        for name in _FLAGS:
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f'actuation.{name} must be true or false')
        for name in _INTEGERS:              # not int(): 2.5 must be refused, not truncated
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real) \
                    or not float(value).is_integer():
                raise ConfigError(f'actuation.{name} must be an integer, got {value!r}')
            set_(self, name, int(value))
        OnFault.parse(self.on_fault)
        for name in _RANGED:
            param = ACTUATION[PREFIX + name]
            try:
                value = float(getattr(self, name))
            except (TypeError, ValueError):
                value = math.nan
            if not param.in_range(value):
                raise ConfigError(f'actuation.{name} must be finite and in '
                                  f'{param.range_text()}, got {getattr(self, name)!r}')
        # The safety policy judges each drive on its heartbeats and its encoder frames: a
        # timeout shorter than two of their periods would make the robot safe on one late
        # frame.
        for rate, timeout in (('encoder_rate', 'feedback_timeout'),
                              ('heartbeat_rate', 'heartbeat_timeout')):
            period = 1.0 / getattr(self, rate)
            if getattr(self, timeout) < 2.0 * period:
                raise ConfigError(
                    f'actuation.{timeout} = {getattr(self, timeout)!r} s is shorter than two '
                    f'periods of actuation.{rate} = {getattr(self, rate)!r} Hz '
                    f'({2.0 * period:.6g} s): raise the timeout or the rate')
        set_(self, 'spool', SpoolMapping(
            radius=self.spool_radius, winding_sign=self.winding_sign,
            rest_length=self.rest_length, zero_angle=self.zero_angle,
            angle_min=self.angle_min, angle_max=self.angle_max, names=self.motor_names))

    @property
    def n_motors(self) -> int:
        """Number of motors."""
        return len(self.node_ids)

    @classmethod
    def from_params(cls, params: Optional[Mapping[str, Any]] = None) -> 'ActuationConfig':
        """Build from a dict: the ``actuation:`` block, or keys prefixed ``actuation.``.

        Missing keys take the defaults; unknown keys are an error (a typo must not silently
        run the defaults).

        Raises
        ------
        ConfigError
            Unknown key or invalid value (names the parameter).
        """
        values = {}
        for key, value in (params or {}).items():
            name = key[len(PREFIX):] if key.startswith(PREFIX) else key
            if PREFIX + name not in ACTUATION:
                raise ConfigError(f'unknown actuation parameter {key!r}; known: '
                                  f'{sorted(DEFAULTS)}')
            values[name] = value
        return cls(**values)

    @classmethod
    def from_yaml(cls, path: Union[str, Path], node: str = '/**') -> 'ActuationConfig':
        """Read the ``actuation.*`` parameters a node gets from a ROS params file.

        Raises
        ------
        ParamsFileError, ConfigError
            (ValueErrors) A file that cannot be read, or bad values (named).
        """
        from cdsm_ros.params.file import load_params
        params = load_params(path, node)
        return cls.from_params({k: v for k, v in params.items() if k.startswith(PREFIX)})

    def to_params(self) -> Dict[str, Any]:
        """Plain dict of the parameters (lists for arrays), the inverse of from_params."""
        out = {}
        for f in fields(self):
            if f.init:
                value = getattr(self, f.name)
                out[f.name] = list(value) if isinstance(value, tuple) else value
        return out

    def bus_load(self) -> BusLoad:
        """Worst-case bus load of this configuration; BusLoadError above max_bus_load."""
        return check_bus_load(self.n_motors, self.control_rate, self.encoder_rate,
                              self.heartbeat_rate, self.bitrate, self.max_bus_load)

    def build(self, bus: Optional[can.BusABC] = None,
              on_change: Optional[Callable[[ControllerStatus], None]] = None
              ) -> 'ActuationStack':
        """Open the whole stack and, with ``enable_on_start``, enable it: the one-call form.

        For scripts and tests; the actuator node takes the steps one by one
        (:class:`~cdsm_ros.actuation.stack.ActuationStack`: ``open()`` on configure,
        ``enable()`` on activate). A refused enable is logged, and the stack stays open with
        the drives idle.

        Parameters
        ----------
        bus : can.BusABC, optional
            Use this bus for the motors instead of opening ``interface``/``channel``.
        on_change : callable, optional
            Called with each new state of the robot (the control loop's safety decisions).

        Raises
        ------
        BusLoadError, ConfigError, MotorBusError
        """
        from cdsm_ros.actuation.stack import ActuationStack   # it imports this module
        stack = ActuationStack(self, bus=bus, on_change=on_change).open()
        if self.enable_on_start:
            try:
                stack.enable()
            except CommandRefused as exc:
                _log.error('actuation.enable_on_start: %s', exc)
        return stack
