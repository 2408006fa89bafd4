"""Messages -> numeric tables (one row per message), and the per-topic CSV files.

Every table has ``bag_time_ns`` (receive time), ``time`` [s from the bag's first message]
and, for messages with a header, ``stamp`` [s since the epoch]; then per type:

- sensor_msgs/JointState: ``position.<name>``, ``velocity.<name>``, ``effort.<name>`` (the
  union of names over the topic; a name missing from a message is empty/NaN);
- std_msgs/Float64MultiArray: ``size`` (values in the message), ``data_0`` ... (NaN past
  a message's size);
- geometry_msgs/PoseStamped: ``position.x/y/z`` [m], ``orientation.x/y/z/w``;
- nav_msgs/Path: ``poses`` (count) and the last pose's ``end.x/y/z`` [m];
- sensor_msgs/PointCloud2: ``points`` (count); its CSV has one row per point instead:
  ``bag_time_ns``, ``time``, ``stamp``, ``message`` (0-based index of the cloud in the topic),
  ``x``, ``y``, ``z`` [m] (from the cloud's float32/float64 ``x``, ``y``, ``z`` fields; a
  cloud without them keeps the one-row-per-message CSV);
- everything else: a count of its main sequence where there is one (``status``, ``markers``).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any, Dict, List, Optional

import numpy as np

from cdsm_ros.report.bag import header_stamp, TopicMessages


@dataclass
class Table:
    """Columns of equal length (numpy float arrays; ``bag_time_ns`` is int64)."""

    topic: str
    msgtype: str
    columns: Dict[str, np.ndarray]
    #: Per message, its points (k, 3) [m] (PointCloud2 topics only), for the CSV.
    points: Optional[List[np.ndarray]] = None

    def __len__(self) -> int:
        return len(self.columns['bag_time_ns'])

    def matrix(self, prefix: str, names: List[str]) -> np.ndarray:
        """Stack ``prefix + name`` columns, shape (rows, len(names)); NaN where absent."""
        n = len(self)
        return np.stack([self.columns.get(prefix + k, np.full(n, np.nan)) for k in names],
                        axis=-1) if names else np.zeros((n, 0))


def _joint_rows(msgs: List[Any]) -> Dict[str, List[float]]:
    names: List[str] = []
    for m in msgs:
        names.extend(n for n in m.name if n not in names)
    cols: Dict[str, List[float]] = {}
    for field in ('position', 'velocity', 'effort'):
        if not any(len(getattr(m, field)) for m in msgs):
            continue
        for name in names:
            col = []
            for m in msgs:
                values = dict(zip(m.name, getattr(m, field)))
                col.append(float(values.get(name, math.nan)))
            cols[f'{field}.{name}'] = col
    return cols


def _array_rows(msgs: List[Any]) -> Dict[str, List[float]]:
    width = max((len(m.data) for m in msgs), default=0)
    cols = {'size': [float(len(m.data)) for m in msgs]}
    cols.update({f'data_{i}': [float(m.data[i]) if i < len(m.data) else math.nan
                               for m in msgs] for i in range(width)})
    return cols


def _pose_rows(msgs: List[Any]) -> Dict[str, List[float]]:
    cols = {}
    for part, axes in (('position', 'xyz'), ('orientation', 'xyzw')):
        for a in axes:
            cols[f'{part}.{a}'] = [float(getattr(getattr(m.pose, part), a)) for m in msgs]
    return cols


def _path_rows(msgs: List[Any]) -> Dict[str, List[float]]:
    cols = {'poses': [float(len(m.poses)) for m in msgs]}
    for a in 'xyz':
        cols[f'end.{a}'] = [float(getattr(m.poses[-1].pose.position, a)) if m.poses
                            else math.nan for m in msgs]
    return cols


def _count_rows(msgs: List[Any]) -> Dict[str, List[float]]:
    for field in ('status', 'markers', 'poses'):
        if msgs and hasattr(msgs[0], field):
            return {field: [float(len(getattr(m, field))) for m in msgs]}
    if msgs and hasattr(msgs[0], 'width') and hasattr(msgs[0], 'height'):
        return {'points': [float(m.width * m.height) for m in msgs]}
    return {}


POINT_CLOUD2 = 'sensor_msgs/msg/PointCloud2'
#: PointField datatypes the CSV reads: FLOAT32 and FLOAT64.
_FLOAT_TYPES = {7: 'f4', 8: 'f8'}


def cloud_xyz(msg: Any) -> np.ndarray:
    """Return the x, y, z of every point of a PointCloud2, shape (width * height, 3) [m].

    Reads the ``x``, ``y`` and ``z`` fields at their offsets (float32 or float64, either
    byte order), ``point_step`` bytes per point and ``row_step`` bytes per row.

    Raises
    ------
    ValueError
        A field missing or not a float, or data shorter than the layout says.
    """
    fields = {f.name: f for f in msg.fields}
    order = '>' if msg.is_bigendian else '<'
    names, formats, offsets = [], [], []
    for axis in 'xyz':
        f = fields.get(axis)
        if f is None or f.datatype not in _FLOAT_TYPES:
            raise ValueError(f'PointCloud2 field {axis!r} is missing or not float32/float64')
        names.append(axis)
        formats.append(order + _FLOAT_TYPES[f.datatype])
        offsets.append(int(f.offset))
    width, height, step = int(msg.width), int(msg.height), int(msg.point_step)
    dtype = np.dtype({'names': names, 'formats': formats, 'offsets': offsets,
                      'itemsize': step})
    data = bytes(msg.data)
    rows = []
    for r in range(height):
        begin = r * int(msg.row_step)
        chunk = data[begin:begin + width * step]
        if len(chunk) < width * step:
            raise ValueError(f'PointCloud2 data has {len(data)} bytes, fewer than its '
                             f'{height} x {width} points of {step} bytes')
        pts = np.frombuffer(chunk, dtype=dtype, count=width)
        rows.append(np.stack([pts[a].astype(float) for a in 'xyz'], axis=-1))
    return np.concatenate(rows) if rows else np.zeros((0, 3))


_ROWS = {
    'sensor_msgs/msg/JointState': _joint_rows,
    'std_msgs/msg/Float64MultiArray': _array_rows,
    'geometry_msgs/msg/PoseStamped': _pose_rows,
    'nav_msgs/msg/Path': _path_rows,
}


def make_table(entry: TopicMessages, start_ns: int) -> Table:
    """Turn one topic's messages into a :class:`Table`."""
    msgs = entry.messages
    times = np.asarray(entry.times, dtype=np.int64)
    cols: Dict[str, np.ndarray] = {'bag_time_ns': times,
                                   'time': (times - start_ns) * 1e-9}
    stamps = [header_stamp(m) for m in msgs]
    if msgs and all(s is not None for s in stamps):
        cols['stamp'] = np.asarray(stamps, dtype=np.int64) * 1e-9
    for name, values in _ROWS.get(entry.msgtype, _count_rows)(msgs).items():
        cols[name] = np.asarray(values, dtype=float)
    points = None
    if entry.msgtype == POINT_CLOUD2:
        try:
            points = [cloud_xyz(m) for m in msgs]
        except (ValueError, AttributeError, TypeError):
            points = None
    return Table(entry.topic, entry.msgtype, cols, points)


