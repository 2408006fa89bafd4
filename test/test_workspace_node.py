"""workspace_node in-process: JSON = library, worker process, stock executors, refusals."""

import json
import math
import os
import threading

import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest
from rcl_interfaces.msg import ParameterEvent
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, qos_profile_parameter_events, QoSProfile
from ros_harness import overrides
from sensor_msgs.msg import PointCloud2
from std_srvs.srv import Trigger
from test_actuator_node import Rig
from test_workspace_worker import pid_exists
from visualization_msgs.msg import MarkerArray
import workspace_faults

from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.kinematics.workspace import compute_workspace, even_subset
from cdsm_ros.ros.conversions import cloud_points
from cdsm_ros.ros.workspace_node import workspace_markers, WorkspaceNode
from cdsm_ros.workspace_box import compute_from_params, SAMPLES_MAX
from cdsm_ros.workspace_worker import WorkspaceWorker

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


def test_answer_is_exactly_the_in_process_library_call(ros):
    params = {'workspace.samples': 30000, 'workspace.seed': 11,
              'workspace.cloud_max_points': 7000}
    node, probe, client = make(ros, **params)
    response = ros.call(client, Trigger.Request(), timeout=60)
    direct = compute_from_params(params)
    got, want = json.loads(response.message), json.loads(json.dumps(direct.stats))
    got.pop('elapsed_s'), want.pop('elapsed_s')
    assert got == want
    assert_array_equal(node.last_result.hull_triangles, direct.hull_triangles)
    assert_array_equal(node.last_result.points, even_subset(direct.points, 7000))


def test_the_computation_runs_in_another_process(ros, monkeypatch):
    # Broken in this process only: the node must not compute here.
    def broken(*args, **kwargs):
        raise AssertionError('computed in the node process')
    monkeypatch.setattr('cdsm_ros.workspace_box.compute_workspace', broken)
    monkeypatch.setattr('cdsm_ros.kinematics.workspace.configuration_with_validity', broken)
    node, probe, client = make(ros, **{'workspace.samples': 1_500_000})
    ros.spin_until(client.service_is_ready, 10)
    future = client.call_async(Trigger.Request())
    ros.spin_until(lambda: node.worker.pid, 30, 'the worker process')
    assert node.worker.pid != os.getpid()
    ros.spin_until(future.done, 120, 'the answer')
    assert future.result().success, future.result().message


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
    assert set(kinds) == {'workspace/ellipsoid', 'workspace/hull', 'workspace/mvee'}
    assert len(kinds['workspace/hull'].points) % 3 == 0 and kinds['workspace/hull'].points
    # The worker's serialized markers are the message workspace_markers builds, same stamp.
    assert markers[0].markers[0].header.stamp == clouds[0].header.stamp
    expected = workspace_markers(node.last_result, clouds[0].header)
    for got, want in zip(markers[0].markers, expected.markers):
        assert got.ns == want.ns and got.header == want.header and got.points == want.points
        assert got.scale == want.scale and got.pose == want.pose


@pytest.fixture
def held(tmp_path, monkeypatch):
    """Make a FIFO that holds computations of ``workspace_faults.compute_when_released``."""
    fifo = tmp_path / 'release'
    os.mkfifo(fifo)
    monkeypatch.setenv(workspace_faults.RELEASE, str(fifo))
    return fifo


def test_a_request_while_busy_gets_the_running_computation(ros, held):
    # Changed behaviour: a second request used to be refused ("already running").
    node, probe, client = make(ros)
    node.worker = WorkspaceWorker(compute=workspace_faults.compute_when_released)
    ros.spin_until(client.service_is_ready, 10)
    first = client.call_async(Trigger.Request())
    ros.spin_until(lambda: node.worker.pid, 30, 'the first computation to start')
    second = client.call_async(Trigger.Request())
    ros.spin_until(lambda: second.done() or node.requests_waiting == 2, 30,
                   'the second request to join or be answered')
    assert not second.done(), second.result().message
    assert node.worker.busy and not first.done()
    workspace_faults.release(held)
    ros.spin_until(lambda: first.done() and second.done(), 60, 'both answers')
    assert first.result().success, first.result().message
    assert second.result().message == first.result().message      # one computation
    assert not node.busy


