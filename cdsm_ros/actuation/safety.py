"""The safety policy: which drive states put the whole robot in its safe state.

The motors pull cables through a soft body, so one drive that stops while the others keep
pulling bends (or tears) the robot. Any doubt about any drive therefore stops all of them.
:func:`judge` names every doubt in a snapshot of the drives' states:

- ``faulted``: the drive reports an axis error;
- ``no_heartbeat``: no heartbeat (the frame that carries the axis state and errors) within
  ``heartbeat_timeout``: its state and errors are unknown;
- ``no_encoder``: no encoder frame within ``encoder_timeout``: its position is unknown;
- ``wrong_state``: the drive reports a state other than the commanded one (not in closed
  loop while the robot is enabled, in closed loop while it is disabled).

What the robot does about a doubt (the safe state, latched until ``~/clear_errors`` and
``~/enable``) is :class:`~cdsm_ros.actuation.controller.MotorController`'s job; this module
only decides, with no I/O, so it is tested on plain states.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import math
from typing import Callable, List, Optional, Sequence

from cdsm_ros.actuation.errors import ConfigError
from cdsm_ros.actuation.motor_bus import MotorState


class OnFault(str, enum.Enum):
    """What every drive is set to when the robot goes safe (``actuation.on_fault``)."""

    #: No torque on any drive: the cables go slack and the soft body relaxes.
    IDLE = 'idle'
    #: The healthy drives hold their measured position; the doubtful ones go idle.
    HOLD = 'hold'

    @classmethod
    def parse(cls, value: str) -> 'OnFault':
        """Return the member named ``value``; ConfigError naming the allowed values."""
        try:
            return cls(value)
        except ValueError:
            raise ConfigError(f'actuation.on_fault must be one of '
                              f'{[m.value for m in cls]}, got {value!r}') from None


class FaultKind(str, enum.Enum):
    """Why a drive is in doubt."""

    FAULTED = 'faulted'
    NO_HEARTBEAT = 'no_heartbeat'
    NO_ENCODER = 'no_encoder'
    WRONG_STATE = 'wrong_state'


@dataclass(frozen=True)
class DriveFault:
    """One doubt about one drive.

    Attributes
    ----------
    motor : str
        Motor name.
    node_id : int
        CAN node id.
    kind : FaultKind
        The rule that fired.
    detail : str
        What was seen, with values and units (``'no heartbeat for 0.62 s (timeout 0.5 s)'``).
    """

    motor: str
    node_id: int
    kind: FaultKind
    detail: str

    def __str__(self) -> str:
        return f'{self.motor} (node {self.node_id}): {self.detail}'


def _silence(age: float, timeout: float, what: str) -> str:
    if math.isinf(age):
        return f'no {what} received yet'
    return f'no {what} for {age:.3g} s (timeout {timeout:g} s)'


def judge(states: Sequence[MotorState], names: Sequence[str], *, now: float,
          heartbeat_timeout: float, encoder_timeout: float,
          expect_closed_loop: Optional[bool],
          describe_error: Callable[[int], str] = hex,
          describe_state: Callable[[int], str] = str) -> List[DriveFault]:
    """Return every doubt about the drives in ``states`` at time ``now``.

    Parameters
    ----------
    states : sequence of MotorState, length n_motors
        Latest state of each drive (:meth:`MotorBus.states`).
    names : sequence of str, length n_motors
        Motor names, same order.
    now : float
        Current time on the states' monotonic clock [s].
    heartbeat_timeout, encoder_timeout : float
        Longest allowed silence of the heartbeats and of the encoder frames [s].
    expect_closed_loop : bool or None
        The commanded state: True (enabled), False (disabled), None (a transition is under
        way: the state is not judged).
    describe_error, describe_state : callable
        The protocol's names of error bits and axis states, for the details.

    Returns
    -------
    list of DriveFault
        In motor order; empty when every drive is healthy.
    """
    faults: List[DriveFault] = []
    for name, s in zip(names, states):
        def add(kind: FaultKind, detail: str, s: MotorState = s, name: str = name) -> None:
            faults.append(DriveFault(name, s.node_id, kind, detail))

        if s.faulted:
            add(FaultKind.FAULTED, f'axis error {describe_error(s.axis_error)}')
        heartbeat_age = s.heartbeat_age(now)
        if heartbeat_age > heartbeat_timeout:
            add(FaultKind.NO_HEARTBEAT, _silence(heartbeat_age, heartbeat_timeout, 'heartbeat'))
        encoder_age = s.encoder_age(now)
        if encoder_age > encoder_timeout:
            add(FaultKind.NO_ENCODER, _silence(encoder_age, encoder_timeout, 'encoder frame'))
        if (expect_closed_loop is not None and heartbeat_age <= heartbeat_timeout
                and not s.faulted and s.enabled != expect_closed_loop):
            want = 'closed loop' if expect_closed_loop else 'idle'
            add(FaultKind.WRONG_STATE, f'reports {describe_state(s.axis_state)}, commanded '
                                       f'{want}')
    return faults


def summary(faults: Sequence[DriveFault]) -> str:
    """One line naming every doubt (``'motor_2 (node 2): ...; motor_3 (node 3): ...'``)."""
    return '; '.join(str(f) for f in faults)