def csv_name(topic: str) -> str:
    """File name of a topic's CSV: ``/workspace/points`` -> ``workspace__points.csv``."""
    return topic.strip('/').replace('/', '__') + '.csv'


def _cell(name: str, v) -> Any:
    if name == 'bag_time_ns':
        return int(v)
    if isinstance(v, float) and math.isnan(v):
        return ''
    return repr(float(v))


def write_csv(table: Table, directory: Path) -> Path:
    """Write one row per message (per point for a point cloud); NaN is an empty cell."""
    path = Path(directory) / csv_name(table.topic)
    names = [n for n in table.columns
             if table.points is None or n in ('bag_time_ns', 'time', 'stamp')]
    cols = [table.columns[n] for n in names]
    with path.open('w', newline='', encoding='utf-8') as f:
        writer = csv.writer(f)
        if table.points is None:
            writer.writerow(names)
            for i in range(len(table)):
                writer.writerow([_cell(n, c[i]) for n, c in zip(names, cols)])
            return path
        writer.writerow(names + ['message', 'x', 'y', 'z'])
        for i, pts in enumerate(table.points):
            head = [_cell(n, c[i]) for n, c in zip(names, cols)] + [i]
            for p in pts:
                writer.writerow(head + [repr(float(v)) for v in p])
    return path
