"""The tip motion planner and the closed-loop correction, without ROS."""

import numpy as np
import pytest

from cdsm_ros.actuation.config import ActuationConfig
from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.tip_motion import CABLE_SPACE, limit_step, MotionLimits, plan_tip_motion
from cdsm_ros.tip_motion import STRAIGHT, TipCorrection, Unreachable

MODEL = RobotModel.from_params({})
SPOOL = ActuationConfig.from_params({}).spool
REST = SPOOL.rest_length.copy()                 # straight, 85 mm


def limits(rate=50.0, speed=0.05, velocity=20.0):
    return MotionLimits.of(SPOOL, velocity, rate, speed)


def tip(q):
    return MODEL.forward(q, backbone=False).tip[..., :3, 3]


def run(motion, most=10000):
    commands = [motion.command]
    while not motion.done and len(commands) < most:
        commands.append(motion.step())
    assert motion.done
    return np.array(commands)


@pytest.mark.parametrize('speed, velocity', [(0.05, 20.0), (0.01, 20.0), (0.5, 2.0)])
def test_a_straight_path_keeps_both_speed_limits_and_ends_on_the_target(speed, velocity):
    lim = limits(speed=speed, velocity=velocity)
    target = np.array([0.02, 0.0, 0.08])
    motion = plan_tip_motion(MODEL, SPOOL, lim, REST, target)
    assert motion.mode == STRAIGHT and not motion.fallback
    q = run(motion)
    p = tip(q)
    assert np.linalg.norm(p[-1] - target) < 1e-9
    assert np.all(np.abs(np.diff(q, axis=0)) <= lim.max_step * (1 + 1e-9))
    step = np.linalg.norm(np.diff(p, axis=0), axis=1)
    assert step.max() <= speed * lim.period * (1 + 1e-6)
    # On the segment, and in order along it.
    a, d = p[0], (target - p[0]) / np.linalg.norm(target - p[0])
    assert np.linalg.norm(np.cross(p - a, d), axis=1).max() < 1e-9
    assert np.all(np.diff((p - a) @ d) > 0)
    # As fast as the binding limit allows: the period count is that of the slower limit.
    cable_time = np.max(np.abs(q[-1] - q[0]) / lim.cable_speed)     # a lower bound
    time = (len(q) - 1) * lim.period
    assert time >= max(np.linalg.norm(target - a) / speed, cable_time) - lim.period
    if velocity == 20.0:        # the tip speed binds: a straight line at that speed
        assert time <= np.linalg.norm(target - a) / speed + lim.period


def test_the_path_starts_from_the_start_lengths():
    start = np.array([0.09, 0.07, 0.085])
    motion = plan_tip_motion(MODEL, SPOOL, limits(), start, [0.0, 0.0, 0.084])
    np.testing.assert_array_equal(motion.command, start)
    np.testing.assert_allclose(motion.start_position, tip(start), atol=1e-15)
    first = motion.step()
    assert np.all(np.abs(first - start) <= limits().max_step + 1e-15)


def test_an_unreachable_target_is_refused_with_the_nearest_reachable_tip():
    with pytest.raises(Unreachable) as info:
        plan_tip_motion(MODEL, SPOOL, limits(), REST, [0.2, 0.0, 0.08])
    exc = info.value
    assert '(200.00, 0.00, 80.00) mm' in str(exc) and 'nearest reachable tip' in str(exc)
    nearest = exc.nearest
    assert np.linalg.norm(nearest - [0.2, 0.0, 0.08]) > 0.1
    # The nearest tip is a tip the robot has (inside the box).
    lo, hi = SPOOL.length_range()
    q = exc.solution.cable_lengths
    assert np.all(q >= lo - 1e-12) and np.all(q <= hi + 1e-12)
    np.testing.assert_allclose(tip(q), nearest, atol=1e-12)


@pytest.mark.parametrize('bad', [[np.nan, 0.0, 0.08], [0.0, 0.08]])
def test_bad_targets_are_refused_with_the_value(bad):
    with pytest.raises(ValueError, match='tip target'):
        plan_tip_motion(MODEL, SPOOL, limits(), REST, bad)


def test_bad_limits_are_refused():
    with pytest.raises(ValueError, match='speed limit'):
        limits(speed=0.0)
    with pytest.raises(ValueError, match='control rate'):
        limits(rate=-1.0)


def _leaving_pair():
    """Find a start and a reachable target whose straight segment leaves the workspace."""
    lo, hi = SPOOL.length_range()
    rng = np.random.default_rng(1)
    for _ in range(500):
        qa, qb = rng.uniform(lo, hi), rng.uniform(lo, hi)
        motion = plan_tip_motion(MODEL, SPOOL, limits(), qa, tip(qb))
        if motion.mode == CABLE_SPACE:
            return qa, tip(qb), motion
    raise AssertionError('no such pair found')


