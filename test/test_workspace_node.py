"""workspace_node in-process: complete JSON, reach = library, latched outputs, not blocking."""

import json

import numpy as np
from numpy.testing import assert_allclose
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from ros_harness import overrides
from sensor_msgs.msg import PointCloud2
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.kinematics.workspace import compute_workspace
from cdsm_ros.ros.conversions import cloud_points
from cdsm_ros.ros.workspace_node import WorkspaceNode

SMALL = {'workspace.samples': 20000, 'workspace.compute_on_start': False}


def make(ros, **params):
    node = ros.add(WorkspaceNode(context=ros.context,
                                 parameter_overrides=overrides({**SMALL, **params})))
    probe = ros.node('ws_probe')
    client = probe.create_client(Trigger, f'/{node.get_name()}/compute')
    return node, probe, client


def test_compute_json_complete_and_reach_agrees(ros):
    node, probe, client = make(ros)
    response = ros.call(client, Trigger.Request(), timeout=60)
    assert response.success, response.message
    stats = json.loads(response.message)
    for key in ('samples', 'sampling', 'reach', 'reach_point', 'ellipsoid', 'convex_hull',
                'voxels', 'bounds', 'elapsed_s', 'units'):
        assert key in stats
    assert stats['samples']['interior'] == 20000 and stats['sampling']['seed'] == 0
    assert 'ellipsoid' in stats['ellipsoid']['definition']
    # The same sampling through the library directly (motor limits +-2 rad on 10 mm spools
    # around 85 mm: cables 65..105 mm).
    direct = compute_workspace(RobotModel.from_params({}), [0.065] * 3, [0.105] * 3,
                               samples=20000, seed=0)
    assert stats['reach'] == pytest.approx(direct.stats['reach'], rel=1e-12)
    assert stats['convex_hull']['volume'] == pytest.approx(direct.stats['convex_hull']['volume'])
    # And from first principles: |tip| <= l <= max cable, equal at all cables at 105 mm.
    assert stats['reach'] == pytest.approx(0.105, rel=1e-12)
    assert_allclose(stats['reach_point'], [0, 0, 0.105], atol=1e-12)
    lo, hi = np.array(stats['bounds']['min']), np.array(stats['bounds']['max'])
    assert np.all(hi > lo)
    assert 0 < stats['convex_hull']['volume'] <= stats['ellipsoid']['volume'] * 1.5


def test_outputs_are_latched_for_late_subscribers(ros):
    node, probe, client = make(ros)
    assert ros.call(client, Trigger.Request(), timeout=60).success
    late = ros.node('late_rviz')
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    clouds, markers = [], []
    late.create_subscription(PointCloud2, '/workspace/points', clouds.append, latched)
    late.create_subscription(MarkerArray, '/workspace/markers', markers.append, latched)
    ros.spin_until(lambda: clouds and markers, 10, 'latched cloud and markers')
    pts = cloud_points(clouds[0])
    assert pts.shape == (node.last_result.points.shape[0], 3)
    assert_allclose(pts, node.last_result.points, atol=1e-7)        # float32 on the wire
    assert clouds[0].header.frame_id == 'cdsm_base'
    kinds = {m.ns: m for m in markers[0].markers}
    assert set(kinds) == {'workspace/ellipsoid', 'workspace/hull'}
    assert len(kinds['workspace/hull'].points) % 3 == 0 and kinds['workspace/hull'].points


def test_second_request_while_busy_is_answered_at_once(ros):
    node, probe, client = make(ros, **{'workspace.samples': 1_500_000})
    ros.spin_until(client.service_is_ready, 10)
    first = client.call_async(Trigger.Request())
    ros.spin_until(lambda: node._busy.locked(), 10, 'the first computation to start')
    second = client.call_async(Trigger.Request())
    ros.spin_until(second.done, 30, 'the answer to the second request')
    assert not first.done()        # the long computation is still running ...
    assert not second.result().success     # ... and the node answered meanwhile
    assert 'already running' in second.result().message
    ros.spin_until(first.done, 120, 'the first computation')
    assert first.result().success


def test_bad_parameters_answer_with_the_reason(ros):
    node, probe, client = make(ros)
    node.set_parameters([Parameter('workspace.length_source', value='everywhere')])
    response = ros.call(client, Trigger.Request(), timeout=60)
    assert not response.success
    assert "workspace.length_source = 'everywhere' is not allowed" in response.message
    node.set_parameters([Parameter('workspace.length_source', value='cable_ranges'),
                         Parameter('workspace.cable_length_min', value=[0.08, 0.08, 0.09]),
                         Parameter('workspace.cable_length_max', value=[0.09, 0.09, 0.08])])
    response = ros.call(client, Trigger.Request(), timeout=60)
    assert not response.success and 'cable 3 length range [0.09, 0.08] m' in response.message
    result = node.set_parameters([Parameter('workspace.samples', value=0)])[0]
    assert not result.successful            # the descriptor's range
    node.set_parameters([Parameter('workspace.cable_length_max', value=[0.09, 0.09, 0.095])])
    response = ros.call(client, Trigger.Request(), timeout=60)
    assert response.success
    # |tip| <= l = mean of the cables <= (0.09 + 0.09 + 0.095) / 3, almost straight there.
    reach = json.loads(response.message)['reach']
    assert 0.0915 < reach <= (0.09 + 0.09 + 0.095) / 3
