"""Tip targets for the robot as built: cable lengths and motor angles inside the limits."""

import numpy as np
import pytest

from cdsm_ros.actuation.config import ActuationConfig
from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.tip_ik import solve_tip

MODEL = RobotModel.from_params({})
SPOOL = ActuationConfig.from_params({}).spool


def test_a_reachable_tip_gives_lengths_and_angles_whose_forward_model_is_the_target():
    target = MODEL.forward([0.080, 0.085, 0.090], backbone=False).tip[:3, 3]
    solution = solve_tip(MODEL, SPOOL, target)
    assert solution.reachable and solution.limit == ''
    np.testing.assert_allclose(MODEL.forward(solution.cable_lengths).tip[:3, 3], target,
                               atol=1e-6)
    np.testing.assert_allclose(SPOOL.angles_to_lengths(solution.motor_angles),
                               solution.cable_lengths, atol=1e-12)
    summary = solution.summary(scale=1000.0)
    assert summary['reachable'] and summary['residual']['orientation'] is None
    np.testing.assert_allclose(summary['tip']['position'], target * 1000.0, atol=1e-3)


def test_the_paper_tip_of_the_readme_is_reached():
    solution = solve_tip(MODEL, SPOOL, [0.02, 0.0, 0.08])
    assert solution.reachable, solution.limit
    lo, hi = SPOOL.length_range()
    assert np.all(solution.cable_lengths >= lo - 1e-12)
    assert np.all(solution.cable_lengths <= hi + 1e-12)


def test_an_unreachable_tip_names_the_cable_and_its_motor():
    solution = solve_tip(MODEL, SPOOL, [0.2, 0.0, 0.05])
    assert not solution.reachable
    assert solution.result.distance > 0.05
    assert 'cable' in solution.limit and 'motor_' in solution.limit, solution.limit
    lo, hi = SPOOL.length_range()
    assert np.all(solution.cable_lengths >= lo - 1e-12)
    assert np.all(solution.cable_lengths <= hi + 1e-12)
    # The binding cables come as indices (not parsed from the sentence): each is at a bound,
    # named in the sentence with its motor and that motor's angle.
    bound = solution.result.bound
    assert bound
    for i in bound:
        length = solution.cable_lengths[i]
        assert min(abs(length - lo[i]), abs(length - hi[i])) < 1e-9
        assert f'cable {i + 1} ' in solution.limit
        assert f'motor_{i + 1} at {solution.motor_angles[i]:.4f} rad' in solution.limit
    angle_lo, angle_hi = SPOOL.angle_range()
    assert np.all((solution.motor_angles >= angle_lo) & (solution.motor_angles <= angle_hi))


def test_bad_targets_are_refused_with_the_value():
    with pytest.raises(ValueError, match='nan|NaN|finite'):
        solve_tip(MODEL, SPOOL, [float('nan'), 0.0, 0.08])
    two = RobotModel.from_params({'robot.section_count': 2, 'robot.cable_offset': [0.02, 0.02],
                                  'robot.cable_angles': [1.57, 3.67, 5.76] * 2})
    with pytest.raises(ValueError, match='3 motors for 6 cables'):
        solve_tip(two, SPOOL, [0.0, 0.0, 0.1])
