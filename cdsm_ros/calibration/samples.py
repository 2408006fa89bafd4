"""Calibration samples from a bag: the tracked tip and the motor angles at the same time.

Matching
--------
Times are header stamps, where both topics carry non-zero ones (the tracker stamps a pose
with the time it was true; the drives' states with the time they were read), otherwise bag
receive times (then a tracker's latency shifts the match: the summary says which was used).
For each tracker pose the motor angles are interpolated linearly between the two
``motor_states`` messages that bracket its time; the pose is left out when no message lies
on one side, or when the two are more than ``max_gap`` apart (default 0.05 s, five periods
of the drives' 100 Hz feedback).

Holds, not ramps
----------------
Only the holds are used: while the motors move, a tracker's latency or a few ms of
clock offset turn into tip error that no parameter explains. The holds are the trial's own
(``trial/schedule``, recorded by ``cdsm trial --record``), else the intervals of constant
commands of at least ``min_hold`` s, else (a bag of motor states and tracker alone) the
intervals in which the motor angles stay still for at least ``min_hold`` s. Inside a hold
the first ``settle`` s are skipped (the drives settle), and a pose is kept only where every
motor moves slower than ``max_speed`` (from the bracketing states). Every kept pose is one
sample of equal weight: a hold of more poses counts for more.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, List, Mapping, Sequence, Tuple

import numpy as np

from cdsm_ros.params import ACTUATION
from cdsm_ros.report.bag import BagData, header_stamp, TopicMessages
from cdsm_ros.report.summary import commands, holds, schedule_holds
from cdsm_ros.report.tables import make_table
from cdsm_ros.topics import CABLE_LENGTH_COMMANDS, MOTOR_COMMANDS, MOTOR_STATES, TIP_MEASURED
from cdsm_ros.trials.limits import TrialLimits

POSE_STAMPED = 'geometry_msgs/msg/PoseStamped'
JOINT_STATE = 'sensor_msgs/msg/JointState'
#: Defaults of the matching (see the module docstring).
MAX_GAP = 0.05          # s
SETTLE = 0.2            # s
MAX_SPEED = 0.02        # rad/s
MIN_HOLD = 0.2          # s
#: A tracked tip whose positions spread less than this [m] (largest standard deviation of
#: a coordinate) never moved: no trial ran, or the tracker did not follow the tip.
MIN_SPREAD = 1e-3


class CalibrationError(ValueError):
    """A bag or a request that cannot give a calibration (the message says why)."""


@dataclass
class Samples:
    """Matched samples of one bag.

    Attributes
    ----------
    times : numpy.ndarray, shape (N,)
        [s] from the bag's first message.
    angles : numpy.ndarray, shape (N, m)
        Motor angles [rad] at those times, in ``motor_names`` order.
    positions : numpy.ndarray, shape (N, 3)
        Tracked tip [m] in the tracker frame.
    quaternions : numpy.ndarray, shape (N, 4)
        Tracked orientation (x, y, z, w).
    hold : numpy.ndarray of int, shape (N,)
        Index of the hold of each sample (into ``windows``).
    windows : list of (float, float)
        Every hold used, (begin, end) [s].
    notes : list of str
        How the samples were made and what was left out.
    """

    times: np.ndarray
    angles: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray
    hold: np.ndarray
    windows: List[Tuple[float, float]]
    notes: List[str] = field(default_factory=list)
    time_source: str = 'header stamps'
    bag: str = ''

    def __len__(self) -> int:
        return int(len(self.times))

    def subset(self, mask: np.ndarray) -> 'Samples':
        """Return the samples where ``mask`` is True (same windows and notes)."""
        return Samples(self.times[mask], self.angles[mask], self.positions[mask],
                       self.quaternions[mask], self.hold[mask], self.windows,
                       list(self.notes), self.time_source, self.bag)


def _times(entry: TopicMessages, start_ns: int, stamps: bool) -> np.ndarray:
    if stamps:
        ns = np.array([header_stamp(m) for m in entry.messages], dtype=np.int64)
    else:
        ns = np.asarray(entry.times, dtype=np.int64)
    return (ns - start_ns) * 1e-9


def _has_stamps(entry: TopicMessages) -> bool:
    return all((header_stamp(m) or 0) > 0 for m in entry.messages)


def _motor_angles(entry: TopicMessages, names: Sequence[str]) -> np.ndarray:
    out = np.full((len(entry.messages), len(names)), np.nan)
    for i, msg in enumerate(entry.messages):
        values = dict(zip(msg.name, msg.position))
        for j, name in enumerate(names):
            if name in values:
                out[i, j] = float(values[name])
    return out


def _still_windows(t: np.ndarray, angles: np.ndarray, max_speed: float,
                   min_hold: float) -> List[Tuple[float, float]]:
    """Intervals of at least ``min_hold`` s in which every motor is slower than max_speed."""
    dt = np.diff(t)
    speed = np.max(np.abs(np.diff(angles, axis=0)), axis=1) / np.where(dt > 0, dt, np.inf)
    still = np.concatenate([[False], speed < max_speed, [False]])
    edges = np.flatnonzero(np.diff(still.astype(int)))
    out = []
    for a, b in zip(edges[::2], edges[1::2]):        # still intervals a-1 .. b-1 -> t[a-1:b]
        t0, t1 = float(t[a - 1]), float(t[b - 1]) if b - 1 < len(t) else float(t[-1])
        if t1 - t0 >= min_hold:
            out.append((t0, t1))
    return out


def _hold_windows(bag: BagData, params: Mapping[str, Any], t_states: np.ndarray,
                  angles: np.ndarray, max_speed: float, min_hold: float,
                  notes: List[str]) -> List[Tuple[float, float]]:
    planned = schedule_holds(bag)
    if planned:
        notes.append(f'holds: the trial schedule ({len(planned)} holds)')
        return [(float(w[0]), float(w[1])) for w in planned]
    tables = {}
    for name in (MOTOR_COMMANDS, CABLE_LENGTH_COMMANDS):
        entry = bag.find(name)
        if entry is not None:
            tables[name] = make_table(entry, bag.start_ns)
    if tables:
        try:
            limits = TrialLimits.from_params(params)
            cmds = commands(tables, limits)
        except ValueError:
            cmds = None
        constant = holds(cmds, bag.duration, min_hold)
        if constant:
            notes.append(f'holds: commands constant for at least {min_hold:g} s '
                         f'({len(constant)} holds; no trial schedule in the bag)')
            return [(w[0], w[1]) for w in constant]
    found = _still_windows(t_states, angles, max_speed, min_hold)
    notes.append(f'holds: motor angles still (every motor slower than {max_speed:g} rad/s) '
                 f'for at least {min_hold:g} s ({len(found)} holds; no schedule and no '
                 'commands in the bag)')
    return found


def read_samples(bag: BagData, params: Mapping[str, Any], tracker_topic: str = TIP_MEASURED,
                 max_gap: float = MAX_GAP, settle: float = SETTLE,
                 max_speed: float = MAX_SPEED, min_hold: float = MIN_HOLD) -> Samples:
    """Match the tracked tip with the motor angles, inside the holds (module docstring).

    Parameters
    ----------
    bag : BagData
        The bag (:func:`cdsm_ros.report.bag.read_bag`).
    params : mapping
        Flat parameters of the configured robot: ``actuation.motor_names`` (the JointState
        names, in the cables' order) and the spool mapping (for length commands).
    tracker_topic : str
        Topic of the tracked tip (geometry_msgs/PoseStamped), relative names match in any
        namespace.
    max_gap, settle, max_speed, min_hold : float
        Matching tolerances [s], [s], [rad/s], [s].

    Raises
    ------
    CalibrationError
        No tracker topic (naming the topics the bag has), a topic of another type, no
        motor states or none with every motor, no finite pose, times that do not overlap,
        no hold, no sample left, or a tracked tip that never moves.
    """
    motor_names = list(params.get('actuation.motor_names',
                                  ACTUATION['actuation.motor_names'].value))
    tracker = bag.find(tracker_topic)
    path = str(bag.path)
    if tracker is None:
        poses = sorted(t for t, e in bag.topics.items() if e.msgtype == POSE_STAMPED)
        raise CalibrationError(
            f'bag {path} has no tracker topic {tracker_topic!r} (its topics: '
            f'{sorted(bag.topics)}); ' + (f'its PoseStamped topics are {poses}: name one '
                                          'with --tracker-topic' if poses else
                                          'record the tracker (cdsm record records '
                                          'tip_measured) while the trial plays'))
    if tracker.msgtype != POSE_STAMPED:
        raise CalibrationError(f'bag {path}: {tracker.topic} is {tracker.msgtype}, not '
                               f'{POSE_STAMPED}')
    states = bag.find(MOTOR_STATES)
    if states is None or not states.messages:
        raise CalibrationError(f'bag {path} has no {MOTOR_STATES} (the measured motor '
                               f'angles): its topics are {sorted(bag.topics)}')
    if states.msgtype != JOINT_STATE:
        raise CalibrationError(f'bag {path}: {states.topic} is {states.msgtype}, not '
                               f'{JOINT_STATE}')
    notes: List[str] = []
    stamps = _has_stamps(tracker) and _has_stamps(states)
    source = 'header stamps' if stamps else 'bag receive times'
    if not stamps:
        notes.append('times: bag receive times (a topic without header stamps): a tracker '
                     'latency shifts the match')
    t_pose = _times(tracker, bag.start_ns, stamps)
    t_state = _times(states, bag.start_ns, stamps)
    order = np.argsort(t_state, kind='stable')
    t_state = t_state[order]
    angles = _motor_angles(states, motor_names)[order]
    complete = np.all(np.isfinite(angles), axis=1)
    if not np.any(complete):
        seen = sorted({n for m in states.messages for n in m.name})
        raise CalibrationError(f'bag {path}: no {states.topic} message has every motor '
                               f'{list(motor_names)} (actuation.motor_names); the names '
                               f'in the bag are {seen}')
    t_state, angles = t_state[complete], angles[complete]
    pos = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z]
                    for m in tracker.messages], dtype=float)
    quat = np.array([[m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
                      m.pose.orientation.w] for m in tracker.messages], dtype=float)
    finite = np.all(np.isfinite(pos), axis=1) & np.all(np.isfinite(quat), axis=1) \
        & (np.linalg.norm(quat, axis=1) > 0.5)
    if not np.any(finite):
        raise CalibrationError(f'bag {path}: every one of the {len(pos)} poses on '
                               f'{tracker.topic} is NaN, infinite or has no unit quaternion: '
                               'the tracker lost the tip throughout')
    if not np.all(finite):
        notes.append(f'{int(np.sum(~finite))} of {len(pos)} tracker poses left out: NaN, '
                     'infinite or without a unit quaternion (the tracker lost the tip)')
    t_pose, pos, quat = t_pose[finite], pos[finite], quat[finite]
    lo, hi = max(t_pose[0], t_state[0]), min(t_pose[-1], t_state[-1])
    if lo >= hi:
        raise CalibrationError(
            f'bag {path}: the times of {tracker.topic} ({t_pose[0]:.3f} to {t_pose[-1]:.3f} '
            f's) and of {states.topic} ({t_state[0]:.3f} to {t_state[-1]:.3f} s, {source}, '
            'from the bag start) do not overlap: they were not recorded together, or the '
            "tracker's clock is not the robot's")
    windows = _hold_windows(bag, params, t_state, angles, max_speed, min_hold, notes)
    if not windows:
        raise CalibrationError(f'bag {path}: no hold (a pose held for at least {min_hold:g} '
                               's) to calibrate from: record a trial with holds '
                               '(config/trials/calibration.yaml)')
    # Linear interpolation between the bracketing states: t_state[lo] <= t <= t_state[hi].
    n = len(t_state)
    idx = np.searchsorted(t_state, t_pose, side='right')
    lo, hi = np.clip(idx - 1, 0, n - 1), np.clip(idx, 0, n - 1)
    ok = (idx >= 1) & ((idx < n) | (t_pose == t_state[-1]))
    span = t_state[hi] - t_state[lo]
    ok &= span <= max_gap
    positive = span > 0
    weight = np.where(positive, (t_pose - t_state[lo]) / np.where(positive, span, 1.0), 0.0)
    matched = angles[lo] + weight[:, None] * (angles[hi] - angles[lo])
    speed = np.max(np.abs(angles[hi] - angles[lo]), axis=1) / np.where(positive, span, np.inf)
    hold = np.full(len(t_pose), -1)
    for k, (t0, t1) in enumerate(windows):
        hold[(t_pose >= t0 + settle) & (t_pose <= t1)] = k
    keep = ok & (hold >= 0) & (speed < max_speed)
    notes.append(f'{int(np.sum(keep))} of {len(t_pose)} tracker poses used: inside a hold '
                 f'after {settle:g} s of settling, every motor slower than {max_speed:g} '
                 f'rad/s, motor states (linearly interpolated) no more than {max_gap:g} s '
                 'apart around each')
    if not np.any(keep):
        raise CalibrationError(
            f'bag {path}: no tracker pose inside a hold ({len(windows)} holds) with motor '
            f'states around it: the poses are {int(np.sum(ok))} of {len(t_pose)} matched '
            f'(states at most {max_gap:g} s apart), {int(np.sum(hold >= 0))} inside holds '
            f'after {settle:g} s of settling')
    used = sorted(set(hold[keep].tolist()))
    remap = {k: i for i, k in enumerate(used)}
    samples = Samples(t_pose[keep], matched[keep], pos[keep], quat[keep],
                      np.array([remap[k] for k in hold[keep]]), [windows[k] for k in used],
                      notes, source, path)
    spread = float(np.max(np.std(samples.positions, axis=0)))
    if spread < MIN_SPREAD:
        raise CalibrationError(
            f'bag {path}: the tracked tip never moves (its positions spread {spread * 1e3:.3g} '
            f'mm, less than {MIN_SPREAD * 1e3:g} mm, over {len(samples.windows)} holds): did '
            'the trial run, and is the tracker on the tip?')
    return samples


def hold_count(samples: Samples) -> int:
    """Return the number of holds with at least one sample."""
    return int(len(np.unique(samples.hold)))
