"""Analytic Jacobians in (a, b, l) against central differences, FK against pcc and cables."""

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
from numpy.testing import assert_allclose
import pytest

from cdsm_ros.kinematics import jacobians as jac
from cdsm_ros.kinematics.cables import CableGeometry, configuration_from_lengths
from cdsm_ros.kinematics.cables import lengths_from_configuration
from cdsm_ros.kinematics.pcc import Configuration, tip_transform

STEP = 1e-6


def random_params(rng, n, straight=()):
    """Return u of n sections; the sections in ``straight`` get a bend of the given size."""
    theta = rng.uniform(0.0, 2.0, n)
    for k, size in straight:
        theta[k] = size
    phi = rng.uniform(-np.pi, np.pi, n)
    u = np.empty((n, 3))
    u[:, 0], u[:, 1], u[:, 2] = theta * np.cos(phi), theta * np.sin(phi), rng.uniform(0.03,
                                                                                      0.12, n)
    return u.reshape(-1)


def vee(m):
    return np.stack([m[..., 2, 1], m[..., 0, 2], m[..., 1, 0]], axis=-1)


def numeric_jacobian(u):
    """Central differences of the tip: d p / du, and vee(dR/du R^T)."""
    tip = jac.tip_transform(u)
    out = np.empty((6, u.size))
    for i in range(u.size):
        du = np.zeros(u.size)
        du[i] = STEP
        plus, minus = jac.tip_transform(u + du), jac.tip_transform(u - du)
        out[:3, i] = (plus[:3, 3] - minus[:3, 3]) / (2 * STEP)
        out[3:, i] = vee((plus[:3, :3] - minus[:3, :3]) / (2 * STEP) @ tip[:3, :3].T)
    return out


CASES = [(n, straight) for n in (1, 2, 3, 4)
         for straight in ((), ((0, 0.0),), ((n - 1, 1e-9),), ((0, 1e-5),),
                          tuple((k, 0.0) for k in range(n)))]


@pytest.mark.parametrize('n, straight', CASES)
def test_tip_jacobian_matches_central_differences(n, straight):
    rng = np.random.default_rng(n * 10 + len(straight))
    u = random_params(rng, n, straight)
    tip, analytic = jac.tip_jacobian(u)
    assert_allclose(tip, jac.tip_transform(u), atol=1e-15)
    # Central differences: error ~ h^2 * third derivative (~1e-12) plus rounding eps / h.
    assert_allclose(analytic, numeric_jacobian(u), atol=2e-9)


@pytest.mark.parametrize('n, straight', CASES[::2])
def test_float_kernel_equals_the_vectorised_one(n, straight):
    u = random_params(np.random.default_rng(7 + n), n, straight)
    tip, analytic = jac.tip_jacobian(u)
    rotation, position, rows = jac.tip_jacobian_floats(u.tolist())
    assert_allclose(np.array(rotation).reshape(3, 3), tip[:3, :3], atol=1e-15)
    assert_allclose(position, tip[:3, 3], atol=1e-16)
    assert_allclose(np.array(rows), analytic, atol=1e-15)


def test_bend_functions_are_smooth_through_the_series_switch():
    s = np.array([0.0, 1e-18, 1e-10, jac.SERIES_BELOW * (1 - 1e-12), jac.SERIES_BELOW,
                  jac.SERIES_BELOW * (1 + 1e-12), 4.0])
    t = np.sqrt(s[1:])
    f, g, h, df, dg = jac.bend_functions(s)
    assert (f[0], g[0], h[0], df[0], dg[0]) == (0.5, 1.0, 1 / 6, -1 / 24, -1 / 6)
    assert_allclose(g[1:], np.sin(t) / t, rtol=1e-14)
    assert_allclose(f[-1], (1 - np.cos(2.0)) / 4.0, rtol=1e-15)
    assert_allclose(f[3:6], f[4], rtol=1e-11)        # continuous at the switch
    for values in (df, dg, h):
        assert_allclose(values[3], values[5], rtol=1e-10)
    for i, one in enumerate(s):
        assert_allclose(jac._bend_one(float(one)), [v[i] for v in (f, g, h, df, dg)],
                        rtol=1e-14, atol=1e-17)


def test_derivatives_of_the_bend_functions_match_differences():
    s = np.array([1e-3, 0.1, 0.2499, 0.2501, 0.9, 3.0, 9.0])
    f, g, _, df, dg = jac.bend_functions(s)
    fp, gp, _, _, _ = jac.bend_functions(s + 1e-7)
    fm, gm, _, _, _ = jac.bend_functions(s - 1e-7)
    assert_allclose(df, (fp - fm) / 2e-7, atol=1e-8)
    assert_allclose(dg, (gp - gm) / 2e-7, atol=1e-8)


@st.composite
def sections(draw, max_sections=4):
    n = draw(st.integers(1, max_sections))
    theta = draw(st.lists(st.one_of(st.just(0.0), st.floats(0.0, 1e-6), st.floats(0.0, 3.0)),
                          min_size=n, max_size=n))
    phi = draw(st.lists(st.floats(-np.pi, np.pi), min_size=n, max_size=n))
    length = draw(st.lists(st.floats(0.01, 0.2), min_size=n, max_size=n))
    return Configuration(np.divide(theta, length), np.array(phi), np.array(length))


