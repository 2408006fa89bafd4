"""The worker's serialized workspace markers are the message the node would build."""

from builtin_interfaces.msg import Time
import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from cdsm_ros.kinematics.workspace import WorkspaceResult
from cdsm_ros.ros.workspace_node import workspace_markers
from cdsm_ros.workspace_box import compute_from_params
from cdsm_ros.workspace_markers import encode_marker_array, marker_specs, stamp_marker_array


def wire(message_bytes):
    """Return the message as a subscriber gets it (float32 colours, padding ignored)."""
    return deserialize_message(message_bytes, MarkerArray)


def check(result, frame_id, sec, nanosec):
    header = Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id)
    reference = serialize_message(workspace_markers(result, header))
    data, offsets = encode_marker_array(marker_specs(result.stats, result.hull_triangles),
                                        frame_id)
    mine = stamp_marker_array(data, offsets, sec, nanosec)
    assert len(mine) == len(reference)
    assert wire(mine) == wire(reference)
    return wire(mine)


def test_a_real_hull_serializes_as_rclpy_does():
    result = compute_from_params({'workspace.samples': 3000})
    msg = check(result, 'cdsm_base', 1_700_000_000, 123_456_789)
    hull = msg.markers[1]
    assert hull.ns == 'workspace/hull' and len(hull.points) == 3 * result.hull_triangles.shape[0]
    assert hull.header.stamp.sec == 1_700_000_000 and hull.header.frame_id == 'cdsm_base'
    assert msg.markers[0].type == msg.markers[0].SPHERE


def test_odd_string_lengths_and_an_empty_hull_keep_the_alignment():
    stats = {'ellipsoid': {'center': [0.01, -0.02, 0.08], 'semi_axes': [0.03, 0.03, 0.01]}}
    for frame in ('', 'a', 'ab', 'abc', 'frame_with_odd_len'):
        for faces in (0, 1, 5):
            tri = np.random.default_rng(faces).random((faces, 3, 3))
            check(WorkspaceResult(np.zeros((0, 3)), stats, tri), frame, 7, 9)


def test_the_mvee_marker_is_an_oriented_sphere():
    from cdsm_ros.kinematics.rotations import quaternion_to_matrix
    result = compute_from_params({'workspace.samples': 3000})
    msg = check(result, 'cdsm_base', 3, 4)
    mvee = msg.markers[2]
    e = result.stats['mvee']
    assert mvee.ns == 'workspace/mvee' and mvee.id == 2 and mvee.type == mvee.SPHERE
    o = mvee.pose.orientation
    np.testing.assert_allclose(quaternion_to_matrix([o.x, o.y, o.z, o.w]), e['rotation'],
                               atol=1e-12)
    np.testing.assert_allclose([mvee.scale.x, mvee.scale.y, mvee.scale.z],
                               2 * np.array(e['semi_axes']), rtol=1e-12)
    p = mvee.pose.position
    np.testing.assert_allclose([p.x, p.y, p.z], e['center'], rtol=1e-12)
    # Statistics without an MVEE (an older result): the two markers only.
    assert len(marker_specs({'ellipsoid': result.stats['ellipsoid']},
                            result.hull_triangles)) == 2
