"""Numbers of a trial: rates, gaps, motor tracking error, tip path, reach and holds.

Definitions (all times are bag receive times):

- rate [Hz]: ``(count - 1) / (last - first)``; gaps: intervals longer than 3x the median.
- commanded motor angles: the last ``motor_commands`` or ``cable_length_commands`` message
  (lengths turned into angles by the spool mapping) at or before each ``motor_states``
  message; a message without exactly one finite value per motor is left out (the actuator
  refused it); tracking error = measured - commanded [rad], per motor RMS and max |.|.
- tip: ``tip_pose`` positions, or where that topic was not recorded, the model's tip from
  ``cable_lengths``; path length = sum of the distances between consecutive tips [m];
  reach = the largest distance of the tip from the base origin [m].
- holds: from the trial's own schedule where the bag has it (``trial/schedule``, recorded by
  ``cdsm trial --record``): each step's hold window, moved to bag time by the schedule's
  ``start_time_ns``, cut at the end of the bag (a hold that begins after it is left out).
  Otherwise from the data: intervals over which the commanded angles stay exactly constant
  for at least ``min_hold`` seconds (up to the next different command or the end of the
  bag). The default :data:`DEFAULT_MIN_HOLD` is below the shortest hold of every shipped
  trial (0.25 s) with margin: a constant command of exactly a trial's hold time is seen as
  a little shorter or longer, depending on where the setpoint samples fall.
"""

from __future__ import annotations

from dataclasses import dataclass
import json
import math
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from cdsm_ros.report.bag import BagData
from cdsm_ros.report.tables import Table
from cdsm_ros.topics import BACKBONE, CABLE_LENGTH_COMMANDS, CABLE_LENGTHS, MOTOR_COMMANDS
from cdsm_ros.topics import MOTOR_STATES, TIP_POSE, TRIAL_SCHEDULE
from cdsm_ros.trials.limits import TrialLimits

#: Default shortest constant command counted as a hold [s] when the bag has no schedule:
#: below the shortest ``hold_time`` of config/trials/*.yaml (0.25 s), with margin.
DEFAULT_MIN_HOLD = 0.2
#: The ``format`` of ``trial/schedule`` messages this report reads.
SCHEDULE_FORMAT = 'cdsm_ros/trial_schedule/1'


def _f(value) -> Optional[float]:
    """JSON-safe float (None for NaN/inf/None)."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def topic_stats(table: Table) -> Dict[str, Any]:
    """Count, rate, first/last time and gaps of one topic."""
    t = table.columns['time']
    out: Dict[str, Any] = {'type': table.msgtype, 'count': int(len(t)),
                           'first_s': _f(t[0]) if len(t) else None,
                           'last_s': _f(t[-1]) if len(t) else None,
                           'rate_hz': None, 'median_period_s': None, 'max_gap_s': None,
                           'gaps': 0}
    if len(t) > 1:
        dt = np.diff(t)
        span = t[-1] - t[0]
        median = float(np.median(dt))
        out.update(rate_hz=_f((len(t) - 1) / span) if span > 0 else None,
                   median_period_s=_f(median), max_gap_s=_f(dt.max()),
                   gaps=int(np.sum(dt > 3 * median)) if median > 0 else 0)
    return out


@dataclass
class Commands:
    """Commanded motor angles over time: ``times`` (k,) [s], ``angles`` (k, n_motors) [rad]."""

    times: np.ndarray
    angles: np.ndarray
    sources: List[str]

    def at(self, t: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Command in force at each ``t`` (NaN before the first); also the valid mask."""
        idx = np.searchsorted(self.times, t, side='right') - 1
        ok = idx >= 0
        out = np.full((len(t), self.angles.shape[1]), np.nan)
        out[ok] = self.angles[idx[ok]]
        return out, ok


def commands(tables: Dict[str, Table], limits: TrialLimits) -> Optional[Commands]:
    """Merge both command topics into commanded motor angles.

    Only messages of exactly ``n_motors`` finite values count: the actuator refuses others.
    """
    n = limits.n_motors
    parts, sources = [], []
    for name, to_angles in ((MOTOR_COMMANDS, lambda v: v),
                            (CABLE_LENGTH_COMMANDS, limits.spool.lengths_to_angles)):
        table = tables.get(name)
        if table is None or not len(table):
            continue
        data = table.matrix('', [f'data_{i}' for i in range(n)])
        # Per message: one of the wrong size was refused by the actuator, so it was never
        # commanded; the others still count.
        size = table.columns.get('size', np.full(len(table), np.nan))
        ok = (size == n) & np.all(np.isfinite(data), axis=1)
        if np.any(ok):
            parts.append((table.columns['time'][ok], to_angles(data[ok])))
            sources.append(name)
    if not parts:
        return None
    times = np.concatenate([p[0] for p in parts])
    angles = np.concatenate([p[1] for p in parts])
    order = np.argsort(times, kind='stable')
    return Commands(times[order], angles[order], sources)


