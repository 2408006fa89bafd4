"""The workspace markers (ellipsoid and convex hull) as plain data and as CDR bytes, no rclpy.

``workspace_node`` publishes them on ``workspace/markers`` (visualization_msgs/MarkerArray,
transient-local). The hull of a large sample has many faces (11,418 for 5 M samples of the
default robot, 34,254 points); building that message from Python objects and converting it
at ``publish`` costs about 90 ms, holding the GIL in the node's process, which stalls every
other node of a one-process suite (the actuator's 100 Hz loop). So the worker process
encodes the MarkerArray here as serialized CDR (plain little-endian CDR with the ROS 2
encapsulation header, as rmw_fastrtps and rmw_cyclonedds write it) and the node only stamps
the bytes and publishes them raw. ``test/test_workspace_markers.py`` checks the bytes
against ``rclpy.serialization.serialize_message`` of the same message built with rclpy.

The content (namespaces, ids, colours; SI units):

- ``workspace/ellipsoid`` id 0, SPHERE: centre and diameters of the axis-aligned ellipsoid
  of the statistics (:func:`cdsm_ros.kinematics.workspace.ellipsoid_of`);
- ``workspace/hull`` id 1, TRIANGLE_LIST: the corners of every convex-hull face;
- ``workspace/mvee`` id 2, SPHERE: the minimum-volume enclosing ellipsoid of the statistics
  (:func:`cdsm_ros.kinematics.workspace.mvee_of`): centre, orientation (its semi-axes along
  the marker's x, y, z) and diameters; left out when the statistics have none.
"""

from __future__ import annotations

from dataclasses import dataclass
import struct
from typing import Any, Iterable, List, Mapping, Sequence, Tuple

import numpy as np

from cdsm_ros.kinematics.rotations import matrix_to_quaternion

#: visualization_msgs/Marker type and action constants used here.
SPHERE = 2
TRIANGLE_LIST = 11
ADD = 0


@dataclass(frozen=True)
class MarkerSpec:
    """One visualization_msgs/Marker, as data (the fields the workspace markers set).

    Attributes
    ----------
    ns : str
        Namespace.
    marker_id : int
        Marker id.
    marker_type : int
        Marker type (:data:`SPHERE`, :data:`TRIANGLE_LIST`).
    position : tuple of 3 float
        Pose position [m].
    scale : tuple of 3 float
        Scale [m] (SPHERE: diameters; TRIANGLE_LIST: 1).
    color : tuple of 4 float
        RGBA, 0..1.
    points : numpy.ndarray, shape (n, 3)
        Points [m] (TRIANGLE_LIST: three per face), float64.
    orientation : tuple of 4 float
        Pose orientation, quaternion (x, y, z, w); identity by default.
    """

    ns: str
    marker_id: int
    marker_type: int
    position: Tuple[float, float, float]
    scale: Tuple[float, float, float]
    color: Tuple[float, float, float, float]
    points: np.ndarray
    orientation: Tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)


def _three(values: Iterable[Any], scale: float = 1.0) -> Tuple[float, float, float]:
    x, y, z = (scale * float(v) for v in values)
    return x, y, z


def marker_specs(stats: Mapping[str, Any], hull_triangles: np.ndarray) -> List[MarkerSpec]:
    """Return the ellipsoid and hull markers of a workspace result.

    Parameters
    ----------
    stats : mapping
        Workspace statistics (uses ``stats['ellipsoid']['center']`` and ``['semi_axes']`` [m],
        and ``stats['mvee']`` ``center``, ``semi_axes`` [m] and ``rotation`` when present).
    hull_triangles : numpy.ndarray, shape (n_faces, 3, 3)
        Corner points of the hull's faces [m].

    Returns
    -------
    list of MarkerSpec
        Ellipsoid (SPHERE), hull (TRIANGLE_LIST), then the MVEE (SPHERE) if the statistics
        have one.
    """
    e = stats['ellipsoid']
    centre = _three(e['center'])
    diameters = _three(e['semi_axes'], 2.0)
    points = np.ascontiguousarray(np.asarray(hull_triangles, dtype=float).reshape(-1, 3))
    specs = [
        MarkerSpec('workspace/ellipsoid', 0, SPHERE, centre, diameters, (0.2, 0.6, 1.0, 0.15),
                   np.empty((0, 3))),
        MarkerSpec('workspace/hull', 1, TRIANGLE_LIST, (0.0, 0.0, 0.0), (1.0, 1.0, 1.0),
                   (1.0, 0.6, 0.1, 0.3), points),
    ]
    m = stats.get('mvee') or {}
    if m.get('rotation') is not None:
        qx, qy, qz, qw = (float(v) for v in matrix_to_quaternion(
            np.asarray(m['rotation'], dtype=float)))
        specs.append(MarkerSpec(
            'workspace/mvee', 2, SPHERE, _three(m['center']), _three(m['semi_axes'], 2.0),
            (0.9, 0.2, 0.2, 0.12), np.empty((0, 3)), (qx, qy, qz, qw)))
    return specs


