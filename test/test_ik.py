"""Inverse kinematics: closed form, reachable targets from any start, misses named, bad input."""

import numpy as np
from numpy.testing import assert_allclose
import pytest

from cdsm_ros.kinematics import ik
from cdsm_ros.kinematics.cables import CableGeometry, configuration_from_lengths
from cdsm_ros.kinematics.cables import lengths_from_configuration
from cdsm_ros.kinematics.jacobians import params_from_lengths, tip_transform
from cdsm_ros.kinematics.pcc import Configuration
from cdsm_ros.kinematics.pcc import tip_transform as pcc_tip
from cdsm_ros.kinematics.rotations import matrix_to_quaternion

TOL = 1e-6


def box(n, half_width=0.01, section=0.08):
    straight = np.repeat(section * np.arange(1, n + 1), 3)
    return straight - half_width, straight + half_width


def check_round_trip(result, geometry, target, rotation=None):
    """Check that the returned lengths put the model's tip (pcc via cables) where reported."""
    assert result.reachable, result
    config = configuration_from_lengths(result.cable_lengths, geometry)
    tip = pcc_tip(config)
    assert_allclose(tip, result.tip, atol=1e-12)
    assert np.linalg.norm(tip[:3, 3] - target) <= TOL
    assert result.position_residual <= TOL
    if rotation is not None:
        error = tip[:3, :3] @ rotation.T
        angle = np.arccos(np.clip((np.trace(error) - 1) / 2, -1, 1))
        assert angle <= TOL * 1.01 and result.orientation_residual <= TOL
    else:
        assert np.isnan(result.orientation_residual)


@pytest.mark.parametrize('point', [(0.01, 0.02, 0.07), (0.0, 0.0, 0.08), (-0.03, 0.001, 0.06),
                                   (1e-9, 0.0, 0.08)])
def test_one_section_closed_form_is_exact(point):
    theta, phi, length = ik.single_section_arc(point)
    config = Configuration(np.array([theta / length]), np.array([phi]), np.array([length]))
    assert_allclose(pcc_tip(config)[:3, 3], point, atol=1e-17)
    result = ik.solve_arc_ik(point, 1, arc_length_bounds=(0.01, 0.2))
    assert result.method == 'closed form' and result.iterations == 0
    assert result.reachable and result.position_residual < 1e-16
    assert_allclose(result.configuration.arc_length, [length])


def test_one_section_cable_closed_form_lands_in_the_box():
    geometry = CableGeometry.paper()
    lower, upper = box(1)
    q = np.array([0.085, 0.078, 0.081])
    target = pcc_tip(configuration_from_lengths(q, geometry))[:3, 3]
    result = ik.solve_cable_ik(geometry, target, lower, upper)
    assert result.method == 'closed form'
    assert_allclose(result.cable_lengths, q, atol=1e-13)
    check_round_trip(result, geometry, target)


@pytest.mark.parametrize('n', [1, 2, 3])
def test_reachable_pose_targets_from_random_and_perturbed_starts(n):
    geometry = CableGeometry.uniform(n)
    lower, upper = box(n)
    rng = np.random.default_rng(n)
    for _ in range(15):
        q = rng.uniform(lower, upper)
        target = tip_transform(params_from_lengths(q, geometry))
        for start in (rng.uniform(lower, upper), q + rng.normal(0, 1e-3, q.size), None):
            result = ik.solve_cable_ik(geometry, target, lower, upper, start_lengths=start)
            check_round_trip(result, geometry, target[:3, 3], target[:3, :3])
            assert np.all(result.cable_lengths >= lower) and np.all(result.cable_lengths <= upper)


@pytest.mark.parametrize('n', [2, 3])
def test_reachable_position_targets_stay_near_the_start(n):
    geometry = CableGeometry.uniform(n)
    lower, upper = box(n)
    rng = np.random.default_rng(10 + n)
    for _ in range(15):
        q = rng.uniform(lower, upper)
        target = tip_transform(params_from_lengths(q, geometry))[:3, 3]
        start = rng.uniform(lower, upper)
        result = ik.solve_cable_ik(geometry, target, lower, upper, start_lengths=start)
        check_round_trip(result, geometry, target)
        # Redundant: the target's own lengths are one solution; the solver's is no farther
        # from the start than a few times the box (it does not wander).
        assert np.linalg.norm(result.cable_lengths - start) < 3 * np.linalg.norm(upper - lower)


def test_quaternion_and_transform_targets_agree():
    geometry = CableGeometry.uniform(2)
    lower, upper = box(2)
    q = np.array([0.075, 0.085, 0.08, 0.165, 0.155, 0.16])
    target = tip_transform(params_from_lengths(q, geometry))
    by_matrix = ik.solve_cable_ik(geometry, target, lower, upper)
    by_quaternion = ik.solve_cable_ik(geometry, target[:3, 3], lower, upper,
                                      orientation=matrix_to_quaternion(target[:3, :3]))
    for result in (by_matrix, by_quaternion):
        check_round_trip(result, geometry, target[:3, 3], target[:3, :3])
    # A square problem (6 equations, 6 lengths) from the same start: the same solution.
    assert_allclose(by_matrix.cable_lengths, by_quaternion.cable_lengths, atol=1e-6)