def tracking(tables: Dict[str, Table], cmds: Optional[Commands],
             limits: TrialLimits) -> Tuple[Optional[Dict[str, Any]], Optional[tuple]]:
    """Tracking error summary and its series ``(times (k,), errors (k, n_motors))``."""
    states = tables.get(MOTOR_STATES)
    if cmds is None or states is None or not len(states):
        return None, None
    names = list(limits.spool.names)
    measured = states.matrix('position.', names)
    t = states.columns['time']
    commanded, ok = cmds.at(t)
    err = measured[ok] - commanded[ok]
    if not len(err):
        return None, None
    per = {}
    for i, name in enumerate(names):
        e = err[:, i][np.isfinite(err[:, i])]
        per[name] = {'samples': int(e.size), 'rms_rad': _f(np.sqrt(np.mean(e ** 2)))
                     if e.size else None, 'max_abs_rad': _f(np.max(np.abs(e))) if e.size
                     else None}
    finite = err[np.isfinite(err)]
    summary = {'commands_from': cmds.sources, 'samples': int(len(err)),
               'rms_rad': _f(np.sqrt(np.mean(finite ** 2))) if finite.size else None,
               'max_abs_rad': _f(np.max(np.abs(finite))) if finite.size else None,
               'per_motor': per}
    return summary, (t[ok], err)


def tip_positions(tables: Dict[str, Table],
                  limits: TrialLimits) -> Tuple[Optional[np.ndarray], Optional[np.ndarray], str]:
    """Tip times (k,) [s] and positions (k, 3) [m], and where they came from."""
    pose = tables.get(TIP_POSE)
    if pose is not None and len(pose):
        xyz = pose.matrix('position.', ['x', 'y', 'z'])
        return pose.columns['time'], xyz, TIP_POSE
    cables = tables.get(CABLE_LENGTHS)
    if cables is not None and len(cables):
        q = cables.matrix('position.', list(limits.model.cable_names))
        ok = np.all(np.isfinite(q) & (q > 0), axis=1)
        times, tips = [], []
        for ti, qi in zip(cables.columns['time'][ok], q[ok]):
            try:
                tip = limits.model.forward(qi, backbone=False).tip
            except ValueError:
                continue
            times.append(ti)
            tips.append(tip[:3, 3])
        if times:
            return np.asarray(times), np.asarray(tips), f'model tip from {CABLE_LENGTHS}'
    return None, None, 'none'


def tip_summary(tip: Tuple[Optional[np.ndarray], Optional[np.ndarray], str]
                ) -> Optional[Dict[str, Any]]:
    """Path length, reach and bounds of the tip, from :func:`tip_positions`' result."""
    _, xyz, source = tip
    if xyz is None:
        return None
    steps = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
    dist = np.linalg.norm(xyz, axis=1)
    return {'source': source, 'samples': int(len(xyz)),
            'path_length_m': _f(np.sum(steps)), 'reach_max_m': _f(dist.max()),
            'reach_min_m': _f(dist.min()), 'min_m': [_f(v) for v in xyz.min(axis=0)],
            'max_m': [_f(v) for v in xyz.max(axis=0)]}


def holds(cmds: Optional[Commands], end_time: float,
          min_hold: float = DEFAULT_MIN_HOLD) -> List[Tuple[float, float, np.ndarray]]:
    """(begin [s], end [s], commanded angles (n_motors,)) of every hold found in the data.

    Parameters
    ----------
    cmds : Commands or None
        The commanded angles.
    end_time : float
        End of the bag [s], the end of a hold still in force at the end.
    min_hold : float
        Shortest constant command counted as a hold [s].

    Returns
    -------
    list of tuple
        One ``(begin, end, angles)`` per hold, in order.
    """
    if cmds is None or not len(cmds.times):
        return []
    out = []
    begin = 0
    for i in range(1, len(cmds.times) + 1):
        if i < len(cmds.times) and np.array_equal(cmds.angles[i], cmds.angles[begin]):
            continue
        t0 = cmds.times[begin]
        t1 = cmds.times[i] if i < len(cmds.times) else end_time
        if t1 - t0 >= min_hold:
            out.append((float(t0), float(t1), cmds.angles[begin]))
        begin = i
    return out


