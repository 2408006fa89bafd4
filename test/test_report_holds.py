"""Holds of a report: from the trial's schedule, from the data, their plot; point-cloud CSV."""

import csv
import io
import json
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores

from cdsm_ros.cli.report import DEFAULT_MIN_HOLD as CLI_DEFAULT_MIN_HOLD
from cdsm_ros.cli.trial import ProgressLine
from cdsm_ros.recording import BagWriter, make_qos
from cdsm_ros.report import make_report, plots
from cdsm_ros.report.summary import Commands, DEFAULT_MIN_HOLD, holds
from cdsm_ros.ros.trial_runner import schedule_json
from cdsm_ros.trials import load_trial, MOTOR_ANGLES, Schedule, TrialLimits

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
TRIALS = Path(__file__).resolve().parents[1] / 'config' / 'trials'
LIMITS = TrialLimits.from_params({})
RATE = 50.0                      # Hz, the trial runner's default publish rate
START_NS = 1_700_000_000 * 10**9
CIRCLE_HOLDS = 27                # 1 bend, 25 circle points, 1 bend back
#: Holds the data alone can show: circle point 1/25 has the target of step 1 (its ramp moves
#: nothing), so the command stays constant over both holds and they are one in the data.
CIRCLE_DATA_HOLDS = 26


def circle_schedule() -> Schedule:
    return Schedule(load_trial(TRIALS / 'circle.yaml', LIMITS), LIMITS)


def sampled(schedule: Schedule, phase: float = 0.25):
    """Setpoints as the runner publishes them: (time [s], setpoint) at RATE until done.

    ``phase`` [periods]: the runner's timer is not aligned with the step boundaries, so a
    hold of 0.25 s is seen as 12 or 13 equal setpoints, 0.24 s or 0.26 s of constant command.
    """
    n = int(np.ceil(schedule.duration * RATE)) + 2
    return [((k + phase) / RATE, schedule.at((k + phase) / RATE)) for k in range(n)]


def test_every_shipped_hold_is_longer_than_the_default_min_hold():
    shortest = min(s.hold_time for f in sorted(TRIALS.glob('*.yaml'))
                   for s in load_trial(f, LIMITS).steps)
    assert shortest == pytest.approx(0.25)
    # Strictly below, with margin for where the setpoint samples fall.
    assert DEFAULT_MIN_HOLD <= shortest - 2 / RATE
    assert CLI_DEFAULT_MIN_HOLD == DEFAULT_MIN_HOLD


def test_circle_holds_from_the_data_with_the_default():
    schedule = circle_schedule()
    points = sampled(schedule)
    cmds = Commands(np.array([t for t, _ in points]),
                    np.array([sp.angles for _, sp in points]), ['motor_commands'])
    steps = schedule.trial.steps
    distinct = [i for i, s in enumerate(steps)
                if i == 0 or not np.array_equal(s.angles, steps[i - 1].angles)]
    assert len(distinct) == CIRCLE_DATA_HOLDS
    found = holds(cmds, points[-1][0])
    assert len(found) == CIRCLE_DATA_HOLDS
    windows = schedule.hold_windows()
    for (t0, t1, angles), i in zip(found, distinct):
        assert np.array_equal(angles, steps[i].angles)
        assert 0 <= t0 - windows[i][0] <= 1 / RATE      # the first setpoint of the hold
    # The old default, equal to circle.yaml's hold_time, missed most of them.
    assert len(holds(cmds, points[-1][0], 0.25)) < CIRCLE_DATA_HOLDS


def _array(values):
    Msg = TYPESTORE.types['std_msgs/msg/Float64MultiArray']
    Layout = TYPESTORE.types['std_msgs/msg/MultiArrayLayout']
    return Msg(layout=Layout(dim=[], data_offset=0), data=np.array(values, float))


def _write_bag(path, topics):
    """Write ``{topic: (msgtype, qos, [(t_ns, message), ...])}`` into a new mcap bag."""
    with BagWriter(path, 'mcap') as out:
        for topic, (msgtype, qos, rows) in topics.items():
            out.add_topic(topic, msgtype, [qos])
            for t, msg in rows:
                out.write(topic, t, TYPESTORE.serialize_cdr(msg, msgtype))
    return path