@pytest.mark.parametrize('n', [1, 2, 3])
def test_arc_ik_reaches_random_poses_and_positions(n):
    rng = np.random.default_rng(20 + n)
    for _ in range(10):
        theta, phi = rng.uniform(0, 1.2, n), rng.uniform(-np.pi, np.pi, n)
        length = rng.uniform(0.06, 0.1, n)
        config = Configuration(theta / length, phi, length)
        target = pcc_tip(config)
        start = Configuration(rng.uniform(0, 10, n), rng.uniform(-3, 3, n), np.full(n, 0.08))
        pose = ik.solve_arc_ik(target, n, arc_length_bounds=(0.06, 0.1), bend_limit=1.5,
                               start=start)
        assert pose.reachable, pose
        assert_allclose(pcc_tip(pose.configuration), pose.tip, atol=1e-13)
        assert pose.position_residual <= TOL and pose.orientation_residual <= TOL
        assert np.all(pose.configuration.bend_angle <= 1.5 + 1e-12)
        fixed = ik.solve_arc_ik(target[:3, 3], n, arc_length=length, start=start)
        assert fixed.reachable and fixed.position_residual <= TOL
        assert_allclose(fixed.configuration.arc_length, length, rtol=1e-15)
        assert fixed.cable_lengths is None


def test_unreachable_cable_target_reports_the_nearest_tip_and_the_bound():
    geometry = CableGeometry.paper()
    lower, upper = np.full(3, 0.07), np.full(3, 0.09)
    result = ik.solve_cable_ik(geometry, [0.0, 0.0, 0.2], lower, upper)
    assert not result.reachable
    assert_allclose(result.cable_lengths, upper)        # straight and longest is nearest
    assert_allclose(result.tip[:3, 3], [0.0, 0.0, 0.09], atol=1e-12)
    assert_allclose(result.distance, 0.11, rtol=1e-9)
    assert 'cable 1 (section 1) at its upper bound 0.0900 m' in result.limit
    assert_allclose(pcc_tip(configuration_from_lengths(result.cable_lengths, geometry)),
                    result.tip, atol=1e-13)


def test_unreachable_bend_names_the_cables_at_their_bounds():
    geometry = CableGeometry.uniform(2)
    lower, upper = box(2)
    result = ik.solve_cable_ik(geometry, [0.08, 0.0, 0.1], lower, upper, max_restarts=2)
    assert not result.reachable and result.distance > 0.01
    assert 'bound' in result.limit and 'cable' in result.limit
    assert np.all(result.cable_lengths >= lower - 1e-15)
    assert np.all(result.cable_lengths <= upper + 1e-15)


def test_unreachable_arc_targets_name_the_arc_length_and_bend_limits():
    fixed = ik.solve_arc_ik([0.01, 0.02, 0.07], 1, arc_length=0.08)
    assert not fixed.reachable and fixed.distance > 1e-3
    assert fixed.limit == 'arc length of section 1 (fixed at 0.0800 m)'
    bend = ik.solve_arc_ik([0.05, 0.0, 0.05], 1, arc_length_bounds=(0.05, 0.1), bend_limit=0.5)
    assert not bend.reachable and 'bend angle limit of section 1 (0.5000 rad)' in bend.limit
    assert_allclose(bend.configuration.bend_angle, [0.5], rtol=1e-9)
    short = ik.solve_arc_ik([0.0, 0.0, 0.3], 2, arc_length_bounds=(0.05, 0.1))
    assert not short.reachable
    assert 'section 1 at its upper bound 0.1000 m' in short.limit
    assert 'section 2 at its upper bound 0.1000 m' in short.limit
    assert_allclose(short.distance, 0.1, rtol=1e-6)


def test_start_outside_the_box_is_clipped_and_the_curvature_rule_holds():
    geometry = CableGeometry.paper()
    lower, upper = np.full(3, 0.02), np.full(3, 0.2)
    q = np.array([0.05, 0.12, 0.09])
    target = pcc_tip(configuration_from_lengths(q, geometry))
    result = ik.solve_cable_ik(geometry, target, lower, upper,
                               start_lengths=[0.5, 0.01, 0.1])
    check_round_trip(result, geometry, target[:3, 3], target[:3, :3])
    # Far outside the reach the curvature rule (kappa d <= 0.99) keeps the robot real.
    far = ik.solve_cable_ik(geometry, [0.0, 0.08, -0.05], lower, upper, max_restarts=3)
    config = configuration_from_lengths(far.cable_lengths, geometry)
    assert config.curvature[0] * 0.02 <= 0.99 + 1e-9