def schedule_holds(bag: BagData) -> Optional[List[Tuple[float, float, np.ndarray, str]]]:
    """Hold windows from the bag's ``trial/schedule`` messages, or None if it has none.

    Parameters
    ----------
    bag : BagData
        The bag.

    Returns
    -------
    list of tuple or None
        ``(begin [s], end [s], commanded angles (n_motors,) [rad], label)`` per hold, in bag
        time, of every schedule message in order (a bag may hold several trials); None when
        the bag has no readable schedule.
    """
    entry = bag.find(TRIAL_SCHEDULE)
    if entry is None:
        return None
    out = []
    found = False
    end = bag.duration
    for msg in entry.messages:
        try:
            info = json.loads(msg.data)
            if info.get('format') != SCHEDULE_FORMAT:
                continue
            start = (int(info['start_time_ns']) - bag.start_ns) * 1e-9
            steps = [(float(s['hold_begin_s']), float(s['hold_end_s']),
                      np.asarray(s['angles_rad'], float), str(s['label']))
                     for s in info['steps']]
        except (ValueError, TypeError, KeyError, AttributeError):
            continue
        found = True
        for b, e, angles, label in steps:
            t0, t1 = start + b, min(start + e, end)
            if t0 <= end and t1 > t0:
                out.append((t0, t1, angles, label))
    return out if found else None


def _message_times(table: Table, start_ns: int, by_stamp: bool) -> np.ndarray:
    """Seconds from the bag's start of each message of ``table``, shape (n,).

    ``by_stamp``: by its header stamp, where every message has a nonzero one (the clock of a
    trial's schedule: a recorder that falls behind receives a measurement late, and the
    measurement received in a window was taken before it), else when it was recorded.
    """
    stamps = table.columns.get('stamp')
    if by_stamp and stamps is not None and np.all(stamps > 0):
        return stamps - start_ns * 1e-9
    return table.columns['time']


def hold_shapes(bag: BagData, tables: Dict[str, Table], windows, limits: TrialLimits,
                by_stamp: bool = False):
    """Backbone (m, 3) [m] and measured cable lengths at the end of each hold window.

    The backbone is the last ``backbone`` message inside the window, or where that topic was
    not recorded, the model's backbone from the last ``cable_lengths`` message in it.
    ``by_stamp``: the windows are in header-stamp time (a trial's schedule), so messages are
    placed by their stamps (see :func:`_message_times`); else by when they were recorded.
    Returns a list of dicts (``begin``, ``end``, ``lengths``, ``backbone``, ``source``).
    """
    path_topic = bag.find(BACKBONE)
    cables, paths = tables.get(CABLE_LENGTHS), tables.get(BACKBONE)
    names = list(limits.model.cable_names)
    q_all, t_cables, t_paths = None, None, None
    if cables is not None and len(cables):
        q_all = cables.matrix('position.', names)
        t_cables = _message_times(cables, bag.start_ns, by_stamp)
    if path_topic is not None and path_topic.times and paths is not None:
        t_paths = _message_times(paths, bag.start_ns, by_stamp)
    out = []
    for t0, t1, _ in windows:
        entry: Dict[str, Any] = {'begin': t0, 'end': t1, 'lengths': None, 'backbone': None,
                                 'source': None}
        if q_all is not None and t_cables is not None:
            t = t_cables
            inside = np.flatnonzero((t >= t0) & (t <= t1))
            if inside.size:
                q = q_all[inside[-1]]
                if np.all(np.isfinite(q)):
                    entry['lengths'] = q
        if path_topic is not None and t_paths is not None:
            inside = np.flatnonzero((t_paths >= t0) & (t_paths <= t1))
            if inside.size:
                msg = path_topic.messages[inside[-1]]
                entry['backbone'] = np.array([[p.pose.position.x, p.pose.position.y,
                                               p.pose.position.z] for p in msg.poses])
                entry['source'] = BACKBONE
        if entry['backbone'] is None and entry['lengths'] is not None:
            try:
                bb = limits.model.forward(entry['lengths']).backbone
                entry['backbone'] = bb[:, :3, 3]
                entry['source'] = f'model from {CABLE_LENGTHS}'
            except ValueError:
                pass
        out.append(entry)
    return out