class _CdrWriter:
    """Little-endian CDR: each primitive aligned to its size from the start of the payload."""

    def __init__(self) -> None:
        self.buf = bytearray(b'\x00\x01\x00\x00')     # encapsulation: CDR_LE, no options

    def _align(self, size: int) -> None:
        self.buf += bytes(-(len(self.buf) - 4) % size)

    def pack(self, fmt: str, *values) -> int:
        """Append primitives of one size (``fmt`` struct codes); return their offset."""
        size = struct.calcsize('<' + fmt.lstrip('0123456789')[0])
        self._align(size)
        offset = len(self.buf)
        self.buf += struct.pack('<' + fmt, *values)
        return offset

    def string(self, text: str) -> None:
        data = text.encode('utf-8')
        self.pack('I', len(data) + 1)
        self.buf += data + b'\x00'

    def stamp(self) -> int:
        """Append a zero builtin_interfaces/Time (set later); return its offset."""
        return self.pack('iI', 0, 0)

    def doubles(self, values: np.ndarray) -> None:
        """Append a sequence of float64 structs (geometry_msgs/Point[]), shape (n, k)."""
        self.pack('I', int(values.shape[0]))
        if values.shape[0]:
            self._align(8)
            self.buf += np.ascontiguousarray(values, dtype='<f8').tobytes()


def encode_marker_array(specs: Sequence[MarkerSpec], frame_id: str
                        ) -> Tuple[bytes, List[int]]:
    """Serialize a visualization_msgs/MarkerArray of ``specs`` with zero stamps.

    Parameters
    ----------
    specs : sequence of MarkerSpec
        The markers, in order.
    frame_id : str
        ``header.frame_id`` of every marker.

    Returns
    -------
    data : bytes
        The serialized message (Jazzy's Marker definition; every field not in
        :class:`MarkerSpec` at its default).
    stamp_offsets : list of int
        Byte offset of each marker's ``header.stamp`` (for :func:`stamp_marker_array`).
    """
    w = _CdrWriter()
    offsets = []
    w.pack('I', len(specs))
    for m in specs:
        offsets.append(w.stamp())                   # header
        w.string(frame_id)
        w.string(m.ns)
        w.pack('iii', int(m.marker_id), int(m.marker_type), ADD)
        w.pack('7d', *m.position, *m.orientation)   # pose: position, orientation (x y z w)
        w.pack('3d', *m.scale)
        w.pack('4f', *m.color)
        w.pack('iI', 0, 0)                          # lifetime: forever
        w.pack('?', False)                          # frame_locked
        w.doubles(m.points)
        w.pack('I', 0)                              # colors
        w.string('')                                # texture_resource
        w.stamp()                                   # texture: header, format, data
        w.string('')
        w.string('')
        w.pack('I', 0)
        w.pack('I', 0)                              # uv_coordinates
        w.string('')                                # text
        w.string('')                                # mesh_resource
        w.string('')                                # mesh_file: filename, data
        w.pack('I', 0)
        w.pack('?', False)                          # mesh_use_embedded_materials
    return bytes(w.buf), offsets


def stamp_marker_array(data: bytes, stamp_offsets: Sequence[int], sec: int,
                       nanosec: int) -> bytes:
    """Return ``data`` with every marker's ``header.stamp`` set to ``(sec, nanosec)``."""
    out = bytearray(data)
    for offset in stamp_offsets:
        struct.pack_into('<iI', out, offset, int(sec), int(nanosec))
    return bytes(out)
