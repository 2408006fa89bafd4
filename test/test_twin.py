"""The twin library (cdsm_ros.twin): the true robot, the tracker's noise and latency; no ROS."""

import math
import re

from conftest import DEFAULT_PARAMS, REPO
from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
import yaml

from cdsm_ros.actuation.config import ActuationConfig
from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.params import ACTUATION, ROBOT, TRACKER
from cdsm_ros.params.file import load_params
from cdsm_ros.twin import differences, LatencyQueue, matrix_to_pose, pose_to_matrix
from cdsm_ros.twin import ROBOT_PARAMS, rotation_from_vector, SPOOL_PARAMS, TrackerNoise
from cdsm_ros.twin import TrackerSettings, TrueRobot

TWIN = REPO / 'config' / 'twin.yaml'
angles = st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3)
unit_quaternions = st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(
    lambda q: np.linalg.norm(q) > 0.1).map(lambda q: list(np.array(q) / np.linalg.norm(q)))
positions = st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3)


@settings(max_examples=200, deadline=None)
@given(angles, st.integers(0, 2 ** 32))
def test_a_twin_of_the_configured_robot_without_noise_is_the_model(motor_angles, seed):
    """Twin params == configured params, no noise, identity: exactly the model's tip_pose."""
    configured = load_params(DEFAULT_PARAMS, 'cdsm')
    twin = TrueRobot.from_params(configured)
    noise = TrackerNoise(0.0, 0.0, seed)
    model = RobotModel.from_params(configured)
    spool = ActuationConfig.from_params(
        {k: v for k, v in configured.items() if k.startswith('actuation.')}).spool
    want = model.forward(spool.angles_to_lengths(motor_angles)).tip
    assert np.array_equal(noise.apply(twin.tip_from_motor_angles(motor_angles)), want)


@settings(max_examples=100, deadline=None)
@given(angles, positions, unit_quaternions)
def test_the_tracker_sees_the_tip_through_the_base_pose(motor_angles, position, quaternion):
    pose = [*position, *quaternion]
    twin = TrueRobot.from_params({'tracker.base_to_tracker': pose})
    base = twin.tip_in_base(motor_angles)
    seen = twin.tip_from_motor_angles(motor_angles)
    # The tip's position in the tracker frame is the base's position plus the rotated tip.
    rotation = Rotation.from_quat(quaternion).as_matrix()
    np.testing.assert_allclose(seen[:3, 3], np.array(position) + rotation @ base[:3, 3],
                               atol=1e-12)
    np.testing.assert_allclose(seen[:3, :3], rotation @ base[:3, :3], atol=1e-12)
    back = pose_to_matrix(matrix_to_pose(twin.base_to_tracker))
    np.testing.assert_allclose(back, twin.base_to_tracker, atol=1e-12)


def test_the_true_spools_and_geometry_move_the_tip():
    """Each of the twin's parameters goes into its tip: motor angles -> true lengths -> FK."""
    straight = np.zeros(3)
    reference = TrueRobot.from_params({}).tip_in_base(straight)
    assert np.allclose(reference[:3, 3], [0.0, 0.0, 0.085])
    longer = TrueRobot.from_params({'actuation.rest_length': [0.09, 0.09, 0.09]})
    assert np.allclose(longer.tip_in_base(straight)[:3, 3], [0.0, 0.0, 0.09])
    assert np.allclose(longer.cable_lengths(straight), 0.09)
    bent = [0.3, 0.0, 0.0]
    for changed in ({'robot.cable_offset': [0.03]}, {'actuation.spool_radius': [0.02] * 3},
                    {'actuation.zero_angle': [0.1, 0.0, 0.0]},
                    {'actuation.winding_sign': [-1.0, 1.0, 1.0]}):
        other = TrueRobot.from_params(changed).tip_in_base(bent)
        assert not np.allclose(other, TrueRobot.from_params({}).tip_in_base(bent)), changed


