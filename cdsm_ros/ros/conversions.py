"""numpy <-> ROS message conversions used by the nodes (no node state here).

All lengths in metres; quaternions (x, y, z, w) via
:func:`cdsm_ros.kinematics.rotations.matrix_to_quaternion`, the one place that decides
the order.
"""

from __future__ import annotations

from typing import List, Sequence

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose, PoseStamped, Quaternion, Transform
from geometry_msgs.msg import TransformStamped, Vector3
from nav_msgs.msg import Path
import numpy as np
from sensor_msgs.msg import JointState, PointCloud2, PointField
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from cdsm_ros.kinematics.pcc import Configuration
from cdsm_ros.kinematics.rotations import matrix_to_quaternion
from cdsm_ros.topics import configuration_names


def _pose(position: Sequence[float], quaternion: Sequence[float]) -> Pose:
    """Return a geometry_msgs/Pose of a position [m] and a quaternion (x, y, z, w), floats."""
    pose = Pose()           # filled in place: a keyword constructor per field costs 3x more
    p, o = pose.position, pose.orientation
    p.x, p.y, p.z = position
    o.x, o.y, o.z, o.w = quaternion
    return pose


def poses_from_transforms(transforms: np.ndarray) -> list:
    """Convert transforms of shape (n, 4, 4) to a list of geometry_msgs/Pose."""
    quats = matrix_to_quaternion(transforms[:, :3, :3]).tolist()
    return [_pose(p, q) for p, q in zip(transforms[:, :3, 3].tolist(), quats)]


def pose_stamped(transform: np.ndarray, header: Header) -> PoseStamped:
    """Convert one transform of shape (4, 4) into a PoseStamped with ``header``."""
    # One matrix takes matrix_to_quaternion's float path (the tip pose of every message).
    return PoseStamped(header=header, pose=_pose(
        transform[:3, 3].tolist(), matrix_to_quaternion(transform[:3, :3]).tolist()))


def transforms_stamped(transforms: np.ndarray, header: Header, parents: Sequence[str],
                       children: Sequence[str]) -> List[TransformStamped]:
    """Convert transforms of shape (n, 4, 4) [m] into n TransformStamped (as TF carries them).

    Parameters
    ----------
    transforms : numpy.ndarray, shape (n, 4, 4)
        ``transforms[i]`` is the pose of frame ``children[i]`` in frame ``parents[i]``
        (translation in metres).
    header : std_msgs/Header
        Its stamp goes on every transform (its frame_id is not used).
    parents, children : sequence of str, length n
        Frame ids: each transform's ``header.frame_id`` and ``child_frame_id``.
    """
    transforms = np.asarray(transforms, float).reshape(-1, 4, 4)
    if not len(parents) == len(children) == transforms.shape[0]:
        raise ValueError(f'{transforms.shape[0]} transform(s) but {len(parents)} parent(s) '
                         f'and {len(children)} child frame(s)')
    quats = matrix_to_quaternion(transforms[:, :3, :3])
    out = []
    for t, q, parent, child in zip(transforms, quats, parents, children):
        out.append(TransformStamped(
            header=Header(stamp=header.stamp, frame_id=parent), child_frame_id=child,
            transform=Transform(
                translation=Vector3(x=float(t[0, 3]), y=float(t[1, 3]), z=float(t[2, 3])),
                rotation=Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]),
                                    w=float(q[3])))))
    return out


def path_msg(transforms: np.ndarray, header: Header) -> Path:
    """Convert backbone poses of shape (n, 4, 4) into a nav_msgs/Path (every pose stamped)."""
    return Path(header=header, poses=[PoseStamped(header=header, pose=p)
                                      for p in poses_from_transforms(transforms)])


def configuration_msg(config: Configuration, header: Header) -> JointState:
    """Encode one configuration (arrays of shape (n_sections,)) as a named JointState."""
    n = config.n_sections
    values = np.stack([config.arc_length, config.curvature, config.bending_plane,
                       config.bend_angle], axis=-1).reshape(-1)
    return JointState(header=header, name=configuration_names(n),
                      position=[float(v) for v in values])


def _color(r: float, g: float, b: float, a: float = 1.0) -> ColorRGBA:
    return ColorRGBA(r=r, g=g, b=b, a=a)