def circle_bag(path, with_schedule: bool):
    """Write the circle trial's commands as the runner sends them, optionally its schedule."""
    schedule = circle_schedule()
    start = START_NS + 10**9 // 10
    rows = {MOTOR_ANGLES: [], 'cable_lengths': []}
    for t, sp in sampled(schedule):
        rows[sp.kind].append((start + int(round(t * 1e9)), _array(sp.values)))
    topics = {'/motor_commands': ('std_msgs/msg/Float64MultiArray', make_qos(),
                                  rows[MOTOR_ANGLES]),
              '/cable_length_commands': ('std_msgs/msg/Float64MultiArray', make_qos(),
                                         rows['cable_lengths'])}
    topics = {k: v for k, v in topics.items() if v[2]}
    if with_schedule:
        String = TYPESTORE.types['std_msgs/msg/String']
        topics['/trial/schedule'] = ('std_msgs/msg/String', make_qos(depth=1, durability=1),
                                     [(START_NS, String(data=schedule_json(schedule, start)))])
    return _write_bag(path, topics), schedule, start


def test_circle_holds_from_the_recorded_schedule(tmp_path):
    bag, schedule, start = circle_bag(tmp_path / 'circle', with_schedule=True)
    # Far longer than every hold: only the schedule can give them all.
    rep = make_report(bag, tmp_path / 'rep', min_hold=100.0)
    found = rep.summary['holds']
    assert rep.summary['holds_from'].startswith('trial/schedule')
    assert len(found) == CIRCLE_HOLDS
    offset = (start - START_NS) * 1e-9
    for hold, step, (b, e) in zip(found, schedule.trial.steps, schedule.hold_windows()):
        assert hold['label'] == step.label
        assert hold['begin_s'] == pytest.approx(offset + b)
        assert hold['end_s'] == pytest.approx(min(offset + e, rep.summary['duration_s']))
        assert np.allclose(hold['commanded_angles_rad'], step.angles)
    assert [h['number'] for h in found] == list(range(1, CIRCLE_HOLDS + 1))
    on_disk = json.loads((tmp_path / 'rep' / 'summary.json').read_text())
    assert len(on_disk['holds']) == CIRCLE_HOLDS


def test_a_recorder_behind_the_measurements_does_not_shift_the_holds(tmp_path):
    """cable_lengths recorded 0.8 s after their stamps: a hold shows what was stamped in it."""
    bag, schedule, start = circle_bag(tmp_path / 'circle', with_schedule=True)
    JointState = TYPESTORE.types['sensor_msgs/msg/JointState']
    Header = TYPESTORE.types['std_msgs/msg/Header']
    Time = TYPESTORE.types['builtin_interfaces/msg/Time']
    rows = []
    for t, sp in sampled(schedule):
        angles = sp.values if sp.kind == MOTOR_ANGLES else LIMITS.spool.lengths_to_angles(
            sp.values)
        stamp = start + int(round(t * 1e9))
        msg = JointState(header=Header(stamp=Time(sec=stamp // 10**9, nanosec=stamp % 10**9),
                                       frame_id=''),
                         name=['cable_1', 'cable_2', 'cable_3'],
                         position=LIMITS.spool.angles_to_lengths(angles),
                         velocity=np.zeros(3), effort=np.zeros(0))
        rows.append((stamp + 800_000_000, msg))
    circle = tmp_path / 'late'
    with BagWriter(circle, 'mcap') as out:
        with AnyReader([bag], default_typestore=TYPESTORE) as reader:
            for conn in reader.connections:
                out.add_topic(conn.topic, conn.msgtype, [make_qos()])
            for conn, t, raw in reader.messages():
                out.write(conn.topic, t, raw)
        out.add_topic('/cable_lengths', 'sensor_msgs/msg/JointState', [make_qos()])
        for t, msg in rows:
            out.write('/cable_lengths', t,
                      TYPESTORE.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))
    found = make_report(circle, tmp_path / 'rep').summary['holds']
    assert len(found) == CIRCLE_HOLDS
    for hold, step in zip(found, schedule.trial.steps):
        assert np.allclose(hold['measured_lengths_m'], step.lengths, atol=1e-9), step.label


def test_circle_holds_without_a_schedule_use_the_default(tmp_path):
    bag, _, _ = circle_bag(tmp_path / 'circle', with_schedule=False)
    rep = make_report(bag, tmp_path / 'rep')
    assert 'min-hold' in rep.summary['holds_from']
    assert len(rep.summary['holds']) == CIRCLE_DATA_HOLDS