def test_the_twin_file_is_the_configured_robot_made_wrong_on_purpose():
    own = load_params(TWIN, 'tracker_sim_node')
    configured = load_params(DEFAULT_PARAMS, 'cdsm')
    assert set(own) == {f'robot.{n}' for n in ROBOT_PARAMS} | \
        {f'actuation.{n}' for n in SPOOL_PARAMS} | set(TRACKER)
    assert differences(own, configured) == {
        'robot.cable_offset [%]': [5.0], 'actuation.rest_length [%]': [5.0, 5.0, 5.0],
        'actuation.spool_radius [%]': [5.0, -5.0, 5.0],
        'actuation.zero_angle [deg]': [3.0, -2.0, 4.0]}
    # Each robot/actuation line says the configured value: check the comment against it.
    said = {}
    for line in TWIN.read_text().splitlines():
        match = re.match(r'\s+(\w+): .*# .*configured: (\[[^\]]*\]|\d+)', line)
        if match:
            said[next(n for n in configured if n.endswith('.' + match.group(1)))] = \
                yaml.safe_load(match.group(2))
    assert len(said) == 5, said
    assert said == {name: pytest.approx(configured[name]) for name in said}
    settings_ = TrackerSettings.from_params(own)
    assert (settings_.rate, settings_.latency, settings_.topic, settings_.frame_id) == \
        (100.0, 0.01, 'tip_measured', 'tracker')
    # The twin file is for tracker_sim_node alone: the suite's nodes do not see it.
    with pytest.raises(ValueError, match="no entry for node 'actuator_node'"):
        load_params(TWIN, 'actuator_node')


def test_the_default_tracker_is_the_spec_and_sees_the_base_frame():
    settings_ = TrackerSettings.from_params({})
    assert settings_.rate == TRACKER['tracker.rate'].default == 100.0
    assert settings_.latency == 0.01 and settings_.position_noise == 0.0002
    assert np.array_equal(settings_.base_to_tracker, np.eye(4))
    assert settings_.period == pytest.approx(0.01)


@pytest.mark.parametrize('params, message', [
    ({'tracker.rate': 0.0}, r'tracker\.rate = 0\.0 is not allowed: it must be finite and in '
                            r'\[0\.1, 1000\] Hz'),
    ({'tracker.rate': 100}, r'tracker\.rate = 100 has the wrong type: it must be a double'),
    ({'tracker.latency': -0.1}, r'tracker\.latency = -0\.1 is not allowed'),
    ({'tracker.position_noise': math.nan}, r'tracker\.position_noise = nan is not allowed'),
    ({'tracker.seed': True}, r'tracker\.seed = True has the wrong type: it must be an integer'),
    ({'tracker.topic': ''}, r'tracker\.topic is empty'),
    ({'tracker.frame_id': '  '}, r'tracker\.frame_id is empty'),
    ({'tracker.base_to_tracker': [0.0, 0.0, 0.0, 1.0]},
     r'tracker\.base_to_tracker = \[0\.0, 0\.0, 0\.0, 1\.0\] is not allowed: seven finite'),
    ({'tracker.base_to_tracker': [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5]},
     r'the quaternion \[0\.0, 0\.0, 0\.0, 0\.5\] has norm 0\.5'),
    ({'tracker.base_to_tracker': [math.inf, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]}, r'seven finite'),
])
def test_bad_tracker_settings_are_refused_by_name(params, message):
    with pytest.raises(ValueError, match=message):
        TrackerSettings.from_params(params)


@pytest.mark.parametrize('params, message', [
    ({'actuation.motor_names': ['a', 'b']}, r'2 motor\(s\) \[.a., .b.\] \(actuation\.'
                                            r'motor_names\) but 3 cable\(s\)'),
    ({'actuation.spool_radius': [0.01, -0.01, 0.01]},
     r'the true robot: actuation\.spool_radius must be > 0 m'),
    ({'actuation.rest_length': [0.085, 0.085]},
     r'the true robot: actuation\.rest_length = \[0\.085, 0\.085\] is not allowed: one '
     r'value per motor \(3, actuation\.motor_names\)'),
    ({'robot.cable_offset': [0.0]}, r'cable_offset'),
    ({'robot.section_count': 2}, r'one motor per cable|cable_offset'),
    ({'actuation.motor_names': 'motor_1'}, r'actuation\.motor_names = .motor_1. is not '),
])
def test_a_true_robot_the_model_or_the_spools_refuse_is_refused(params, message):
    with pytest.raises(ValueError, match=message):
        TrueRobot.from_params(params)


