"""Robot-specific mapping: paper equations, inverse round trips, coupling, errors."""

from hypothesis import assume, given, settings
from hypothesis import strategies as st
import numpy as np
from numpy.testing import assert_allclose
import pytest

from cdsm_ros.kinematics.cables import CableGeometry, configuration_from_lengths
from cdsm_ros.kinematics.cables import configuration_with_validity, geometry_from_params
from cdsm_ros.kinematics.cables import lengths_from_configuration
from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.kinematics.pcc import backbone_transforms, BLOCK, Configuration
from cdsm_ros.kinematics.pcc import section_transforms

D = 0.020


def paper_equations(l1, l2, l3, d):
    """Evaluate the paper's eqs. 4-6 as printed (atan2 for eq. 5).

    Eq. 6's radicand cancels for near-equal cables and rounding can make it negative: it is
    clamped at 0 here, otherwise the paper's form gives NaN.
    """
    length = (l1 + l2 + l3) / 3
    phi = np.arctan2(np.sqrt(3) * (l2 + l3 - 2 * l1), 3 * (l2 - l3))
    kappa = 2 * np.sqrt(max(l1 ** 2 + l2 ** 2 + l3 ** 2 - l1 * l2 - l1 * l3 - l2 * l3, 0)) / (
        d * (l1 + l2 + l3))
    return kappa, phi, length


cable = st.floats(0.06, 0.11)


@given(cable, cable, cable)
def test_three_cables_agree_with_paper_equations(l1, l2, l3):
    config, valid = configuration_with_validity([l1, l2, l3], CableGeometry.paper(D))
    assume(valid)
    kappa, phi, length = paper_equations(l1, l2, l3, D)
    assert_allclose(config.arc_length[0], length, rtol=1e-14)
    # Eq. 6 takes the square root of a cancelling sum: near equal cables it is only good to
    # about sqrt(eps) * L / (d L) (~1e-6 1/m); elsewhere the two agree to rounding.
    assert_allclose(config.curvature[0], kappa, rtol=1e-9,
                    atol=4 * np.sqrt(np.finfo(float).eps) / D)
    if kappa * length > 1e-5:      # phi: undefined when straight, ill-conditioned near it
        assert_allclose(np.cos(config.bending_plane[0] - phi), 1.0, atol=1e-12)


def test_phi_points_to_the_shortest_cable():
    g = CableGeometry.paper(D)
    for i, beta in enumerate(g.cable_angles[0]):
        q = np.full(3, 0.09)
        q[i] = 0.08
        assert_allclose(configuration_from_lengths(q, g).bending_plane[0],
                        np.angle(np.exp(1j * beta)), atol=1e-12)


def test_equal_cables_are_straight_with_phi_zero():
    config = configuration_from_lengths([0.085, 0.085, 0.085], CableGeometry.paper(D))
    assert config.curvature[0] == 0.0 or config.curvature[0] < 1e-13
    assert config.bending_plane[0] == 0.0
    assert_allclose(config.arc_length[0], 0.085)


def geometries():
    return st.integers(1, 4).flatmap(lambda n: st.tuples(
        st.lists(st.floats(0.005, 0.03), min_size=n, max_size=n),
        st.lists(st.floats(0, 2 * np.pi), min_size=n, max_size=n)).map(
            lambda t: CableGeometry(np.array(t[0]),
                                    np.array([np.array([0.5, 2.6, 4.7]) + a for a in t[1]]))))


@st.composite
def robot_and_config(draw):
    g = draw(geometries())
    n = g.n_sections
    d_max = np.maximum.accumulate(g.cable_offset[::-1])[::-1]
    frac = np.array(draw(st.lists(st.floats(0, 0.95), min_size=n, max_size=n)))
    phi = np.array(draw(st.lists(st.floats(-np.pi + 1e-6, np.pi), min_size=n, max_size=n)))
    arc = np.array(draw(st.lists(st.floats(0.02, 0.15), min_size=n, max_size=n)))
    return g, Configuration(frac / d_max, phi, arc)


@given(robot_and_config())
def test_forward_of_inverse_is_identity(pair):
    g, config = pair
    back = configuration_from_lengths(lengths_from_configuration(config, g), g)
    assert_allclose(back.arc_length, config.arc_length, rtol=1e-9)
    assert_allclose(back.curvature, config.curvature, rtol=1e-7, atol=1e-7)
    bent = config.bend_angle > 1e-6
    assert_allclose(np.cos(back.bending_plane - config.bending_plane)[bent], 1.0, atol=1e-9)
    assert_allclose(section_transforms(back), section_transforms(config), atol=1e-9)


