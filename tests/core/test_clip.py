"""core.clip.split_faces: slabs of convex faces tile them exactly; cut points are shared bit for bit."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.clip import replace_faces, split_faces
from core.mesh import Mesh


def convex_polygon(rng, n, center, normal):
    """n points on an ellipse in the plane through ``center`` with ``normal``, counter-clockwise."""
    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    a = np.cross(normal, [0.3, 0.5, 0.8])
    a /= np.linalg.norm(a)
    b = np.cross(normal, a)
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    r1, r2 = rng.uniform(0.5, 3.0, 2)
    return np.asarray(center) + np.outer(r1 * np.cos(ang), a) + np.outer(r2 * np.sin(ang), b)


def point_in_convex(poly, normal, pts):
    """(P,) bool: points (P, 3) in the plane of the convex polygon (n, 3) lie inside it (strictly)."""
    a = poly
    b = np.roll(poly, -1, axis=0)
    side = np.einsum("pnk,k->pn", np.cross(b[None] - a[None], pts[:, None, :] - a[None]), normal)
    return (side > 1e-12).all(axis=1)


def test_square_into_three_slabs():
    m = Mesh.from_faces(np.array([[0, 0, 0], [4, 0, 0], [4, 2, 0], [0, 2, 0]], float), [[0, 1, 2, 3]], symbol="s")
    pieces, parent, section = split_faces(m, np.array([0]), np.array([1.0, 0, 0]), np.array([0, 2]),
                                          np.array([1.0, 2.5]))
    assert section.tolist() == [0, 1, 2] and parent.tolist() == [0, 0, 0]
    np.testing.assert_allclose(pieces.areas(), [2.0, 3.0, 3.0])
    np.testing.assert_allclose(pieces.normals(), [[0, 0, 1]] * 3)
    assert pieces.face_symbols().tolist() == ["s"] * 3


def test_empty_slabs_are_dropped():
    m = Mesh.from_faces(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float), [[0, 1, 2, 3]])
    pieces, _, section = split_faces(m, np.array([0]), np.array([1.0, 0, 0]), np.array([0, 3]),
                                     np.array([-2.0, 0.5, 5.0]))
    assert section.tolist() == [1, 2]


def test_face_in_a_cut_plane_goes_to_the_slab_below_only():
    wall = Mesh.from_faces(np.array([[1, 0, 0], [1, 1, 0], [1, 1, 1], [1, 0, 1]], float), [[0, 1, 2, 3]])
    pieces, _, section = split_faces(wall, np.array([0]), np.array([1.0, 0, 0]), np.array([0, 2]),
                                     np.array([1.0, 2.0]))
    assert pieces.n_faces == 1 and section.tolist() == [0]
    assert pieces.areas()[0] == pytest.approx(1.0)


def test_collinear_corners_on_a_cut_give_no_empty_piece():
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 0.5, 0], [1, 1, 0], [0, 1, 0]], float)
    m = Mesh.from_faces(pts, [[0, 1, 2, 3, 4]])
    pieces, _, section = split_faces(m, np.array([0]), np.array([1.0, 0, 0]), np.array([0, 1]), np.array([1.0]))
    assert pieces.n_faces == 1 and section.tolist() == [0]


def test_shared_edge_gets_identical_cut_points():
    # two triangles sharing the edge 0-2, walked in opposite directions
    pts = np.array([[0, 0, 0], [3, 0, 0], [3.3, 2.7, 0.1], [0, 3, 0]], float)
    m = Mesh.from_faces(pts, [[0, 1, 2], [0, 2, 3]])
    cuts = np.array([0.7, 1.3, 2.9, 0.7, 1.3, 2.9])
    pieces, parent, _ = split_faces(m, np.array([0, 1]), np.array([0.0, 1.0, 0.0]), np.array([0, 3, 6]), cuts)
    p = pieces.points[pieces.face_points]
    owner = np.repeat(parent, pieces.face_sizes())
    d = pts[2] - pts[0]
    on_edge = np.linalg.norm(np.cross(p - pts[0], d), axis=1) < 1e-9
    keys = [{tuple(q) for q in p[on_edge & (owner == f)]} for f in (0, 1)]
    # the two cuts crossing the shared edge (y = 0.7, 1.3) and its two ends, bit-identical on both sides
    assert len(keys[0]) == 4 and keys[0] == keys[1]


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(3, 9), ncut=st.integers(0, 8))
def test_slabs_tile_randomsplit_convex_exactly(seed, n, ncut):
    rng = np.random.default_rng(seed)
    normal = rng.normal(size=3)
    poly = convex_polygon(rng, n, rng.uniform(-5, 5, 3), normal)
    m = Mesh.from_faces(poly, [list(range(n))])
    nrm = m.normals()[0]
    direction = rng.normal(size=3)
    t = poly @ direction
    cuts = np.sort(rng.uniform(t.min() - 0.5, t.max() + 0.5, ncut))
    pieces, parent, section = split_faces(m, np.array([0]), direction, np.array([0, ncut]), cuts)
    area = m.areas()[0]
    assert abs(pieces.areas().sum() - area) <= 1e-9 * area
    # each piece stays within its slab and keeps the face's orientation
    bounds = np.concatenate([[-np.inf], cuts, [np.inf]])
    for q in range(pieces.n_faces):
        tq = pieces.points[pieces.face_points[pieces.face_offsets[q]:pieces.face_offsets[q + 1]]] @ direction
        k = section[q]
        scale = 1e-9 * max(1.0, np.abs(t).max())
        assert tq.min() >= bounds[k] - scale and tq.max() <= bounds[k + 1] + scale
    assert (pieces.normals() @ nrm > 0.999).all()
    # random points of the face are covered by exactly one piece
    w = rng.dirichlet(np.ones(n), size=200)
    samples = w @ poly
    cover = np.zeros(len(samples), int)
    for q in range(pieces.n_faces):
        qp = pieces.points[pieces.face_points[pieces.face_offsets[q]:pieces.face_offsets[q + 1]]]
        cover += point_in_convex(qp, nrm, samples)
    on_cut = np.abs((samples @ direction)[:, None] - cuts[None, :]).min(axis=1, initial=np.inf) < 1e-9
    assert (cover[~on_cut] == 1).all()


def test_replace_faces_swaps_in_the_pieces():
    m = Mesh.from_faces(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1]], float),
                        [[0, 1, 2, 3], [0, 1, 4]])
    pieces, _, _ = split_faces(m, np.array([0]), np.array([1.0, 0, 0]), np.array([0, 1]), np.array([0.5]))
    out = replace_faces(m, np.array([0]), pieces)
    assert out.n_faces == 3
    assert out.areas().sum() == pytest.approx(m.areas().sum())