def test_angles_the_true_model_refuses_raise():
    twin = TrueRobot.from_params({})
    with pytest.raises(ValueError):
        twin.tip_from_motor_angles([0.0, math.nan, 0.0])
    with pytest.raises(ValueError):
        twin.tip_from_motor_angles([0.0, 0.0])


def test_the_noise_has_its_standard_deviations_and_its_seed():
    tip = TrueRobot.from_params({}).tip_from_motor_angles([0.4, -0.2, 0.1])
    noise = TrackerNoise(0.0002, 0.001, seed=7)
    samples = np.array([noise.apply(tip) for _ in range(20000)])
    offsets = samples[:, :3, 3] - tip[:3, 3]
    # 20000 seeded draws: the sample standard deviation is within 3 % of sigma.
    np.testing.assert_allclose(offsets.std(axis=0), 0.0002, rtol=0.03)
    np.testing.assert_allclose(offsets.mean(axis=0), 0.0, atol=0.0002 * 0.03)
    rotvecs = Rotation.from_matrix(samples[:, :3, :3] @ tip[:3, :3].T).as_rotvec()
    np.testing.assert_allclose(rotvecs.std(axis=0), 0.001, rtol=0.03)
    assert np.allclose(np.linalg.det(samples[:, :3, :3]), 1.0)
    again = TrackerNoise(0.0002, 0.001, seed=7)
    assert np.array_equal(again.apply(tip), samples[0])
    assert not np.array_equal(TrackerNoise(0.0002, 0.001, seed=8).apply(tip), samples[0])
    with pytest.raises(ValueError, match='position_sigma = -1.0 is not allowed'):
        TrackerNoise(-1.0, 0.0, 0)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-4.0, 4.0), min_size=3, max_size=3))
def test_rotation_vectors_are_the_rotations_they_name(rotvec):
    np.testing.assert_allclose(rotation_from_vector(rotvec),
                               Rotation.from_rotvec(rotvec).as_matrix(), atol=1e-12)


def test_a_zero_rotation_vector_is_exactly_the_identity():
    assert np.array_equal(rotation_from_vector([0.0, 0.0, 0.0]), np.eye(3))
    tiny = rotation_from_vector([1e-12, 0.0, 0.0])
    assert tiny[2, 1] == pytest.approx(1e-12, rel=1e-9)


def test_the_latency_queue_hands_out_what_was_true_latency_ago():
    ms = 1_000_000
    queue = LatencyQueue(0.010)
    assert queue.due(100 * ms) is None                   # nothing yet
    queue.push(100 * ms, 'a')
    assert queue.due(105 * ms) is None                   # true from 100 ms, not yet 10 ms ago
    assert queue.due(110 * ms) == (100 * ms, 'a')
    queue.push(112 * ms, 'b')
    assert queue.due(115 * ms) == (105 * ms, 'a')        # b became true after 105 ms
    assert queue.due(122 * ms) == (112 * ms, 'b')
    assert queue.due(130 * ms) == (120 * ms, 'b') and len(queue) == 1
    queue.push(50 * ms, 'c')                              # the clock went back: a new start
    assert len(queue) == 1 and queue.due(60 * ms) == (50 * ms, 'c')
    assert LatencyQueue(0.0).due(0) is None
    zero = LatencyQueue(0.0)
    zero.push(5, 'x')
    assert zero.due(5) == (5, 'x')
    with pytest.raises(ValueError, match='latency = -1 s is not allowed'):
        LatencyQueue(-1)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(0, 10 ** 9), min_size=1, max_size=30),
       st.lists(st.integers(0, 2 * 10 ** 9), min_size=1, max_size=30),
       st.floats(0.0, 0.5))
