"""Trial reports from rosbag2 bags (no rclpy): CSV per topic, summary.json and PNG plots.

Works on bags of ``cdsm record`` and of ``ros2 bag record`` (same format). See
:mod:`cdsm_ros.report.summary` for the definitions of the numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import json
import logging
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Tuple, Union

import numpy as np

from cdsm_ros.report import plots
from cdsm_ros.report.bag import BagData, read_bag
from cdsm_ros.report.summary import commands, DEFAULT_MIN_HOLD, hold_shapes, holds
from cdsm_ros.report.summary import schedule_holds, tip_positions, tip_summary, topic_stats
from cdsm_ros.report.summary import tracking
from cdsm_ros.report.tables import make_table, Table, write_csv
from cdsm_ros.topics import CABLE_LENGTHS, MOTOR_STATES, SUITE_TOPICS, TIP_MEASURED
from cdsm_ros.topics import TRIAL_SCHEDULE
from cdsm_ros.trials.limits import TrialLimits

_log = logging.getLogger(__name__)

__all__ = ['DEFAULT_MIN_HOLD', 'Report', 'make_report', 'read_bag']


@dataclass
class Report:
    """What :func:`make_report` wrote: the summary and the file paths."""

    output: Path
    summary: Dict[str, Any]
    csv: Dict[str, Path] = field(default_factory=dict)
    plots: Dict[str, Path] = field(default_factory=dict)


def _suite_tables(bag: BagData, tables: Dict[str, Table]) -> Dict[str, Table]:
    out = {}
    for name in SUITE_TOPICS:
        entry = bag.find(name)
        if entry is not None:
            out[name] = tables[entry.topic]
    return out


def make_report(bag_path: Union[str, Path], output: Optional[Union[str, Path]] = None,
                params: Optional[Mapping[str, Any]] = None,
                min_hold: float = DEFAULT_MIN_HOLD) -> Report:
    """Write the report of one bag.

    Parameters
    ----------
    bag_path : str or pathlib.Path
        The bag directory.
    output : str or pathlib.Path, optional
        Report directory (created; default ``<bag>_report`` beside the bag).
    params : mapping, optional
        Flat parameters of the robot (``actuation.*``, ``robot.*``) for the spool mapping
        and model; default the built-in paper robot.
    min_hold : float
        Shortest constant command counted as a hold [s], when the bag has no
        ``trial/schedule`` (with one, the holds are the schedule's).

    Raises
    ------
    ValueError
        A bad bag (named, with the problem) or bad parameters.
    """
    bag = read_bag(bag_path)
    limits = TrialLimits.from_params(params or {})
    out = Path(output) if output else bag.path.with_name(bag.path.name + '_report')
    out.mkdir(parents=True, exist_ok=True)
    tables = {t: make_table(e, bag.start_ns) for t, e in bag.topics.items()}
    report = Report(out, {})
    for topic, table in tables.items():
        report.csv[topic] = write_csv(table, out)
    named = _suite_tables(bag, tables)
    cmds = commands(named, limits)
    track, track_series = tracking(named, cmds, limits)
    planned = schedule_holds(bag)
    labels: List[Optional[str]]
    if planned is not None:
        windows = [w[:3] for w in planned]
        labels = [w[3] for w in planned]
        holds_from = f'{TRIAL_SCHEDULE} (the schedule of the trial)'
    else:
        windows = holds(cmds, bag.duration, min_hold)
        labels = [None] * len(windows)
        holds_from = f'commands constant for at least {min_hold:g} s (--min-hold)'
    # A schedule's windows are in stamp time; windows found from the commands, in bag time.
    shapes = hold_shapes(bag, named, windows, limits, by_stamp=planned is not None)
    tip = tip_positions(named, limits)      # once: from cable_lengths it runs the model
    tracked, hold_errors = tracker_error(bag, params or {}, windows)
    summary: Dict[str, Any] = {
        'bag': str(bag.path), 'storage': bag.storage, 'start_time_ns': bag.start_ns,
        'duration_s': bag.duration,
        'message_count': int(sum(len(t.times) for t in bag.topics.values())),
        'notes': list(bag.notes),
        'topics': {t: topic_stats(tables[t]) for t in sorted(tables)},
        'tracking': track, 'tip': tip_summary(tip), 'holds_from': holds_from,
        'holds': [{'number': i + 1, 'label': label, 'begin_s': h['begin'], 'end_s': h['end'],
                   'commanded_angles_rad': [float(v) for v in w[2]],
                   'measured_lengths_m': None if h['lengths'] is None
                   else [float(v) for v in h['lengths']],
                   'tip_m': None if h['backbone'] is None
                   else [float(v) for v in h['backbone'][-1]],
                   'backbone_from': h['source'], 'tip_error_m': err}
                  for i, (h, w, label, err) in enumerate(zip(shapes, windows, labels,
                                                             hold_errors))],
        'tracker': tracked,
        'plots': {}, 'plots_skipped': {},
    }
    report.summary = summary
    _plots(report, named, cmds, track_series, shapes, tip, limits)
    summary['plots'] = plots.written(report.plots)
    (out / 'summary.json').write_text(json.dumps(summary, indent=2, allow_nan=False) + '\n')
    return report


def tracker_error(bag: BagData, params: Mapping[str, Any], windows,
                  topic: str = TIP_MEASURED) -> Tuple[Optional[Dict[str, Any]], List[Any]]:
    """Return the model's tip error against a tracker, overall and per hold (None: none).

    The measured tip (``topic``, in the tracker frame) against the model's tip for the
    measured motor angles (``motor_states``, through the spool mapping and the model of
    ``params``), matched as :mod:`cdsm_ros.calibration.samples` matches them (holds only,
    after settling). The model's tip is seen through ``tracker.base_to_tracker`` of the
    params where they give it (a calibrated file does), else through the best rigid transform
    (Kabsch) of the model's tips onto the tracked ones (then the error is the model's shape
    error only). Per hold of ``windows`` (the report's): the RMS distance [m] of its samples
    (None: no sample in it); ``holds``: the same per hold the matching found (those of the
    schedule, else of constant commands, else of still motors).
    """
    from cdsm_ros.calibration.model import best_rigid_transform, CalibrationModel
    from cdsm_ros.calibration.model import Configured
    from cdsm_ros.calibration.samples import CalibrationError, read_samples
    none: List[Any] = [None] * len(windows)
    entry = bag.find(topic)
    if entry is None:
        return None, none
    try:
        samples = read_samples(bag, params, topic)
        configured = Configured.from_params(params)
        frame = 'tracker.base_to_tracker of the params'
        if 'tracker.base_to_tracker' not in params:
            base = CalibrationModel(replace(configured, base_to_tracker=np.eye(4)), [])
            tips = base.predict(np.zeros(0), samples.angles, False).position
            configured = replace(configured,
                                 base_to_tracker=best_rigid_transform(tips, samples.positions))
            frame = 'best rigid transform (no tracker.base_to_tracker in the params)'
        model = CalibrationModel(configured, [])
        tips = model.predict(np.zeros(0), samples.angles, False).position
    except (CalibrationError, ValueError) as exc:
        return {'topic': entry.topic, 'error': str(exc)}, none
    dist = np.linalg.norm(tips - samples.positions, axis=1)
    per = []
    for t0, t1, _ in windows:
        inside = (samples.times >= t0) & (samples.times <= t1)
        per.append(float(np.sqrt(np.mean(dist[inside] ** 2))) if np.any(inside) else None)
    holds_used = [{'begin_s': t0, 'end_s': t1,
                   'rms_m': float(np.sqrt(np.mean(dist[samples.hold == k] ** 2)))}
                  for k, (t0, t1) in enumerate(samples.windows) if np.any(samples.hold == k)]
    return {'topic': entry.topic, 'frame': frame, 'samples': len(samples),
            'rms_m': float(np.sqrt(np.mean(dist ** 2))), 'max_m': float(dist.max()),
            'matching': list(samples.notes), 'holds': holds_used}, per


def _plots(report: Report, named, cmds, track_series, shapes, tip,
           limits: TrialLimits) -> None:
    out, skipped = report.output, report.summary['plots_skipped']
    _, xyz, source = tip
    if xyz is not None:
        report.plots['tip_trajectory'] = plots.tip_trajectory(
            out / 'tip_trajectory.png', xyz, source)
    else:
        skipped['tip_trajectory'] = 'no tip_pose and no cable_lengths in the bag'
    spool = limits.spool
    t_cmd = cmds.times if cmds is not None else None
    cables, states = named.get(CABLE_LENGTHS), named.get(MOTOR_STATES)
    for key, table, prefix, names, to_unit, unit, scale in (
            ('cable_lengths', cables, 'position.', list(limits.model.cable_names),
             spool.angles_to_lengths, 'cable length [mm]', 1e3),
            ('motor_angles', states, 'position.', list(spool.names), lambda a: a,
             'motor angle [rad]', 1.0)):
        measured = table.matrix(prefix, names) if table is not None and len(table) else None
        commanded = to_unit(cmds.angles) if cmds is not None else None
        if measured is None and commanded is None:
            skipped[key] = f'neither measured nor commanded {key} in the bag'
            continue
        report.plots[key] = plots.over_time(
            out / f'{key}.png', key.replace('_', ' ').capitalize() + ' (commanded dashed)',
            unit, names, None if measured is None else table.columns['time'], measured,
            t_cmd, commanded, scale)
    if track_series is not None:
        report.plots['tracking_error'] = plots.tracking_error(
            out / 'tracking_error.png', track_series[0], track_series[1], list(spool.names))
    else:
        skipped['tracking_error'] = 'needs motor_states and a command topic'
    drawn = [(h['backbone'], f'hold {i + 1} ({h["begin"]:.1f}-{h["end"]:.1f} s)', str(i + 1))
             for i, h in enumerate(shapes) if h['backbone'] is not None]
    if drawn:
        report.plots['hold_shapes'] = plots.backbone_shapes(
            out / 'hold_shapes.png', [d[0] for d in drawn], [d[1] for d in drawn],
            'Backbone at the end of each hold', numbers=[d[2] for d in drawn])
    else:
        skipped['hold_shapes'] = 'no holds with a backbone or cable lengths'


def shapes_figure(path: Union[str, Path], length_sets, params=None, labels=None) -> Path:
    """Draw the model's backbone for each cable-length set (paper figs. 7/8) into a PNG.

    Parameters
    ----------
    path : str or pathlib.Path
        PNG to write.
    length_sets : array-like, shape (k, n_cables)
        Cable lengths [m].
    params : mapping, optional
        Flat ``robot.*`` parameters.
    labels : list of str, optional
        Legend entries (default the lengths in mm).

    Raises
    ------
    ValueError
        Lengths the model refuses (named).
    """
    from cdsm_ros.kinematics.model import RobotModel
    model = RobotModel.from_params(params or {})
    sets = np.atleast_2d(np.asarray(length_sets, float))
    shapes = []
    for i, q in enumerate(sets):
        try:
            shapes.append(model.forward(q).backbone[:, :3, 3])
        except ValueError as exc:
            raise ValueError(f'cable set {i + 1}: {exc}') from None
    labels = labels or ['L = ' + ', '.join(f'{v * 1e3:.4g}' for v in q) + ' mm' for q in sets]
    return plots.backbone_shapes(Path(path), shapes, labels, 'PCC backbone shapes')