@given(robot_and_config())
def test_inverse_of_forward_is_identity(pair):
    g, config = pair
    lengths = lengths_from_configuration(config, g)
    again = lengths_from_configuration(configuration_from_lengths(lengths, g), g)
    assert_allclose(again, lengths, rtol=1e-12, atol=1e-15)


def test_distal_cables_carry_the_proximal_pieces():
    g = CableGeometry.uniform(2, D)
    straight2 = Configuration(np.array([10.0, 0.0]), np.array([0.3, 0.0]),
                              np.array([0.08, 0.06]))
    q = lengths_from_configuration(straight2, g)
    # Section 2 straight: each of its cables is its piece in section 1 plus 60 mm.
    piece1 = 0.08 * (1 - 10.0 * D * np.cos(g.cable_angles[1] - 0.3))
    assert_allclose(q[3:], piece1 + 0.06, rtol=1e-12)
    # Section 1 straight, section 2 bent: section 1's cables do not see section 2.
    bent2 = Configuration(np.array([0.0, 12.0]), np.array([0.0, 1.0]), np.array([0.08, 0.06]))
    assert_allclose(lengths_from_configuration(bent2, g)[:3], 0.08, rtol=1e-12)


@settings(max_examples=50)
@given(st.floats(-1e-6, 1e-6), st.floats(-1e-6, 1e-6))
def test_pose_continuous_through_equal_cables(e1, e2):
    g = CableGeometry.paper(D)
    base = section_transforms(configuration_from_lengths([0.085] * 3, g))
    near = section_transforms(configuration_from_lengths([0.085 + e1, 0.085 + e2, 0.085], g))
    assert np.all(np.isfinite(near))
    # theta <= 2/(3d) * sum |e_i|: rotation entries move by <= theta, the tip by <= l theta.
    assert np.max(np.abs(near - base)) <= (abs(e1) + abs(e2)) / D + 1e-15


def test_millions_of_samples_in_one_call():
    rng = np.random.default_rng(0)
    q = rng.uniform(0.075, 0.095, (1000, 1000, 3))
    config, valid = configuration_with_validity(q, CableGeometry.paper(D))
    assert config.curvature.shape == (1000, 1000, 1) and valid.shape == (1000, 1000)
    assert valid.all()
    i = (123, 456)
    one = configuration_from_lengths(q[i], CableGeometry.paper(D))
    assert_allclose(config.curvature[i], one.curvature)


@pytest.mark.parametrize('lengths, match', [
    ([0.09, 0.07], r'expected 3 cable lengths .* got shape \(2,\)'),
    ([0.09, 0.07, 0.08, 0.08], r'expected 3 cable lengths'),
    (0.09, r'expected 3 cable lengths'),
    ([0.09, np.nan, 0.08], r'cable length L2 = nan m is not allowed: .*finite and > 0'),
    ([0.09, 0.07, np.inf], r'cable length L3 = inf m is not allowed'),
    ([0.0, 0.07, 0.08], r'cable length L1 = 0.0 m is not allowed'),
    ([0.09, -0.07, 0.08], r'cable length L2 = -0.07 m is not allowed'),
    ([0.25, 0.025, 0.025], r'\[0.25, 0.025, 0.025\] m are geometrically impossible: section 1 '
                           r'would have curvature 75 1/m: curvature \* cable offset = 1.5'),
])
def test_refused_lengths_name_the_value(lengths, match):
    with pytest.raises(ValueError, match=match):
        configuration_from_lengths(lengths, CableGeometry.paper(D))


def test_refused_batch_names_the_sample():
    q = np.full((4, 3), 0.09)
    q[2] = [0.25, 0.025, 0.025]
    with pytest.raises(ValueError, match=r'sample \(2,\), 1 of 4 impossible'):
        configuration_from_lengths(q, CableGeometry.paper(D))
    q[2] = 0.09
    q[3, 1] = -1.0
    with pytest.raises(ValueError, match=r'L2 = -1.0 m \(sample \(3,\)\)'):
        configuration_from_lengths(q, CableGeometry.paper(D))


