"""The setpoint of a trial at any time: linear ramp from the previous target, then hold.

Ramps are linear in motor-angle space. The spool mapping is affine, so that is the same
straight line in cable-length space: a step of either kind can follow a step of the other.
"""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass
import enum
from typing import List, Optional

import numpy as np

from cdsm_ros.trials.limits import TrialLimits
from cdsm_ros.trials.schema import MOTOR_ANGLES, Trial, TrialError


class Phase(str, enum.Enum):
    """Where a setpoint is in its step (a str: ``Phase.RAMP == 'ramp'``)."""

    RAMP = 'ramp'
    HOLD = 'hold'
    DONE = 'done'           # past the end: the last target

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True, eq=False)
class Setpoint:
    """What to command at one instant.

    Attributes
    ----------
    step : int
        1-based index of the explicit step being played.
    n_steps : int
        Number of explicit steps.
    label : str
        The step's label (``'step 3 (circle point 5/24)'``).
    phase : Phase
        ``RAMP``, ``HOLD`` or ``DONE`` (past the end: the last target).
    elapsed, phase_duration : float
        Seconds into the phase, and its length.
    kind : str
        ``'motor_angles'`` or ``'cable_lengths'``: the topic to publish on.
    angles : numpy.ndarray, shape (n_motors,)
        Motor angles [rad].
    values : numpy.ndarray, shape (n_motors,)
        What to publish: ``angles`` [rad] or the cable lengths [m].
    """

    step: int
    n_steps: int
    label: str
    phase: Phase
    elapsed: float
    phase_duration: float
    kind: str
    angles: np.ndarray
    values: np.ndarray

    def progress(self) -> str:
        """One progress line, e.g. ``'step 3/8 hold 1.2/2.0 s'``."""
        if self.phase is Phase.DONE:
            return f'step {self.n_steps}/{self.n_steps} done'
        return (f'step {self.step}/{self.n_steps} {self.phase} '
                f'{self.elapsed:.1f}/{self.phase_duration:.1f} s')


class Schedule:
    """Time-parameterised targets of a trial.

    Parameters
    ----------
    trial : Trial
        The validated trial.
    limits : TrialLimits
        The robot (spool mapping for lengths, velocity limit for ramps).
    start_angles : array-like, shape (n_motors,), optional
        Motor angles [rad] the first ramp starts from (the measured state); default the zero
        angles (every cable at its rest length).

    Raises
    ------
    ValueError
        A start angle that is not finite (NaN, inf), naming the motor.
    TrialError
        A ramp that needs a motor faster than ``actuation.velocity_limit`` (when > 0), naming
        the step.
    """

    def __init__(self, trial: Trial, limits: TrialLimits, start_angles=None):
        self.trial = trial
        self.limits = limits
        spool = limits.spool
        start = spool.zero_angle if start_angles is None else start_angles
        self.start_angles = np.asarray(start, float).reshape(spool.n_motors)
        bad = np.flatnonzero(~np.isfinite(self.start_angles))
        if bad.size:
            i = int(bad[0])
            value = float(self.start_angles[i])
            raise ValueError(f'start angle of {spool.names[i]} is {value!r} rad: a ramp can '
                             'start only from finite motor angles')
        self._begin: List[float] = []
        self._from: List[np.ndarray] = []
        t, prev = 0.0, self.start_angles
        for step in trial.steps:
            travel = float(np.max(np.abs(step.angles - prev)))
            if limits.velocity_limit > 0 and step.ramp_time > 0 \
                    and travel / step.ramp_time > limits.velocity_limit:
                raise TrialError(
                    f'{trial.source}: {step.label}: field {"ramp_time"!r} = {step.ramp_time!r} is '
                    f'not allowed: a motor would move {travel:.4g} rad in it, '
                    f'{travel / step.ramp_time:.4g} rad/s > actuation.velocity_limit = '
                    f'{limits.velocity_limit:.4g} rad/s; allowed: ramp_time >= '
                    f'{travel / limits.velocity_limit:.4g} s')
            self._begin.append(t)
            self._from.append(prev)
            t += step.ramp_time + step.hold_time
            prev = step.angles
        self.duration = t

    def _values(self, kind: str, angles: np.ndarray) -> np.ndarray:
        if kind == MOTOR_ANGLES:
            return angles
        return self.limits.spool.angles_to_lengths(angles)

    def at(self, t: float) -> Setpoint:
        """Return the setpoint ``t`` seconds after the start (t < 0: the start of step 1)."""
        steps = self.trial.steps
        n = len(steps)
        if t >= self.duration:
            last = steps[-1]
            return Setpoint(n, n, last.label, Phase.DONE, 0.0, 0.0, last.kind, last.angles,
                            last.values)
        i = max(0, bisect_right(self._begin, t) - 1)
        step = steps[i]
        local = max(0.0, t - self._begin[i])
        if local < step.ramp_time:
            frac = local / step.ramp_time
            angles = self._from[i] + frac * (step.angles - self._from[i])
            return Setpoint(i + 1, n, step.label, Phase.RAMP, local, step.ramp_time, step.kind,
                            angles, self._values(step.kind, angles))
        return Setpoint(i + 1, n, step.label, Phase.HOLD, local - step.ramp_time, step.hold_time,
                        step.kind, step.angles, step.values)

    def hold_windows(self) -> List[tuple]:
        """(begin, end) [s from the start] of every hold, in order."""
        return [(b + s.ramp_time, b + s.ramp_time + s.hold_time)
                for b, s in zip(self._begin, self.trial.steps)]

    def begin_of(self, step: int) -> Optional[float]:
        """Start time [s] of the 1-based explicit ``step``."""
        return self._begin[step - 1] if 1 <= step <= len(self._begin) else None
