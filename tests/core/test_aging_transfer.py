"""Grid state → model points: exact nearest-grid-point lookup (core.aging.transfer)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.aging.transfer import nearest_grid_points, transfer_to_points
from core.errors import GeometryError
from core.geom.spatial import NearestHash
from core.grid import GridModel
from core.mesh import Mesh


def wall_grid(nx=12, nz=8, h=0.1):
    """A GridModel over a vertical quad wall (points at multiples of h)."""
    xs, zs = np.meshgrid(np.arange(nx + 1) * h, np.arange(nz + 1) * h, indexing="ij")
    pts = np.c_[xs.ravel(), np.zeros(xs.size), zs.ravel()]
    idx = lambda i, j: i * (nz + 1) + j  # noqa: E731
    faces = [[idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)] for i in range(nx) for j in range(nz)]
    return GridModel.from_mesh(Mesh.from_faces(pts, faces, "wall"), h)


def brute_nearest(points, queries):
    d = np.linalg.norm(queries[:, None, :] - points[None, :, :], axis=2)
    return d.argmin(axis=1), d.min(axis=1)


def test_points_equal_to_grid_points_get_their_own_value():
    g = wall_grid()
    rng = np.random.default_rng(1)
    values = rng.random(g.n).astype(np.float32)
    perm = rng.permutation(g.n)
    out = transfer_to_points(g, values, g.points[perm])
    assert out.dtype == np.float32
    np.testing.assert_array_equal(out, values[perm])
    np.testing.assert_array_equal(nearest_grid_points(g, g.points[perm]), perm)


def test_nearest_matches_brute_force_on_random_points():
    g = wall_grid(20, 10, 0.1)
    rng = np.random.default_rng(2)
    near = g.points[rng.integers(0, g.n, 400)] + rng.normal(0.0, 0.04, (400, 3))  # around the surface
    far = rng.uniform(-3.0, 5.0, (100, 3))  # off the surface and outside the grid's box
    q = np.concatenate([near, far])
    idx, dist = NearestHash(g.points, g.cell_size).nearest(q)
    bi, bd = brute_nearest(g.points, q)
    np.testing.assert_allclose(dist, bd, rtol=0, atol=1e-12)
    # the index found is at the minimal distance (ties may pick another equidistant point)
    np.testing.assert_allclose(np.linalg.norm(g.points[idx] - q, axis=1), bd, rtol=0, atol=1e-12)
    vals = np.arange(g.n, dtype=np.float64)
    unique = np.sort(np.linalg.norm(q[:, None] - g.points[None], axis=2), axis=1)
    untied = unique[:, 1] - unique[:, 0] > 1e-9
    np.testing.assert_array_equal(transfer_to_points(g, vals, q)[untied], vals[bi][untied])


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 60), st.integers(1, 40), st.floats(0.01, 2.0), st.integers(0, 2**31 - 1))
def test_nearest_is_exact_for_any_cloud_and_cell_size(n, m, cell, seed):
    rng = np.random.default_rng(seed)
    pts = rng.normal(0.0, 1.0, (n, 3)) * rng.uniform(0.1, 3.0, 3)
    q = rng.normal(0.0, 2.0, (m, 3))
    idx, dist = NearestHash(pts, cell).nearest(q)
    _, bd = brute_nearest(pts, q)
    np.testing.assert_allclose(dist, bd, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(pts[idx] - q, axis=1), bd, rtol=0, atol=1e-12)


def test_multi_column_values_and_empty_queries():
    g = wall_grid(4, 4)
    vals = np.stack([np.arange(g.n), -np.arange(g.n)], axis=1)
    out = transfer_to_points(g, vals, g.points[[3, 0]])
    np.testing.assert_array_equal(out, vals[[3, 0]])
    assert transfer_to_points(g, vals[:, 0], np.zeros((0, 3))).shape == (0,)


def test_user_errors_are_reported():
    g = wall_grid(4, 4)
    with pytest.raises(GeometryError, match="one row per grid point"):
        transfer_to_points(g, np.zeros(g.n + 1), g.points)
    with pytest.raises(GeometryError, match="finite"):
        transfer_to_points(g, np.zeros(g.n), np.array([[np.nan, 0.0, 0.0]]))
    with pytest.raises(GeometryError, match="empty grid"):
        NearestHash(np.zeros((0, 3)), 0.1)