def test_every_hold_shape_has_its_own_colour_and_number(monkeypatch, tmp_path):
    figures = []
    save = plots._save

    def keep(fig, path):
        figures.append(fig)
        return save(fig, path)
    monkeypatch.setattr(plots, '_save', keep)
    shapes = [np.array([[0.0, 0.0, 0.0], [0.001 * i, 0.0, 0.1]]) for i in range(CIRCLE_HOLDS)]
    numbers = [str(i + 1) for i in range(CIRCLE_HOLDS)]
    plots.backbone_shapes(tmp_path / 'h.png', shapes, [f'hold {n}' for n in numbers],
                          numbers=numbers)
    (fig,) = figures
    ax3d, side = fig.axes[:2]
    colors = {tuple(np.round(matplotlib_rgba(line.get_color()), 6)) for line in ax3d.lines}
    assert len(ax3d.lines) == CIRCLE_HOLDS and len(colors) == CIRCLE_HOLDS
    assert sorted(t.get_text() for t in side.texts) == sorted(numbers)
    assert len(plots.distinct_colors(100)) == len({tuple(c) for c in plots.distinct_colors(100)})


def matplotlib_rgba(color):
    import matplotlib.colors
    return matplotlib.colors.to_rgba(color)


def test_point_cloud_csv_has_every_point(tmp_path):
    Cloud = TYPESTORE.types['sensor_msgs/msg/PointCloud2']
    Field = TYPESTORE.types['sensor_msgs/msg/PointField']
    Header = TYPESTORE.types['std_msgs/msg/Header']
    Time = TYPESTORE.types['builtin_interfaces/msg/Time']
    clouds = [np.array([[0.01, 0.02, 0.1], [-0.03, 0.0, 0.09], [0.0, 0.05, 0.08]]),
              np.array([[0.1, -0.1, 0.05]])]
    rows = []
    for i, pts in enumerate(clouds):
        data = np.ascontiguousarray(pts, dtype='<f4')   # as conversions.point_cloud packs
        msg = Cloud(header=Header(stamp=Time(sec=1, nanosec=i), frame_id='base'), height=1,
                    width=len(pts), fields=[Field(name=a, offset=4 * k, datatype=7, count=1)
                                            for k, a in enumerate('xyz')],
                    is_bigendian=False, point_step=12, row_step=12 * len(pts),
                    data=np.frombuffer(data.tobytes(), np.uint8), is_dense=True)
        rows.append((START_NS + i * 10**9, msg))
    bag = _write_bag(tmp_path / 'ws', {'/workspace/points': (
        'sensor_msgs/msg/PointCloud2', make_qos(durability=1), rows)})
    rep = make_report(bag, tmp_path / 'rep')
    with rep.csv['/workspace/points'].open() as f:
        table = list(csv.DictReader(f))
    assert list(table[0]) == ['bag_time_ns', 'time', 'stamp', 'message', 'x', 'y', 'z']
    want = np.concatenate(clouds).astype(np.float32).astype(float)
    got = np.array([[float(r[a]) for a in 'xyz'] for r in table])
    assert np.array_equal(got, want)
    assert [int(r['message']) for r in table] == [0, 0, 0, 1]
    assert [int(r['bag_time_ns']) for r in table] == [START_NS] * 3 + [START_NS + 10**9]
    assert rep.summary['topics']['/workspace/points']['count'] == 2


class _Setpoint:
    def __init__(self, phase, text):
        self.phase, self._text = phase, text

    def progress(self):
        return self._text


def test_progress_line_ends_before_anything_else_prints():
    out = io.StringIO()
    line = ProgressLine(out)
    line(_Setpoint('ramp', 'step 1/2 ramp 0.1/0.2 s'))
    line(_Setpoint('hold', 'step 2/2 hold 0.1/0.2 s'))
    assert not out.getvalue().endswith('\n')
    line(_Setpoint('done', 'step 2/2 done'))
    assert out.getvalue().endswith('\n')
    line.end()                                  # the end of the run: no empty line
    out.write('next log line\n')
    lines = out.getvalue().split('\n')
    assert lines[-3].split('\r')[-1].rstrip() == 'step 2/2 done'
    assert lines[-2] == 'next log line'