@settings(max_examples=150, deadline=None)
@given(sections())
def test_fk_agrees_with_pcc_and_conversions_round_trip(config):
    u = jac.params_from_configuration(config)
    assert_allclose(jac.tip_transform(u), tip_transform(config), atol=1e-15)
    back = jac.configuration_from_params(u)
    assert_allclose(back.arc_length, config.arc_length, rtol=1e-15)
    assert_allclose(back.curvature, config.curvature, rtol=1e-13, atol=1e-12)
    bent = config.curvature * config.arc_length > 1e-12
    assert_allclose(np.cos(back.bending_plane - config.bending_plane)[bent], 1.0, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(sections(3))
def test_angular_rows_are_the_rotation_velocity_and_linear_rows_the_tip(config):
    """A small step du moves the tip by J du (to second order) on every configuration."""
    u = jac.params_from_configuration(config)
    tip, analytic = jac.tip_jacobian(u)
    du = np.random.default_rng(0).normal(0.0, 1.0, u.size) * 1e-7
    moved = jac.tip_transform(u + du)
    assert_allclose(moved[:3, 3] - tip[:3, 3], analytic[:3] @ du, atol=1e-13)
    rotation = moved[:3, :3] @ tip[:3, :3].T
    assert_allclose(vee(rotation - rotation.T) / 2, analytic[3:] @ du, atol=1e-13)


def test_batches_equal_single_evaluations():
    rng = np.random.default_rng(3)
    u = np.stack([random_params(rng, 3) for _ in range(6)]).reshape(2, 3, 9)
    u[0, 0, :2] = 0.0
    tips, jacs = jac.tip_jacobian(u)
    assert tips.shape == (2, 3, 4, 4) and jacs.shape == (2, 3, 6, 9)
    for i in np.ndindex(2, 3):
        tip, one = jac.tip_jacobian(u[i])
        assert_allclose(tips[i], tip, atol=1e-16)
        assert_allclose(jacs[i], one, atol=1e-16)


GEOMETRIES = [CableGeometry.paper(), CableGeometry.uniform(2), CableGeometry.uniform(3),
              CableGeometry(np.array([0.01, 0.02, 0.015, 0.03]),
                            np.array([[0.1, 2.0, 4.0], [0.5, 2.2, 4.4], [1.0, 3.0, 5.0],
                                      [0.0, 2.1, 4.2]]))]


@pytest.mark.parametrize('geometry', GEOMETRIES, ids=lambda g: f'{g.n_sections}')
def test_cable_matrix_is_the_cable_mapping(geometry):
    rng = np.random.default_rng(geometry.n_sections)
    n = geometry.n_sections
    d_max = np.maximum.accumulate(geometry.cable_offset[::-1])[::-1]
    length = rng.uniform(0.05, 0.1, n)
    kappa = rng.uniform(0, 0.9, n) / d_max
    kappa[0] = 0.0
    config = Configuration(kappa, rng.uniform(-np.pi, np.pi, n), length)
    u = jac.params_from_configuration(config)
    a = jac.cable_matrix(geometry)
    q = lengths_from_configuration(config, geometry)
    assert_allclose(a @ u, q, atol=1e-15)
    assert_allclose(jac.cable_matrix_inverse(geometry) @ a, np.eye(3 * n), atol=1e-12)
    assert_allclose(jac.params_from_lengths(q, geometry), u, atol=1e-13)
    # FK through the cables: the same tip as the model's own solve.
    assert_allclose(jac.tip_transform(jac.params_from_lengths(q, geometry)),
                    tip_transform(configuration_from_lengths(q, geometry)), atol=1e-13)


@pytest.mark.parametrize('geometry', GEOMETRIES, ids=lambda g: f'{g.n_sections}')
def test_tip_jacobian_in_cable_lengths_matches_central_differences(geometry):
    n = geometry.n_sections
    q = np.repeat(0.08 * np.arange(1, n + 1), 3)        # straight: the usual start
    q += np.random.default_rng(n).uniform(-0.004, 0.004, q.size) * (n > 1)
    tip, analytic = jac.tip_jacobian_cables(q, geometry)
    numeric = np.empty_like(analytic)
    for i in range(q.size):
        dq = np.zeros(q.size)
        dq[i] = STEP * 1e-2
        plus = jac.tip_transform(jac.params_from_lengths(q + dq, geometry))
        minus = jac.tip_transform(jac.params_from_lengths(q - dq, geometry))
        numeric[:3, i] = (plus[:3, 3] - minus[:3, 3]) / (2 * dq[i])
        numeric[3:, i] = vee((plus[:3, :3] - minus[:3, :3]) / (2 * dq[i]) @ tip[:3, :3].T)
    assert_allclose(analytic, numeric, rtol=1e-6, atol=1e-5)


def test_bad_parameter_shapes_are_refused():
    with pytest.raises(ValueError, match='multiple of 3'):
        jac.tip_transform(np.zeros(4))
    with pytest.raises(ValueError, match='expected 6 cable lengths'):
        jac.params_from_lengths(np.zeros(3), CableGeometry.uniform(2))