def test_the_latency_queue_is_the_latest_value_true_at_now_minus_latency(pushes, asks, latency):
    """Against the definition: the latest push at or before ``now - latency``."""
    pushes, asks = sorted(pushes), sorted(asks)
    queue = LatencyQueue(latency)
    for i, t in enumerate(pushes):
        queue.push(t, i)
    for now in asks:
        t = now - queue.latency_ns
        before = [i for i, p in enumerate(pushes) if p <= t]
        want = None if not before or t < 0 else (t, before[-1])
        assert queue.due(now) == want


def test_a_late_value_is_not_handed_out_with_a_time_it_was_not_known_for():
    """known_within: a value older than that comes once, with its own time, in order."""
    ms = 1_000_000
    queue = LatencyQueue(0.010, known_within=0.050, still_after=1.0)
    queue.push(100 * ms, 'a')
    assert queue.due(150 * ms) == (140 * ms, 'a')        # 40 ms old: known
    assert queue.due(170 * ms) is None                   # 60 ms: a went out at 140 already
    queue.push(130 * ms, 'b')                             # ... what came since was late
    assert queue.due(175 * ms) == (165 * ms, 'b')        # 35 ms old: known
    queue.push(180 * ms, 'c')                             # late too: 70 ms old at 250 ms
    assert queue.due(260 * ms) == (180 * ms, 'c')        # with its own time
    assert queue.due(265 * ms) is None                   # once
    queue.push(300 * ms, 'd')
    assert queue.due(305 * ms) == (295 * ms, 'c')        # d came after 295: c is final
    assert queue.due(1200 * ms) == (300 * ms, 'd')       # 890 ms old: its own time, once
    assert queue.due(1205 * ms) is None
    assert queue.due(1311 * ms) == (1301 * ms, 'd')      # 1.001 s: d is taken to hold on
    assert queue.due(1321 * ms) == (1311 * ms, 'd')
    queue.push(50 * ms, 'e')                              # the clock went back: a new start
    assert queue.due(60 * ms) == (50 * ms, 'e')
    for bad in (0.0, -0.01, 2.0, math.nan):
        with pytest.raises(ValueError, match='known_within = .* is not allowed'):
            LatencyQueue(0.0, known_within=bad, still_after=1.0)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.integers(0, 300 * 10 ** 6)), min_size=1,
                max_size=40), st.floats(0.0, 0.1))
def test_with_known_within_each_time_handed_out_shows_the_value_true_then(ops, latency):
    """Pushes and asks interleaved (each in time order): times in order, values true then."""
    queue = LatencyQueue(latency, known_within=0.05, still_after=1.0)
    pushed, push_t, ask_t, last = [], 0, 0, -1
    for is_push, step in ops:
        if is_push:
            push_t += step
            queue.push(push_t, len(pushed))
            pushed.append(push_t)
            continue
        ask_t += step
        got = queue.due(ask_t)
        if got is None:
            continue
        t, value = got
        assert last <= t <= ask_t - queue.latency_ns
        assert value == max(i for i, p in enumerate(pushed) if p <= t)
        last = t


def test_differences_name_the_parameters_that_differ():
    assert differences({}, {}) == {}
    assert differences({'robot.cable_offset': [0.022]}, {}) == {'robot.cable_offset [%]': [10.0]}
    got = differences({'actuation.zero_angle': [math.radians(2), 0.0, 0.0]}, {})
    assert got == {'actuation.zero_angle [deg]': [2.0, 0.0, 0.0]}
    # Other lengths (another robot) are not compared.
    assert differences({'actuation.rest_length': [0.09] * 6}, {}) == {}
    assert ROBOT['robot.cable_offset'].unit == ACTUATION['actuation.rest_length'].unit == 'm'
