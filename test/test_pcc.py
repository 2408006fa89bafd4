"""Robot-independent mapping: SE(3) validity, smoothness at zero curvature, integration."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
from numpy.testing import assert_allclose
import pytest

from cdsm_ros.kinematics import pcc
from cdsm_ros.kinematics.pcc import arc_transform, backbone_transforms, Configuration
from cdsm_ros.kinematics.pcc import section_transforms, tip_transform
from cdsm_ros.kinematics.rotations import matrix_to_quaternion, quaternion_to_matrix

kappas = st.floats(0.0, 40.0)                    # 1/m, up to a 25 mm bend radius
phis = st.floats(-np.pi, np.pi)
lengths = st.floats(0.01, 0.2)                   # m


def configs(max_sections=4):
    """Multi-section configurations as (kappa, phi, l) arrays of one sample."""
    return st.integers(1, max_sections).flatmap(lambda n: st.tuples(
        st.lists(kappas, min_size=n, max_size=n), st.lists(phis, min_size=n, max_size=n),
        st.lists(lengths, min_size=n, max_size=n)).map(
            lambda t: Configuration(*(np.array(v) for v in t))))


def assert_se3(t):
    r = t[..., :3, :3]
    eye = np.broadcast_to(np.eye(3), r.shape)
    assert_allclose(np.swapaxes(r, -1, -2) @ r, eye, atol=1e-12)
    assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)
    assert_allclose(t[..., 3, :], np.broadcast_to([0, 0, 0, 1.0], t.shape[:-2] + (4,)))


@given(configs())
def test_transforms_are_se3(config):
    assert_se3(section_transforms(config))
    assert_se3(backbone_transforms(config, 7))


def test_closed_form_position_matches_paper_equations():
    kappa, phi, length = 12.5, 0.7, 0.08
    t = arc_transform(kappa, phi, length)
    assert_allclose(t[:3, 3], [np.cos(phi) * (1 - np.cos(kappa * length)) / kappa,
                               np.sin(phi) * (1 - np.cos(kappa * length)) / kappa,
                               np.sin(kappa * length) / kappa], rtol=1e-14)


def test_no_twist_frame_is_rz_ry_rz():
    kappa, phi, length = 9.0, -2.1, 0.1

    def rz(a):
        return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])

    def ry(a):
        return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    assert_allclose(arc_transform(kappa, phi, length)[:3, :3],
                    rz(phi) @ ry(kappa * length) @ rz(-phi), atol=1e-15)


@pytest.mark.parametrize('kappa', [0.0, 1e-300, 1e-12, -1e-12, 1e-8])
def test_exact_and_finite_at_zero_curvature(kappa):
    t = arc_transform(kappa, 1.3, 0.09)
    assert np.all(np.isfinite(t))
    straight = np.eye(4)
    straight[2, 3] = 0.09
    # Rotation entries deviate by sin(kappa l) ~ kappa l, the position by kappa l^2 / 2.
    assert np.max(np.abs(t[:3, :3] - np.eye(3))) <= abs(kappa) * 0.09 + 1e-17
    assert np.max(np.abs(t[:3, 3] - straight[:3, 3])) <= abs(kappa) * 0.09 ** 2 + 1e-17


@given(phis, lengths, st.floats(1e-12, 1e-3))
def test_continuous_through_zero_curvature(phi, length, eps):
    below, at, above = (arc_transform(k, phi, length) for k in (-eps, 0.0, eps))
    assert np.max(np.abs(above - at)) <= 2 * eps * length + 1e-15
    assert np.max(np.abs(below - at)) <= 2 * eps * length + 1e-15


def integrate_backbone(config, steps_per_section=4000):
    """Independent check: integrate dp/ds = R e_z, dR/ds = R [w]x with RK4 per section.

    In the no-twist frame the body angular rate is constant in a section:
    w = kappa (-sin phi, cos phi, 0).
    """
    def hat(w):
        return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    p, r = np.zeros(3), np.eye(3)
    for kappa, phi, length in zip(*config):
        w = hat(kappa * np.array([-np.sin(phi), np.cos(phi), 0.0]))
        h = length / steps_per_section

        def f(state):
            rr = state[3:].reshape(3, 3)
            return np.concatenate([rr[:, 2], (rr @ w).ravel()])
        y = np.concatenate([p, r.ravel()])
        for _ in range(steps_per_section):
            k1 = f(y)
            k2 = f(y + h / 2 * k1)
            k3 = f(y + h / 2 * k2)
            k4 = f(y + h * k3)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        p, r = y[:3], y[3:].reshape(3, 3)
    return p, r


@settings(max_examples=15, deadline=None)
@given(configs(max_sections=3))
def test_agrees_with_numerical_integration(config):
    p, r = integrate_backbone(config)
    tip = tip_transform(config)
    assert_allclose(tip[:3, 3], p, atol=1e-9)
    assert_allclose(tip[:3, :3], r, atol=1e-9)


@given(configs())
def test_backbone_ends_at_section_ends_and_is_tangent(config):
    n = 5
    path = backbone_transforms(config, n)
    assert path.shape == (1 + n * config.n_sections, 4, 4)
    assert_allclose(path[0], np.eye(4))
    ends = section_transforms(config)
    assert_allclose(path[n::n], ends, atol=1e-12)
    # The z axis of each pose points along the backbone: the chord between close samples.
    fine = backbone_transforms(config, 400)
    chords = np.diff(fine[:, :3, 3], axis=0)
    seg = np.linalg.norm(chords, axis=1, keepdims=True)
    tangents = (fine[1:, :3, 2] + fine[:-1, :3, 2]) / 2
    cosines = np.sum(chords / seg * tangents, axis=1) / np.linalg.norm(tangents, axis=1)
    assert np.min(cosines) > 1 - 1e-6


def test_batches_broadcast_without_loops():
    rng = np.random.default_rng(1)
    shape = (50, 40)
    config = Configuration(rng.uniform(0, 30, shape + (2,)), rng.uniform(-3, 3, shape + (2,)),
                           rng.uniform(0.05, 0.1, shape + (2,)))
    ends = section_transforms(config)
    assert ends.shape == shape + (2, 4, 4)
    one = Configuration(*(a[7, 3] for a in config))
    assert_allclose(ends[7, 3], section_transforms(one))


def test_backbone_samples_must_be_positive_integers():
    config = Configuration(np.array([1.0]), np.array([0.0]), np.array([0.1]))
    for bad in (0, -3, 2.5):
        with pytest.raises(ValueError, match='samples_per_section must be an integer >= 1'):
            backbone_transforms(config, bad)


@given(st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(
    lambda v: np.linalg.norm(v) > 1e-3))
def test_quaternion_round_trip(q):
    q = np.array(q) / np.linalg.norm(q)
    q = q if q[3] >= 0 else -q
    r = quaternion_to_matrix(q)
    assert_se3(np.block([[r, np.zeros((3, 1))], [np.zeros((1, 3)), np.ones((1, 1))]]))
    back = matrix_to_quaternion(r)
    # q and -q are the same rotation; at w = 0 either sign is valid.
    assert min(np.abs(back - q).max(), np.abs(back + q).max()) < 1e-9


@given(st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(
    lambda v: np.linalg.norm(v) > 1e-3))
def test_one_matrix_and_a_batch_give_the_same_quaternion(q):
    # One matrix takes a float path, a batch the array path: the same answer, 180 deg too.
    r = quaternion_to_matrix(np.array(q) / np.linalg.norm(q))
    axis = np.array(q[:3]) if np.linalg.norm(q[:3]) > 1e-3 else np.array([1.0, 0.0, 0.0])
    half_turn = quaternion_to_matrix(np.append(axis / np.linalg.norm(axis), 0.0))
    for m in (r, half_turn):
        one = matrix_to_quaternion(m)
        assert np.all(np.isfinite(one)) and abs(np.linalg.norm(one) - 1.0) < 1e-12
        assert_allclose(one, matrix_to_quaternion(m[None])[0], atol=1e-15)


def test_quaternion_order_is_xyzw():
    half = np.pi / 4       # 90 deg about z
    r = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    assert_allclose(matrix_to_quaternion(r), [0, 0, np.sin(half), np.cos(half)], atol=1e-15)
    with pytest.raises(ValueError, match=r'shape \(\.\.\., 3, 3\)'):
        matrix_to_quaternion(np.eye(4))
    with pytest.raises(ValueError, match=r'shape \(\.\.\., 4\)'):
        quaternion_to_matrix([0, 0, 1])


def closed_form(kappa, phi, length):
    """Compute the textbook arc of one sample with math: R = Rz(phi) Ry(kappa l) Rz(-phi), p.

    1 - cos(theta) is written 2 sin^2(theta / 2), the same number without the cancellation
    that makes 1 - cos useless for a tiny theta. Below theta = 1e-150 (kappa = 0, or a kappa l
    that underflows) the section is straight to double precision: the offset kappa l^2 / 2 is
    below 1e-150 l, and sin(theta) / kappa would lose the digits of a subnormal theta.
    """
    theta = kappa * length

    def rz(a):
        return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0],
                         [0, 0, 1]])

    def ry(a):
        return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0],
                         [-math.sin(a), 0, math.cos(a)]])
    t = np.eye(4)
    t[:3, :3] = rz(phi) @ ry(theta) @ rz(-phi)
    if abs(theta) < 1e-150:
        t[2, 3] = length
    else:
        vers = 2 * math.sin(theta / 2) ** 2
        t[:3, 3] = [math.cos(phi) * vers / kappa, math.sin(phi) * vers / kappa,
                    math.sin(theta) / kappa]
    return t


curvatures = st.one_of(st.sampled_from([0.0, 1e-12, 1e-6, 1e3, 1e6, 1e8]),
                       st.floats(1e-300, 1e8), st.floats(0, 50))


@settings(max_examples=300)
@given(curvatures, st.sampled_from([1.0, -1.0]), phis, st.floats(1e-3, 10.0))
def test_arc_transform_matches_the_closed_form(kappa, sign, phi, length):
    t = arc_transform(sign * kappa, phi, length)
    ref = closed_form(sign * kappa, phi, length)
    # To 1e-12 of each block's scale: 1 for the rotation, the arc length for the position.
    assert_allclose(t[:3, :3], ref[:3, :3], rtol=0, atol=1e-12)
    assert_allclose(t[:3, 3], ref[:3, 3], rtol=0, atol=1e-12 * length)
    assert_allclose(t[3], [0, 0, 0, 1], rtol=0, atol=0)


def test_arc_transform_shapes_broadcast():
    assert arc_transform(1.0, 0.2, 0.1).shape == (4, 4)
    batch = arc_transform(np.full((2, 3), 5.0), np.linspace(-3, 3, 3), 0.1)
    assert batch.shape == (2, 3, 4, 4)
    assert_allclose(batch[1, 2], arc_transform(5.0, 3.0, 0.1), rtol=0, atol=1e-15)


def random_configs(rng, shape, sections, straight=0.3):
    """Draw configurations with about a ``straight`` fraction of exactly straight sections."""
    kappa = rng.uniform(0, 40, shape + (sections,))
    kappa[rng.random(kappa.shape) < straight] = 0.0
    return Configuration(kappa, rng.uniform(-np.pi, np.pi, kappa.shape),
                         rng.uniform(0.01, 0.2, kappa.shape))


@pytest.mark.parametrize('sections', [1, 2, 5])
def test_batches_agree_with_single_samples(sections):
    # A batch runs the elementwise products (and is cut into blocks), a single sample chains
    # 4x4 matrices: the two must agree.
    rng = np.random.default_rng(sections)
    count = pcc.BLOCK + 70
    config = random_configs(rng, (count,), sections)
    ends = section_transforms(config)
    path = backbone_transforms(Configuration(*(a[:200] for a in config)), 6)
    assert ends.shape == (count, sections, 4, 4)
    assert path.shape == (200, 1 + 6 * sections, 4, 4)
    for i in (0, 1, 63, 64, 199, pcc.BLOCK - 1, pcc.BLOCK, count - 1):
        one = Configuration(*(a[i] for a in config))
        assert_allclose(ends[i], section_transforms(one), rtol=0, atol=1e-12)
        if i < 200:
            assert_allclose(path[i], backbone_transforms(one, 6), rtol=0, atol=1e-12)
    assert_se3(ends)
    assert_se3(path)


@pytest.mark.parametrize('kappa', [0.0, 1e-12, 1e-6])
def test_multi_section_chain_matches_products_of_closed_forms(kappa):
    # Sections chain as the product of their arcs, for nearly straight sections too.
    rng = np.random.default_rng(7)
    config = random_configs(rng, (100,), 3)
    config.curvature[:, 1] = kappa
    ends = section_transforms(config)
    for i in (0, 50, 99):
        want = np.eye(4)
        for k in range(3):
            want = want @ closed_form(config.curvature[i, k], config.bending_plane[i, k],
                                      config.arc_length[i, k])
            assert_allclose(ends[i, k], want, rtol=0, atol=1e-12)