def test_distal_section_of_negative_length_is_refused():
    g = CableGeometry.uniform(2, D)
    # Section 2's cables shorter than section 1's: section 2 would have negative length.
    with pytest.raises(ValueError, match=r'section 2 would have arc length -0.01 m'):
        configuration_from_lengths([0.08] * 3 + [0.07] * 3, g)


@pytest.mark.parametrize('config, match', [
    (Configuration(np.array([-1.0]), np.array([0.0]), np.array([0.1])),
     r'curvature of section 1 = -1.0 1/m is not allowed: must be >= 0'),
    (Configuration(np.array([1.0]), np.array([0.0]), np.array([0.0])),
     r'arc_length of section 1 = 0.0 m is not allowed: must be > 0'),
    (Configuration(np.array([60.0]), np.array([0.0]), np.array([0.1])),
     r'curvature of section 1 = 60.0 1/m is not allowed: curvature \* cable offset must be < 1'),
    (Configuration(np.array([np.nan]), np.array([0.0]), np.array([0.1])),
     r'curvature must be finite, got nan'),
    (Configuration(np.array([1.0, 2.0]), np.array([0.0, 0]), np.array([0.1, 0.1])),
     r'expected 1 section\(s\) in the last axis'),
])
def test_refused_configurations(config, match):
    with pytest.raises(ValueError, match=match):
        lengths_from_configuration(config, CableGeometry.paper(D))


@pytest.mark.parametrize('args, match', [
    ((0, [0.02], [0, 1, 2]), r'robot.section_count = 0 is not allowed'),
    ((1.5, [0.02], [0, 1, 2]), r'robot.section_count = 1.5'),
    ((2, [0.02], [0, 1, 2, 3, 4, 5]), r'robot.cable_offset has 1 value\(s\) \[0.02\]; '
                                      r'robot.section_count = 2 needs one per section'),
    ((1, [0.02], [0, 1]), r'robot.cable_angles has 2 value\(s\); .* needs 3'),
    ((1, [-0.02], [0, 1, 2]), r'cable_offset\[0\] = -0.02 m is not allowed'),
    ((1, [0.02], [0, 1, 1]), r'cable_angles of section 1 = \[0.0, 1.0, 1.0\] rad: the three '
                             r'cables must be at distinct angles'),
    ((1, [0.02], [0, 2 * np.pi, 3]), r'must be at distinct angles'),
    ((1, [0.02], [0, np.nan, 3]), r'cable_angles must be finite'),
])
def test_refused_geometry(args, match):
    with pytest.raises(ValueError, match=match):
        geometry_from_params(*args)


@pytest.mark.parametrize('args, match', [
    ((1, [1e-300], [0, 1, 2]), r'cable_offset\[0\] = 1e-300 m is not allowed: it must be in '
                               r'\[0.0001, 1\] m'),
    ((2, [0.02, 1e308], [0, 1, 2, 0, 1, 2]), r'cable_offset\[1\] = 1e\+308 m'),
    ((1, [0.02], [1e300, 1, 2]), r'cable_angles\[0\] = 1e\+300 rad \(section 1, cable 1\) is '
                                 r'not allowed: .* in \[-4 pi, 4 pi\] = \[-12.5664, 12.5664\] '
                                 r'rad'),
    ((2, [0.02, 0.02], [0, 1, 2, 0, 1, -13]), r'cable_angles\[5\] = -13.0 rad \(section 2, '
                                              r'cable 3\)'),
])
def test_refused_geometry_magnitudes(args, match):
    with pytest.raises(ValueError, match=match):
        geometry_from_params(*args)


def test_lengths_above_the_maximum_are_refused_by_the_lenient_solve_too():
    with pytest.raises(ValueError, match=r'cable length L3 = 1e\+300 m is not allowed'):
        configuration_with_validity([0.085, 0.085, 1e300], CableGeometry.paper(D))


@given(robot_and_config())
def test_transforms_from_the_solve_equal_those_of_its_configuration(pair):
    # The forward model takes theta and cos/sin(phi) from the solve (a / theta, b / theta),
    # not from the configuration it returns: the two routes must give the same frames.
    g, config = pair
    lengths = lengths_from_configuration(config, g)
    model = RobotModel(g, [f'c{i}' for i in range(g.n_cables)], 5)
    result = model.forward(lengths)
    assert_allclose(result.section_ends, section_transforms(result.config), rtol=0, atol=1e-12)
    assert_allclose(result.backbone, backbone_transforms(result.config, 5), rtol=0, atol=1e-12)


