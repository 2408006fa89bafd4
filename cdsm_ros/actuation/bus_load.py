"""CAN bus load budget from the configuration (the virtual bus has no bitrate to overload).

Classic CAN with 11-bit ids carries ``47 + 8 n`` bits per frame of ``n`` data bytes, plus at
most ``floor((34 + 8 n - 1) / 4)`` stuff bits; the budget uses that worst case.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence, Tuple

from cdsm_ros.actuation.errors import BusLoadError, ConfigError

DEFAULT_MAX_FRACTION = 0.5


def frame_bits(n_bytes: int, worst_case: bool = True) -> int:
    """Bits on the wire of one classic frame with an 11-bit id and ``n_bytes`` of data.

    Parameters
    ----------
    n_bytes : int
        Data length, 0..8.
    worst_case : bool
        Include the maximum number of stuff bits (True) or count nominal bits only.
    """
    if not 0 <= int(n_bytes) <= 8:
        raise ConfigError(f'a classic CAN frame has 0..8 data bytes, got {n_bytes}')
    nominal = 47 + 8 * int(n_bytes)
    return nominal + ((34 + 8 * int(n_bytes) - 1) // 4 if worst_case else 0)


@dataclass(frozen=True)
class Traffic:
    """One cyclic frame stream: ``count`` frames of ``n_bytes`` each at ``rate`` Hz."""

    name: str
    n_bytes: int
    rate: float
    count: int = 1

    @property
    def frames_per_second(self) -> float:
        """Frames per second of this stream."""
        return self.rate * self.count

    def bits_per_second(self, worst_case: bool = True) -> float:
        """Bits per second of this stream."""
        return self.frames_per_second * frame_bits(self.n_bytes, worst_case)


@dataclass(frozen=True)
class BusLoad:
    """Result of a budget: load fraction of the bitrate and its parts."""

    bitrate: float
    frames_per_second: float
    bits_per_second: float
    traffic: Tuple[Traffic, ...]

    @property
    def fraction(self) -> float:
        """Share of the bitrate used, worst case (0..1, can exceed 1)."""
        return self.bits_per_second / self.bitrate

    def summary(self) -> str:
        """One line with the numbers."""
        parts = ', '.join(
            f'{t.name} {t.count} x {t.rate:g} Hz x {t.n_bytes} B' for t in self.traffic)
        return (f'{self.fraction:.1%} of {self.bitrate:g} bit/s ({self.frames_per_second:g} '
                f'frames/s, {self.bits_per_second:g} bit/s worst-case stuffing: {parts})')


def estimate_load(traffic: Sequence[Traffic], bitrate: float,
                  worst_case: bool = True) -> BusLoad:
    """Sum the traffic streams for ``bitrate`` [bit/s]."""
    if not bitrate > 0:
        raise ConfigError(f'bitrate must be > 0 bit/s, got {bitrate}')
    for t in traffic:
        if t.rate < 0 or t.count < 0:
            raise ConfigError(f'traffic {t.name}: rate and count must be >= 0, got {t}')
    return BusLoad(
        bitrate=float(bitrate),
        frames_per_second=sum(t.frames_per_second for t in traffic),
        bits_per_second=sum(t.bits_per_second(worst_case) for t in traffic),
        traffic=tuple(traffic))


def motor_traffic(n_motors: int, control_rate: float, encoder_rate: float,
                  heartbeat_rate: float) -> Tuple[Traffic, ...]:
    """List the cyclic traffic of ``n_motors`` ODrive-style drives (8-byte frames).

    Parameters
    ----------
    n_motors : int
        Number of drives.
    control_rate : float
        Setpoint rate per motor [Hz] (Set_Input_Pos).
    encoder_rate, heartbeat_rate : float
        Cyclic feedback rates per motor [Hz] (Get_Encoder_Estimates, Heartbeat).
    """
    return (Traffic('setpoints', 8, control_rate, n_motors),
            Traffic('encoder estimates', 8, encoder_rate, n_motors),
            Traffic('heartbeats', 8, heartbeat_rate, n_motors))


def check_bus_load(n_motors: int, control_rate: float, encoder_rate: float,
                   heartbeat_rate: float, bitrate: float,
                   max_fraction: float = DEFAULT_MAX_FRACTION) -> BusLoad:
    """Budget the motor traffic and refuse it above ``max_fraction`` of the bus.

    Returns
    -------
    BusLoad
        The budget, when it fits.

    Raises
    ------
    BusLoadError
        With the load, the limit and the traffic in the message.
    """
    if not 0.0 < max_fraction <= 1.0:
        raise ConfigError(f'max bus load fraction must be in (0, 1], got {max_fraction}')
    load = estimate_load(motor_traffic(n_motors, control_rate, encoder_rate, heartbeat_rate),
                         bitrate)
    if load.fraction > max_fraction:
        raise BusLoadError(
            f'CAN bus load {load.summary()} exceeds the safe limit of {max_fraction:.0%}: '
            'lower the control or feedback rates, use fewer motors per bus or a higher bitrate')
    return load
