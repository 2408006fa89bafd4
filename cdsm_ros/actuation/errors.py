"""Exceptions of the actuation package.

Everything raised on purpose by :mod:`cdsm_ros.actuation` derives from :class:`ActuationError`.
Configuration and data errors are also :class:`ValueError` and bus failures are also
:class:`RuntimeError`, so callers that only know the built-in types (``spin_node``) still catch
them with a one-line reason.
"""

from __future__ import annotations


class ActuationError(Exception):
    """Base of every error raised on purpose by the actuation package."""


class ConfigError(ActuationError, ValueError):
    """A parameter or a combination of parameters is invalid."""


class LimitError(ActuationError, ValueError):
    """A motor angle or cable length is outside its allowed range, or not finite."""


class ProtocolError(ActuationError, ValueError):
    """A CAN frame cannot be encoded or decoded (bad DLC, unknown command, bad value)."""


class BusLoadError(ConfigError):
    """The configured traffic does not fit the CAN bus with the required margin."""


class MotorBusError(ActuationError, RuntimeError):
    """The CAN bus cannot be opened or used (wraps ``can.CanError`` and ``OSError``)."""
