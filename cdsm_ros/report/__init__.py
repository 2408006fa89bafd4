"""Trial reports from rosbag2 bags (no rclpy): CSV per topic, summary.json and PNG plots.

Works on bags of ``cdsm record`` and of ``ros2 bag record`` (same format). See
:mod:`cdsm_ros.report.summary` for the definitions of the numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
import logging
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Union

import numpy as np

from cdsm_ros.report import plots
from cdsm_ros.report.bag import BagData, read_bag
from cdsm_ros.report.summary import commands, DEFAULT_MIN_HOLD, hold_shapes, holds
from cdsm_ros.report.summary import schedule_holds, tip_positions, tip_summary, topic_stats
from cdsm_ros.report.summary import tracking
from cdsm_ros.report.tables import make_table, Table, write_csv
from cdsm_ros.topics import CABLE_LENGTHS, MOTOR_STATES, SUITE_TOPICS, TRIAL_SCHEDULE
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
    shapes = hold_shapes(bag, named, windows, limits)
    tip = tip_positions(named, limits)      # once: from cable_lengths it runs the model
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
                   'backbone_from': h['source']}
                  for i, (h, w, label) in enumerate(zip(shapes, windows, labels))],
        'plots': {}, 'plots_skipped': {},
    }
    report.summary = summary
    _plots(report, named, cmds, track_series, shapes, tip, limits)
    summary['plots'] = plots.written(report.plots)
    (out / 'summary.json').write_text(json.dumps(summary, indent=2, allow_nan=False) + '\n')
    return report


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