def test_a_request_during_the_computation_on_start_gets_its_result(ros, held):
    # A client calling right after start-up, while compute_on_start runs, was refused.
    node = WorkspaceNode(context=ros.context, parameter_overrides=overrides(
        {**SMALL, 'workspace.compute_on_start': True}))
    node.worker = WorkspaceWorker(compute=workspace_faults.compute_when_released)
    ros.add(node)
    client = ros.node('ws_probe').create_client(Trigger, '/workspace_node/compute')
    ros.spin_until(lambda: node.worker.pid and client.service_is_ready(), 30,
                   'the computation on start and the service')
    future = client.call_async(Trigger.Request())
    ros.spin_until(lambda: future.done() or node.requests_waiting == 1, 30,
                   'the request to join or be answered')
    assert not future.done(), future.result().message
    workspace_faults.release(held)
    ros.spin_until(future.done, 60, 'the answer')
    assert future.result().success, future.result().message
    stats = json.loads(future.result().message)
    assert stats['reach'] == pytest.approx(0.105, rel=1e-12)
    assert stats['samples']['interior'] == SMALL['workspace.samples']
    assert node.last_result is not None and not node.busy


@pytest.mark.parametrize('executor_class', [SingleThreadedExecutor, MultiThreadedExecutor])
def test_answered_when_alone_under_a_stock_executor(ros, executor_class):
    # As `ros2 run cdsm_ros workspace_node` runs it: its own executor, blocking in spin()
    # (the harness's spin_once timeouts would wake it and hide a missing wake-up).
    node = WorkspaceNode(context=ros.context, parameter_overrides=overrides(SMALL))
    executor = executor_class(context=ros.context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        client = ros.node('ws_client').create_client(Trigger, '/workspace_node/compute')
        response = ros.call(client, Trigger.Request(), timeout=60)
        assert response.success, response.message
        assert json.loads(response.message)['reach'] == pytest.approx(0.105, rel=1e-12)
        # And again (the guard condition is re-armed).
        assert ros.call(client, Trigger.Request(), timeout=60).success
    finally:
        executor.shutdown()
        spinner.join(10)
        node.destroy_node()
    assert not spinner.is_alive()


BAD = [
    ([('workspace.boundary_grid', 1)],
     'workspace.boundary_grid = 1 is not allowed: 0 (no boundary grid) or an integer >= 2'),
    ([('workspace.length_source', 'foo')],
     "workspace.length_source = 'foo' is not allowed: use 'motor_limits' or 'cable_ranges'"),
    ([('workspace.length_source', 'cable_ranges'),
      ('workspace.cable_length_min', [0.08, 0.08, 0.09]),
      ('workspace.cable_length_max', [0.09, 0.09, 0.08])],
     'workspace.cable_length_min[2] = 0.09 m is more than workspace.cable_length_max[2] = '
     '0.08 m'),
    ([('workspace.length_source', 'cable_ranges'),
      ('workspace.cable_length_min', [0.08, 0.08])],
     'workspace.cable_length_min has 2 value(s) [0.08, 0.08]; the robot has 3 cable(s)'),
    ([('workspace.voxel_size', math.nan)], 'workspace.voxel_size'),     # refused by rcl
    ([('robot.cable_offset', [0.02, 0.02])], 'robot.cable_offset has 2 value(s)'),
    ([('base_frame', '')], 'base_frame must be a non-empty string'),
    ([('frame_prefix', '/arm1/')], "frame_prefix = '/arm1/' must not start with \"/\""),
    ([('frame_prefix', 'arm 1/')], 'must not contain whitespace'),
    # The spool parameters follow the actuator: never set directly, whatever the value.
    ([('actuation.zero_angle', [0.1, 0.0, 0.0])],
     'actuation.zero_angle follows the actuator (/actuator_node)'),
    ([('workspace.seed', 3), ('actuation.spool_radius', [0.02, 0.02, 0.02])],
     'actuation.spool_radius follows the actuator'),
]


@pytest.mark.parametrize('changes, reason', BAD, ids=[c[0][0] for c, _ in BAD])
def test_bad_parameters_are_refused_when_set(ros, changes, reason):
    node, probe, client = make(ros)
    before = {name: node.get_parameter(name).value for name, _ in changes}
    result = node.set_parameters_atomically([Parameter(n, value=v) for n, v in changes])
    assert not result.successful
    assert reason in result.reason, result.reason
    after = {name: node.get_parameter(name).value for name, _ in changes}
    assert after == before                      # nothing was applied
    assert ros.call(client, Trigger.Request(), timeout=60).success     # still computes


def test_good_parameters_apply_together_and_compute(ros):
    node, probe, client = make(ros)
    result = node.set_parameters_atomically([
        Parameter('workspace.length_source', value='cable_ranges'),
        Parameter('workspace.cable_length_min', value=[0.08, 0.08, 0.09]),
        Parameter('workspace.cable_length_max', value=[0.09, 0.09, 0.095])])
    assert result.successful, result.reason
    # One at a time the same values would pass too: each would-be set is whole.
    assert node.set_parameters([Parameter('workspace.seed', value=5)])[0].successful
    response = ros.call(client, Trigger.Request(), timeout=60)
    assert response.success, response.message
    # |tip| <= l = mean of the cables <= (0.09 + 0.09 + 0.095) / 3, almost straight there.
    reach = json.loads(response.message)['reach']
    assert 0.0915 < reach <= (0.09 + 0.09 + 0.095) / 3
    assert not node.set_parameters([Parameter('workspace.samples', value=SAMPLES_MAX + 1)]
                                   )[0].successful           # the descriptor's range
    assert node.set_parameters([Parameter('workspace.samples', value=SAMPLES_MAX)]
                               )[0].successful


@pytest.mark.parametrize('params, reason', [
    ({'workspace.boundary_grid': 1}, 'workspace_node: workspace.boundary_grid = 1 is not '
                                     'allowed'),
    ({'actuation.spool_radius': [0.01, -0.01, 0.01]}, 'workspace_node: actuation.spool_radius '
                                                      'must be > 0 m'),
    ({'workspace.samples': SAMPLES_MAX + 1}, "parameter 'workspace.samples'"),
])
def test_bad_parameters_at_start_up_stop_the_node(ros, params, reason):
    with pytest.raises(ValueError) as caught:
        WorkspaceNode(context=ros.context, parameter_overrides=overrides({**SMALL, **params}))
    assert reason in str(caught.value) and '\n' not in str(caught.value)


@pytest.mark.parametrize('compute, text', [
    (workspace_faults.raise_runtime_error, 'RuntimeError: boom in the worker'),
    (workspace_faults.kill_itself, 'killed by SIGKILL'),
])
def test_every_failure_is_answered(ros, compute, text):
    node, probe, client = make(ros)
    node.worker = WorkspaceWorker(compute=compute)
    response = ros.call(client, Trigger.Request(), timeout=60)
    assert not response.success
    assert text in json.loads(response.message)['error']
    assert not node.busy
    node.worker = WorkspaceWorker()                 # and the next request computes
    assert ros.call(client, Trigger.Request(), timeout=60).success


def test_destroying_the_node_stops_its_computation(ros):
    node = WorkspaceNode(context=ros.context, parameter_overrides=overrides(SMALL))
    ros.executor.add_node(node)
    node.worker = WorkspaceWorker(compute=workspace_faults.block_forever)
    client = ros.node('ws_client').create_client(Trigger, '/workspace_node/compute')
    ros.spin_until(client.service_is_ready, 10)
    client.call_async(Trigger.Request())
    pid = ros.spin_until(lambda: node.worker.pid, 30, 'the worker process')
    ros.executor.remove_node(node)
    node.destroy_node()                             # returns: no hang
    assert not pid_exists(pid)                      # and no orphan


# --- frames and the actuator's spool parameters -----------------------------------------------


def test_frame_prefix_is_in_every_published_frame_id(ros):
    node, probe, client = make(ros, frame_prefix='arm1/')
    assert node.frame_id == 'arm1/cdsm_base'
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    clouds, markers = [], []
    probe.create_subscription(PointCloud2, '/workspace/points', clouds.append, latched)
    probe.create_subscription(MarkerArray, '/workspace/markers', markers.append, latched)
    assert ros.call(client, Trigger.Request(), timeout=60).success
    ros.spin_until(lambda: clouds and markers, 10, 'cloud and markers')
    assert clouds[-1].header.frame_id == 'arm1/cdsm_base'
    assert {m.header.frame_id for m in markers[-1].markers} == {'arm1/cdsm_base'}


def test_a_bad_frame_prefix_stops_the_node_at_start(ros):
    with pytest.raises(ValueError, match='frame_prefix = .* must not start with'):
        WorkspaceNode(context=ros.context,
                      parameter_overrides=overrides({**SMALL, 'frame_prefix': '/x'}))


def test_zero_on_the_actuator_is_followed_by_the_workspace_node(ros):
    rig = Rig(ros)
    node, probe, client = make(ros)
    assert node.actuator_fqn == '/actuator_node'
    ros.spin_until(lambda: rig.node.count_subscribers('/parameter_events') > 0, 10,
                   "the workspace node's /parameter_events subscription")
    rig.publish('motor_commands', [1.0, -0.5, 0.25])
    rig.wait_lengths([0.075, 0.090, 0.0825])
    assert rig.call('zero').success
    stored = list(rig.node.get_parameter('actuation.zero_angle').value)
    assert np.allclose(stored, [1.0, -0.5, 0.25], atol=1e-6)
    ros.spin_until(lambda: list(node.get_parameter('actuation.zero_angle').value) == stored,
                   10, "the workspace node's actuation.zero_angle to follow ~/zero")
    # And ~/compute uses it: the box is the motor limits through the re-zeroed mapping.
    response = ros.call(client, Trigger.Request(), timeout=60)
    assert response.success, response.message


class Spoofer:
    """Publish ParameterEvents as if another node had changed its parameters."""

    def __init__(self, ros, probe):
        self.pub = probe.create_publisher(ParameterEvent, '/parameter_events',
                                          qos_profile_parameter_events)
        ros.spin_until(lambda: self.pub.get_subscription_count() > 0, 10,
                       "the workspace node's /parameter_events subscription")

    def changed(self, node_name, **values):
        event = ParameterEvent(node=node_name)
        event.changed_parameters = [Parameter(name.replace('__', '.'), value=v)
                                    .to_parameter_msg() for name, v in values.items()]
        self.pub.publish(event)


def test_only_the_named_actuator_is_followed_and_its_values_are_checked(ros):
    node, probe, client = make(ros, actuator_name='arm_actuator')
    assert node.actuator_fqn == '/arm_actuator'
    spoof = Spoofer(ros, probe)
    spoof.changed('/actuator_node', actuation__spool_radius=[0.02] * 3)     # not followed
    spoof.changed('/arm_actuator', actuation__spool_radius=[-0.01, 0.02, 0.02])    # refused
    spoof.changed('/arm_actuator', actuation__rest_length=[0.09] * 3)       # taken, in order
    ros.spin_until(lambda: list(node.get_parameter('actuation.rest_length').value)
                   == [0.09] * 3, 10, 'the followed rest length')
    assert list(node.get_parameter('actuation.spool_radius').value) == [0.01] * 3
    spoof.changed('/arm_actuator', actuation__spool_radius=[0.02] * 3)
    ros.spin_until(lambda: list(node.get_parameter('actuation.spool_radius').value)
                   == [0.02] * 3, 10, 'the followed spool radius')


def test_the_actuator_is_found_in_the_namespace(ros):
    node = ros.add(WorkspaceNode(context=ros.context, namespace='arm1',
                                 parameter_overrides=overrides(SMALL)))
    assert node.actuator_fqn == '/arm1/actuator_node'