def test_a_straight_path_out_of_the_workspace_falls_back_to_cable_space():
    start, target, motion = _leaving_pair()
    assert 'leaves the workspace' in motion.fallback
    lim = motion.limits
    q = run(motion)
    lo, hi = SPOOL.length_range()
    assert np.all(q >= lo - 1e-12) and np.all(q <= hi + 1e-12)
    p = tip(q)                                  # every command is a robot (no ValueError)
    assert np.linalg.norm(p[-1] - target) < 1e-6
    assert np.all(np.abs(np.diff(q, axis=0)) <= lim.max_step * (1 + 1e-9))
    assert np.linalg.norm(np.diff(p, axis=0), axis=1).max() <= \
        lim.speed_limit * lim.period * (1 + 1e-6)
    # A straight line in cable space.
    d = (q[-1] - q[0]) / np.linalg.norm(q[-1] - q[0])
    assert np.linalg.norm(np.cross(q - q[0], d), axis=1).max() < 1e-12


def test_limit_step_clips_to_the_cable_speed_and_the_box():
    lim = limits()
    lo, hi = SPOOL.length_range()
    out = limit_step(REST, REST + 1.0, lim, SPOOL)
    np.testing.assert_allclose(out, REST + lim.max_step)
    out = limit_step(hi - 1e-4, hi + 1.0, lim, SPOOL)
    np.testing.assert_array_equal(out, hi)


def _closed_loop(true_model, gain, steps, lag=0.5, noise=0.0, seed=0):
    """Run the planner and the correction on a robot that is not the model.

    The drives follow the command with a first-order lag per period; the tracker measures
    the true tip each period (with Gaussian noise). Returns the distances to the target.
    """
    lim = limits()
    target = np.array([0.02, 0.0, 0.08])
    motion = plan_tip_motion(MODEL, SPOOL, lim, REST, target)
    correction = TipCorrection(MODEL, gain, 0.5)
    rng = np.random.default_rng(seed)
    robot, command = REST.copy(), REST.copy()
    errors, commands = [], []
    for _ in range(steps):
        q_model = motion.step()
        measured = true_model.forward(robot, backbone=False).tip[:3, 3]
        errors.append(np.linalg.norm(target - measured))
        measured = measured + rng.normal(0.0, noise, 3)
        correction.update(q_model, tip(q_model), measured, lim.period)
        command = limit_step(command, q_model + correction.offset, lim, SPOOL)
        commands.append(command)
        robot = robot + lag * (command - robot)
    return np.array(errors), np.array(commands), lim


def test_the_correction_removes_a_model_mismatch():
    true = RobotModel.from_params({'robot.cable_offset': [0.021]})      # 5 % off
    open_loop, _, _ = _closed_loop(true, 0.0, 150)
    assert open_loop[-1] > 5e-4                  # the mismatch: about a millimetre
    closed, commands, lim = _closed_loop(true, 5.0, 150)
    assert closed[-1] < 1e-6                     # integral action: no steady error
    assert np.all(np.abs(np.diff(commands, axis=0)) <= lim.max_step * (1 + 1e-9))


def test_the_correction_with_a_noisy_tracker_stays_near_the_target():
    true = RobotModel.from_params({'robot.cable_offset': [0.021]})
    closed, _, _ = _closed_loop(true, 5.0, 300, noise=2e-4)
    assert np.median(closed[-100:]) < 1e-4       # 0.2 mm noise, averaged by the integral


def test_a_zero_gain_corrects_nothing():
    c = TipCorrection(MODEL, 0.0, 0.5)
    c.update(REST, [0.0, 0.0, 0.085], [0.001, 0.0, 0.085], 0.02)
    np.testing.assert_array_equal(c.offset, 0.0)
    with pytest.raises(ValueError, match='gain'):
        TipCorrection(MODEL, -1.0, 0.5)


def test_the_correction_does_not_wind_up_against_the_cable_box():
    # A measured tip that stays 5 mm off (a limit holds the true tip): without the box the
    # offset grows for ever; with it, the corrected command stops at the box.
    lo, hi = SPOOL.length_range()
    free, boxed = TipCorrection(MODEL, 5.0, 0.5), TipCorrection(MODEL, 5.0, 0.5)
    for _ in range(2000):
        free.update(REST, [0.02, 0.0, 0.08], [0.025, 0.0, 0.08], 0.02)
        boxed.update(REST, [0.02, 0.0, 0.08], [0.025, 0.0, 0.08], 0.02, (lo, hi))
    assert np.max(np.abs(free.offset)) > 0.05
    assert np.all(REST + boxed.offset >= lo - 1e-15) and np.all(REST + boxed.offset <= hi + 1e-15)
    assert np.max(np.abs(boxed.offset)) <= np.max(hi - lo)
