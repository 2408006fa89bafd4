"""The workspace ellipsoids: the axis-aligned one unchanged, the MVEE beside it."""

import json

import numpy as np
from numpy.testing import assert_allclose
import pytest
from scipy.spatial import ConvexHull

from cdsm_ros.kinematics.ellipsoid import mvee
from cdsm_ros.kinematics.workspace import convex_hull, mvee_of
from cdsm_ros.workspace_box import compute_from_params


@pytest.fixture(scope='module')
def default_workspace():
    return compute_from_params({})


def quadratic(points, centre, matrix):
    d = np.asarray(points) - np.asarray(centre)
    return np.einsum('ij,jk,ik->i', d, np.asarray(matrix), d)


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def test_every_hull_vertex_is_inside_the_mvee(default_workspace):
    e = default_workspace.stats['mvee']
    vertices = np.unique(default_workspace.hull_triangles.reshape(-1, 3), axis=0)
    assert e['hull_vertices'] == vertices.shape[0] and e['converged']
    assert quadratic(vertices, e['center'], e['matrix']).max() <= 1 + e['tolerance']
    assert quadratic(default_workspace.points, e['center'], e['matrix']).max() <= 1 + 1e-9
    # Semi-axes and rotation describe the same matrix.
    rot, semi = np.array(e['rotation']), np.array(e['semi_axes'])
    assert_allclose(rot @ np.diag(semi ** -2.0) @ rot.T, e['matrix'], rtol=1e-9, atol=1e-6)
    assert_allclose(rot.T @ rot, np.eye(3), atol=1e-12)
    assert np.linalg.det(rot) > 0 and np.all(np.diff(semi) <= 0)
    assert_allclose(e['volume'], 4 / 3 * np.pi * np.prod(semi), rtol=1e-12)
    # It encloses the points, so it is at least the hull; the axis-aligned one does not.
    assert e['volume'] > default_workspace.stats['convex_hull']['volume']
    a = default_workspace.stats['ellipsoid']
    outside = quadratic(default_workspace.points / a['semi_axes'],
                        np.array(a['center']) / a['semi_axes'], np.eye(3)) > 1
    assert outside.any()


def test_axis_aligned_ellipsoid_is_unchanged(default_workspace):
    e = default_workspace.stats['ellipsoid']
    assert_allclose(e['center'], [0.0, 0.0038238121334850453, 0.08105067585254731],
                    rtol=1e-9, atol=1e-15)
    assert_allclose(e['semi_axes'], [0.04553337864483692, 0.04875360470193443,
                                     0.023949324147452697], rtol=1e-9)
    assert_allclose(e['volume'], 0.00022269910922666355, rtol=1e-9)


def test_known_ellipsoid_volume_is_recovered():
    rng = np.random.default_rng(7)
    semi = np.array([0.03, 0.02, 0.01])
    rot = random_rotation(rng)
    centre = np.array([0.1, -0.05, 0.2])
    ball = rng.normal(size=(50_000, 3))
    ball *= (rng.random(50_000) ** (1 / 3) / np.linalg.norm(ball, axis=1))[:, None]
    points = centre + (ball * semi) @ rot.T
    true_volume = 4 / 3 * np.pi * np.prod(semi)
    e = mvee(points[ConvexHull(points).vertices])
    assert e['converged']
    assert_allclose(e['volume'], true_volume, rtol=0.02)
    assert e['volume'] <= true_volume * (1 + 1e-4) ** 1.5
    assert_allclose(e['center'], centre, atol=2e-4)
    assert_allclose(e['semi_axes'], semi, rtol=0.02)
    assert quadratic(points, e['center'], e['matrix']).max() <= 1 + 1e-9


def test_exact_for_the_corners_of_a_box():
    # The MVEE of a cube's corners is its circumscribed sphere: radius sqrt(3) a.
    corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * 0.01
    e = mvee(corners, tol=1e-9)
    assert_allclose(e['semi_axes'], np.sqrt(3) * 0.01, rtol=1e-6)
    assert_allclose(e['center'], 0, atol=1e-12)


def test_flat_points_have_no_mvee():
    flat = np.random.default_rng(0).random((20, 3)) * [1, 1, 0]
    with pytest.raises(ValueError, match='span less than their dimension'):
        mvee(flat)
    _, triangles = convex_hull(flat)
    e = mvee_of(triangles)
    assert e['volume'] == 0.0 and e['center'] is None and 'minimum-volume' in e['definition']
    with pytest.raises(ValueError, match='tol'):
        mvee(np.eye(4)[:, :3], tol=0)


def test_json_has_both_ellipsoids_with_definitions(default_workspace):
    stats = json.loads(json.dumps(default_workspace.stats, allow_nan=False))
    assert 'axis-aligned' in stats['ellipsoid']['definition']
    assert 'minimum-volume enclosing' in stats['mvee']['definition']
    assert 'Khachiyan' in stats['mvee']['definition']
    assert set(stats['mvee']) >= {'center', 'matrix', 'semi_axes', 'rotation', 'volume',
                                  'tolerance', 'definition'}
    assert np.array(stats['mvee']['matrix']).shape == (3, 3)
    assert stats['mvee']['tolerance'] == 1e-4


def test_the_plot_draws_both(default_workspace, tmp_path, monkeypatch):
    from cdsm_ros.report import plots
    labels = []
    save = plots._save

    def keep(fig, path):
        labels.extend(t.get_text() for ax in fig.axes if ax.get_legend()
                      for t in ax.get_legend().get_texts())
        return save(fig, path)
    monkeypatch.setattr(plots, '_save', keep)
    path = plots.plot_workspace(default_workspace, tmp_path / 'ws.png')
    assert path.stat().st_size > 0
    assert any(t.startswith('MVEE') for t in labels)
    assert any(t.startswith('axis-aligned ellipsoid') for t in labels)