@pytest.mark.parametrize('sections', [1, 3])
def test_solve_in_blocks_agrees_with_single_samples(sections):
    # Batches are solved block by block (and tested block-wide where a whole block allows it);
    # every sample must come out as if solved alone, straight and bent ones mixed (to
    # rounding: BLAS may sum a long product in another order than a short one).
    rng = np.random.default_rng(sections)
    g = CableGeometry.uniform(sections, D)
    count = BLOCK + 50
    kappa = rng.uniform(0, 20, (count, sections))
    kappa[rng.random(kappa.shape) < 0.3] = 0.0
    config = Configuration(kappa, np.where(kappa > 0, rng.uniform(-3, 3, kappa.shape), 0.0),
                           rng.uniform(0.03, 0.1, kappa.shape))
    q = lengths_from_configuration(config, g)
    model = RobotModel(g, [f'c{i}' for i in range(g.n_cables)], 3)
    result = model.forward(q)
    for i in (0, 1, 100, BLOCK - 1, BLOCK, count - 1):
        one = model.forward(q[i])
        for got, want in zip(result.config, one.config):
            assert_allclose(got[i], want, rtol=1e-12, atol=1e-15)
        assert_allclose(result.section_ends[i], one.section_ends, rtol=0, atol=1e-14)
        assert_allclose(result.backbone[i], one.backbone, rtol=0, atol=1e-14)
    assert np.all(result.config.curvature[kappa == 0] == 0.0)
    assert np.all(result.config.bending_plane[kappa == 0] == 0.0)


def test_straight_sections_above_bent_ones_come_out_exactly_straight():
    rng = np.random.default_rng(3)
    for n in (2, 3, 6):
        g = CableGeometry.uniform(n, D)
        kappa = rng.uniform(0, 20, (300, n))
        kappa[rng.random(kappa.shape) < 0.5] = 0.0
        config = Configuration(kappa, np.where(kappa > 0, rng.uniform(-3, 3, kappa.shape), 0.0),
                               rng.uniform(0.03, 0.1, kappa.shape))
        back = configuration_from_lengths(lengths_from_configuration(config, g), g)
        assert np.all(back.curvature[kappa == 0] == 0.0)
        assert np.all(back.bending_plane[kappa == 0] == 0.0)


def test_errors_in_a_later_block_name_the_first_bad_sample():
    q = np.full((BLOCK + 10, 3), 0.09)
    q[BLOCK + 3] = [0.25, 0.025, 0.025]
    q[BLOCK + 5] = [0.25, 0.025, 0.025]
    with pytest.raises(ValueError, match=rf'sample \({BLOCK + 3},\), 2 of {BLOCK + 10} '
                                         r'impossible'):
        configuration_from_lengths(q, CableGeometry.paper(D))
    q[BLOCK + 7, 2] = np.nan
    q[BLOCK + 8, 0] = -1.0
    with pytest.raises(ValueError, match=rf'L3 = nan m \(sample \({BLOCK + 7},\)\)'):
        RobotModel.from_params({}).forward(q)


def test_tiny_lengths_solve_like_their_scaled_up_copy():
    # At 1e-200 m, a^2 + b^2 underflows: the solve falls back to hypot there.
    g = CableGeometry.paper(D)
    q = np.array([[0.090, 0.070, 0.085], [0.080, 0.085, 0.090]])
    big = configuration_from_lengths(q, g)
    tiny = configuration_from_lengths(q * 1e-200, g)
    assert_allclose(tiny.curvature, big.curvature, rtol=1e-13)
    assert_allclose(tiny.bending_plane, big.bending_plane, rtol=1e-13)
    assert_allclose(tiny.arc_length, big.arc_length * 1e-200, rtol=1e-13)


def test_an_empty_batch_gives_empty_results():
    result = RobotModel.from_params({}).forward(np.empty((0, 3)))
    assert result.config.curvature.shape == (0, 1)
    assert result.section_ends.shape == (0, 1, 4, 4)
    assert result.backbone.shape == (0, 21, 4, 4)
    config, valid = configuration_with_validity(np.empty((0, 3)), CableGeometry.paper(D))
    assert valid.shape == (0,)