def robot_markers(backbone: np.ndarray, section_ends: np.ndarray, cable_offset: np.ndarray,
                  cable_angles: np.ndarray, samples_per_section: int,
                  header: Header, ns: str = 'cdsm') -> MarkerArray:
    """Build RViz markers: backbone line, a disk at each section end, and the cables.

    Parameters
    ----------
    backbone : numpy.ndarray, shape (1 + n_sections * samples_per_section, 4, 4)
        Backbone poses, base first.
    section_ends : numpy.ndarray, shape (n_sections, 4, 4)
        Frames at the section ends.
    cable_offset : numpy.ndarray, shape (n_sections,)
        d [m] per section.
    cable_angles : numpy.ndarray, shape (n_sections, 3)
        beta [rad] per cable.
    samples_per_section : int
        Backbone poses per section.
    header : std_msgs/Header
        Frame and stamp of every marker.
    """
    markers = []
    line = Marker(header=header, ns=f'{ns}/backbone', id=0, type=Marker.LINE_STRIP,
                  action=Marker.ADD, scale=Vector3(x=0.003), color=_color(0.9, 0.9, 0.9))
    line.pose.orientation.w = 1.0
    line.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
                   for p in backbone[:, :3, 3]]
    markers.append(line)
    disk_radius = 2.0 * float(np.max(cable_offset)) * 1.3
    for k, end in enumerate(section_ends):
        disk = Marker(header=header, ns=f'{ns}/disks', id=k, type=Marker.CYLINDER,
                      action=Marker.ADD, pose=poses_from_transforms(end[None])[0],
                      scale=Vector3(x=disk_radius, y=disk_radius, z=0.002),
                      color=_color(0.2, 0.5, 0.9, 0.8))
        markers.append(disk)
    n_sections = section_ends.shape[0]
    colors = [_color(0.9, 0.2, 0.2), _color(0.2, 0.8, 0.2), _color(0.2, 0.3, 0.9)]
    cable_id = 0
    for j in range(n_sections):
        # A cable of section j runs at d_j, angle beta, from the base to the end of section j.
        last = 1 + (j + 1) * samples_per_section
        frames = backbone[:last]
        for i, beta in enumerate(cable_angles[j]):
            local = np.array([cable_offset[j] * np.cos(beta), cable_offset[j] * np.sin(beta),
                              0.0, 1.0])
            pts = frames @ local
            cable = Marker(header=header, ns=f'{ns}/cables', id=cable_id,
                           type=Marker.LINE_STRIP, action=Marker.ADD,
                           scale=Vector3(x=0.001), color=colors[i % 3])
            cable.pose.orientation.w = 1.0
            cable.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in pts]
            markers.append(cable)
            cable_id += 1
    return MarkerArray(markers=markers)


def point_cloud(points: np.ndarray, header: Header) -> PointCloud2:
    """Pack points of shape (n, 3) [m] as an unordered PointCloud2 of float32 x, y, z."""
    data = np.ascontiguousarray(points, dtype='<f4')
    fields = [PointField(name=name, offset=4 * i, datatype=PointField.FLOAT32, count=1)
              for i, name in enumerate('xyz')]
    return PointCloud2(header=header, height=1, width=int(data.shape[0]), fields=fields,
                       is_bigendian=False, point_step=12, row_step=12 * int(data.shape[0]),
                       data=data.tobytes(), is_dense=True)


def cloud_points(cloud: PointCloud2) -> np.ndarray:
    """Unpack a float32 x, y, z PointCloud2 as written by :func:`point_cloud`, (n, 3)."""
    return np.frombuffer(bytes(cloud.data), dtype='<f4').reshape(-1, 3).astype(float)


def stamp_is_zero(stamp: Time) -> bool:
    """Return True for an unset stamp (``ros2 topic pub`` without a header)."""
    return stamp.sec == 0 and stamp.nanosec == 0


def joint_positions(msg: JointState, names: Sequence[str]) -> np.ndarray:
    """Return ``msg.position`` in the order of ``names``, shape (len(names),).

    An empty ``msg.name`` is taken in order (as ``ros2 topic pub`` users often write it).

    Raises
    ------
    ValueError
        Wrong count, or names that are not exactly ``names``.
    """
    positions = list(msg.position)
    if not msg.name:
        if len(positions) != len(names):
            raise ValueError(f'got {len(positions)} position(s) {positions} with no names; '
                             f'expected {len(names)} in the order {list(names)}')
        return np.array(positions, dtype=float)
    if len(msg.name) != len(positions):
        raise ValueError(f'{len(msg.name)} name(s) but {len(positions)} position(s)')
    if sorted(msg.name) != sorted(names):
        raise ValueError(f'names {list(msg.name)} do not match the expected {list(names)}')
    index = {n: i for i, n in enumerate(msg.name)}
    return np.array([positions[index[n]] for n in names], dtype=float)