def test_batch_equals_single_solves_and_follow_chains_starts():
    geometry = CableGeometry.uniform(2)
    lower, upper = box(2)
    rng = np.random.default_rng(5)
    qs = rng.uniform(lower, upper, (4, 6))
    targets = tip_transform(params_from_lengths(qs, geometry))
    batch = ik.solve_cable_ik_batch(geometry, targets, lower, upper)
    for result, target in zip(batch, targets):
        single = ik.solve_cable_ik(geometry, target, lower, upper)
        assert_allclose(result.cable_lengths, single.cable_lengths, atol=1e-15)
        check_round_trip(result, geometry, target[:3, 3], target[:3, :3])
    path = ik.solve_cable_ik_batch(geometry, targets[:, :3, 3], lower, upper, follow=True)
    assert all(r.reachable for r in path)
    second = ik.solve_cable_ik(geometry, targets[1, :3, 3], lower, upper,
                               start_lengths=path[0].cable_lengths)
    assert_allclose(path[1].cable_lengths, second.cable_lengths, atol=1e-15)


def test_lengths_from_configuration_of_a_solution_are_the_solution():
    geometry = CableGeometry.uniform(3)
    lower, upper = box(3)
    q = np.random.default_rng(9).uniform(lower, upper)
    target = tip_transform(params_from_lengths(q, geometry))
    result = ik.solve_cable_ik(geometry, target, lower, upper)
    assert_allclose(lengths_from_configuration(result.configuration, geometry),
                    result.cable_lengths, atol=1e-14)


@pytest.mark.parametrize('call, message', [
    (lambda g, lo, hi: ik.solve_cable_ik(g, [np.nan, 0, 0.08], lo, hi), 'must be finite'),
    (lambda g, lo, hi: ik.solve_cable_ik(g, [0, 0.08], lo, hi), r'shape \(3,\)'),
    (lambda g, lo, hi: ik.solve_cable_ik(g, [0, 0, 0.08], lo[:2], hi), 'lower must have 3'),
    (lambda g, lo, hi: ik.solve_cable_ik(g, [0, 0, 0.08], hi, lo), 'box of cable 1 is empty'),
    (lambda g, lo, hi: ik.solve_cable_ik(g, [0, 0, 0.08], lo * 0, hi), 'finite and > 0'),
    (lambda g, lo, hi: ik.solve_cable_ik(g, [0, 0, 0.08], lo, hi, orientation=np.ones((3, 3))),
     'not a rotation'),
    (lambda g, lo, hi: ik.solve_cable_ik(g, [0, 0, 0.08], lo, hi, orientation=[0, 0, 0, 0]),
     'zero norm'),
    (lambda g, lo, hi: ik.solve_cable_ik(g, [0, 0, 0.08], lo, hi, start_lengths=[0.08] * 2),
     'start_lengths must have shape'),
    (lambda g, lo, hi: ik.solve_cable_ik(g, [0, 0, 0.08], lo, hi, kappa_d_max=1.0),
     'kappa_d_max'),
    (lambda g, lo, hi: ik.solve_cable_ik(g, np.eye(4), lo, hi, orientation=np.eye(3)),
     'do not also give'),
    (lambda g, lo, hi: ik.solve_cable_ik(g, [0, 0, 0.08], lo, hi, position_tolerance=0),
     'position_tolerance'),
    (lambda g, lo, hi: ik.solve_arc_ik([0, 0, 0.08], 2), 'exactly one of'),
    (lambda g, lo, hi: ik.solve_arc_ik([0, 0, 0.08], 2, arc_length=[0.1, -1]), 'arc_length'),
    (lambda g, lo, hi: ik.solve_arc_ik([0, 0, 0.08], 1, arc_length_bounds=(0.1, 0.05)),
     'empty'),
    (lambda g, lo, hi: ik.solve_arc_ik([0, 0, 0.08], 0, arc_length=0.1), 'n_sections'),
    (lambda g, lo, hi: ik.solve_arc_ik([0, 0, 0.08], 1, arc_length=0.1, bend_limit=np.nan),
     'bend_limit'),
    (lambda g, lo, hi: ik.solve_cable_ik_batch(g, np.zeros((2, 3)), lo, hi,
                                               orientations=np.zeros((3, 4))),
     'one entry per target'),
])
def test_bad_input_is_refused_with_the_value_named(call, message):
    geometry = CableGeometry.paper()
    with pytest.raises(ValueError, match=message):
        call(geometry, np.full(3, 0.07), np.full(3, 0.09))


def test_a_box_without_any_real_robot_is_refused():
    geometry = CableGeometry.uniform(2)
    lower = np.r_[np.full(3, 0.08), np.full(3, 0.05)]     # section 2 shorter than section 1
    with pytest.raises(ValueError, match='no straight robot fits'):
        ik.solve_cable_ik(geometry, [0, 0, 0.1], lower, lower + 0.01)
