"""Actuation: spool mapping, CAN motor protocols, motor bus and simulator (no ROS).

Public API
----------
SpoolMapping
    Motor angles <-> cable lengths, with angle limits.
MotorBus, MotorState, BusStats
    Motors on one python-can bus: commands out, latest feedback in.
ODriveSimulator
    Simulated ODrive CANSimple drives on the same bus.
ActuationConfig, ActuationStack
    The whole stack from a dict of parameters (the ``actuation:`` block); the stack opens
    and enables in explicit steps (``open()``, ``enable()``, ``disable()``, ``close()``).
check_bus_load, estimate_load, frame_bits
    CAN bus load budget.
get_protocol
    Protocol registry (``'odrive_cansimple'``).
"""

from cdsm_ros.actuation.bus_load import BusLoad, check_bus_load, estimate_load, frame_bits
from cdsm_ros.actuation.config import ActuationConfig, DEFAULTS
from cdsm_ros.actuation.errors import (ActuationError, BusLoadError, ConfigError, LimitError,
                                       MotorBusError, ProtocolError)
from cdsm_ros.actuation.motor_bus import BusStats, MotorBus, MotorState
from cdsm_ros.actuation.odrive_sim import ODriveSimulator
from cdsm_ros.actuation.protocols import Feedback, get_protocol, MotorProtocol
from cdsm_ros.actuation.spool import SpoolMapping
from cdsm_ros.actuation.stack import ActuationStack

__all__ = [
    'ActuationConfig', 'ActuationError', 'ActuationStack', 'BusLoad', 'BusLoadError',
    'BusStats', 'ConfigError', 'DEFAULTS', 'Feedback', 'LimitError', 'MotorBus',
    'MotorBusError', 'MotorProtocol', 'ODriveSimulator', 'MotorState', 'ProtocolError',
    'SpoolMapping', 'check_bus_load', 'estimate_load', 'frame_bits', 'get_protocol',
]
