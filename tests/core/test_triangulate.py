"""core.geom.triangulate: n - 2 triangles per face, oriented like the face, covering exactly its area."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.geom.triangulate import concave_faces, triangulate, triangulate_polygon
from core.mesh import Mesh

# ---------------------------------------------------------------------------------------------- polygons


def star(rng, n, spread):
    """Star-shaped around the origin: equally spaced angles (jittered), radii in [1 - spread, 1]."""
    ang = (np.arange(n) + rng.uniform(-0.3, 0.3, n)) * 2 * np.pi / n
    r = rng.uniform(1.0 - spread, 1.0, n)
    return np.c_[r * np.cos(ang), r * np.sin(ang)]


def sorted_angles(rng, n):
    """A random simple polygon: random sorted angles, every gap below a half turn (for n > 3) so that the
    polygon is star-shaped around the origin, random radii."""
    gaps = rng.uniform(0.0, 1.0, n)
    gaps = 0.3 * gaps / gaps.sum() + 0.7 / n
    ang = 2 * np.pi * np.cumsum(gaps) + rng.uniform(0, 2 * np.pi)
    r = rng.uniform(0.05, 1.0, n)
    return np.c_[r * np.cos(ang), r * np.sin(ang)]


def comb(rng, teeth):
    """A comb: a base strip and ``teeth`` teeth (vertical sides, slanted ends), x non-increasing along the top."""
    xs = np.sort(rng.uniform(0.0, 4.0, 2 * teeth + 1))[::-1]
    xs = np.unique(np.round(xs, 3))[::-1]
    top = []
    for i, x in enumerate(xs):
        hi = rng.uniform(0.6, 1.5)
        lo = rng.uniform(0.05, 0.4)
        top += [(x, hi), (x, lo)] if i % 2 else [(x, lo), (x, hi)]
    return np.array([(xs[-1], 0.0), (xs[0], 0.0)] + top[1:-1] + [(xs[-1], top[-1][1])])


def zigzag(rng, k):
    """A zigzag: a base and a top whose corners alternate between low and high, x strictly decreasing."""
    xs = np.linspace(4.0, 0.0, 2 * k + 1) + np.r_[0.0, rng.uniform(-0.6, 0.6, 2 * k - 1), 0.0] / k
    ys = np.where(np.arange(2 * k + 1) % 2 == 0, rng.uniform(0.6, 1.5, 2 * k + 1), rng.uniform(0.05, 0.4, 2 * k + 1))
    return np.r_[[[0.0, 0.0], [4.0, 0.0]], np.c_[xs, ys]]


def shoelace(p2):
    """Signed area of a 2D polygon (k, 2)."""
    x, y = p2[:, 0], p2[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def with_extra_corners(rng, p2, collinear, duplicates):
    """Corners inserted on random edges (collinear) and repeated corners, as a list of 2D positions plus
    the corner → position index (a repeated corner may reuse its point index or get its own copy)."""
    pts = [tuple(p) for p in p2]
    for _ in range(collinear):
        i = int(rng.integers(len(pts)))
        a, b = np.array(pts[i]), np.array(pts[(i + 1) % len(pts)])
        pts.insert(i + 1, tuple(a + rng.uniform(0.1, 0.9) * (b - a)))
    corners = list(range(len(pts)))
    for _ in range(duplicates):
        i = int(rng.integers(len(corners)))
        if rng.random() < 0.5:
            corners.insert(i + 1, corners[i])  # the same point index twice in a row
        else:
            pts.append(pts[corners[i]])
            corners.insert(i + 1, len(pts) - 1)  # a second point at the same position
    return np.array(pts), np.array(corners, np.int64)


def rotation(rng):
    """A random (3, 3) rotation."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def embed(rng, p2):
    """2D points (k, 2) put into a random plane of 3D (rotated, scaled, moved away from the origin)."""
    scale = rng.uniform(0.1, 10.0)
    return (np.c_[p2, np.zeros(len(p2))] * scale) @ rotation(rng).T + rng.uniform(-100, 100, 3), scale


def polygon(rng, kind, n, sliver, collinear, duplicates, reverse):
    """``(pts (k, 3), corners (c,) int64, area)``: a random polygon of the given kind in a random plane."""
    if kind == "convex":
        p2 = star(rng, n, 0.0)
    elif kind == "star":
        p2 = star(rng, n, 0.8)
    elif kind == "sorted":
        p2 = sorted_angles(rng, n)
    elif kind == "comb":
        p2 = comb(rng, max(1, n // 4))
    else:
        p2 = zigzag(rng, max(1, n // 3))
    p2 = p2 * [1.0, sliver]
    if reverse:
        p2 = p2[::-1]
    area = abs(shoelace(p2))
    p2, corners = with_extra_corners(rng, p2, collinear, duplicates)
    pts, scale = embed(rng, p2)
    return pts, corners, area * scale * scale


def csr(faces):
    """``(offsets (F + 1,), face_points (C,))`` of a list of corner index arrays."""
    sizes = np.array([len(f) for f in faces], np.int64)
    return np.r_[0, np.cumsum(sizes)].astype(np.int64), np.concatenate(faces).astype(np.int64)


def newell(pts):
    """(3,) twice the vector area of the polygon (k, 3)."""
    return np.cross(pts, np.roll(pts, -1, axis=0)).sum(axis=0)


def check_faces(points, offsets, fp, tris, tri_face, areas=None):
    """The contract: n - 2 triangles per face, grouped in face order, indices among the face's corners,
    oriented like the face's Newell normal; the unsigned areas add up to ``areas`` (F,) where given."""
    sizes = np.diff(offsets)
    assert tris.dtype == np.int64 and tri_face.dtype == np.int64 and tris.shape == (len(tri_face), 3)
    np.testing.assert_array_equal(tri_face, np.repeat(np.arange(len(sizes)), np.maximum(sizes - 2, 0)))
    for f in range(len(sizes)):
        corners = fp[offsets[f]:offsets[f + 1]]
        t = tris[tri_face == f]
        assert np.isin(t, corners).all()
        if len(corners) < 3:
            continue
        p = points[t]
        vec = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        nrm = newell(points[corners])
        length = np.linalg.norm(nrm)
        if length > 0:
            assert (vec @ nrm >= -1e-10 * length * length).all(), (vec @ nrm / length).min()
        if areas is not None:
            assert 0.5 * np.linalg.norm(vec, axis=1).sum() == pytest.approx(areas[f], rel=1e-9, abs=1e-300)


# ---------------------------------------------------------------------------------------------- properties

face_spec = st.tuples(
    st.sampled_from(["convex", "star", "sorted", "comb", "zigzag"]),
    st.integers(3, 40),  # corners before insertions
    st.sampled_from([1.0, 1.0, 0.3, 1e-2, 1e-4]),  # squash: 1e-4 is a nearly degenerate sliver
    st.integers(0, 4),  # collinear corners inserted
    st.integers(0, 3),  # repeated corners
    st.booleans(),  # clockwise in the plane
)


@settings(deadline=None, max_examples=150)
@given(specs=st.lists(face_spec, min_size=1, max_size=3), seed=st.integers(0, 2**32 - 1))
def test_random_polygons_are_covered_exactly_with_n_minus_2_triangles_facing_the_normal(specs, seed):
    rng = np.random.default_rng(seed)
    points, faces, areas = [], [], []
    base = 0
    for spec in specs:
        pts, corners, area = polygon(rng, *spec)
        points.append(pts)
        faces.append(corners + base)
        areas.append(area)
        base += len(pts)
    points = np.concatenate(points)
    offsets, fp = csr(faces)
    tris, tri_face = triangulate(points, offsets, fp)
    check_faces(points, offsets, fp, tris, tri_face, areas)


@settings(deadline=None, max_examples=60)
@given(n=st.integers(3, 30), seed=st.integers(0, 2**32 - 1), depth=st.floats(0.0, 0.9))
def test_one_polygon_gives_local_indices_and_the_polygons_area(n, seed, depth):
    rng = np.random.default_rng(seed)
    p2 = star(rng, n, depth)
    pts, scale = embed(rng, p2)
    t = triangulate_polygon(pts)
    assert t.shape == (n - 2, 3) and t.min() >= 0 and t.max() < n
    p = pts[t]
    vec = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert 0.5 * np.linalg.norm(vec, axis=1).sum() == pytest.approx(shoelace(p2) * scale**2, rel=1e-9)


@settings(deadline=None, max_examples=60)
@given(n_out=st.integers(6, 30), n_in=st.integers(3, 12), seed=st.integers(0, 2**32 - 1), same_index=st.booleans())
def test_random_keyholes_cover_the_ring_between_outer_and_hole(n_out, n_in, seed, same_index):
    # a star-shaped outer boundary and a convex hole around the origin, bridged by a radial slit from an
    # outer corner to a hole corner at the same angle: the slit ends are visited twice
    rng = np.random.default_rng(seed)
    outer = star(rng, n_out, 0.5)
    i = int(rng.integers(n_out))
    theta = np.arctan2(outer[i, 1], outer[i, 0])
    ang = theta + (np.arange(n_in) + np.r_[0.0, rng.uniform(-0.3, 0.3, n_in - 1)]) * 2 * np.pi / n_in
    hole = rng.uniform(0.05, 0.2) * np.c_[np.cos(ang), np.sin(ang)]  # counter-clockwise, hole[0] at theta
    p2 = np.r_[outer, hole]
    ring = [(i + k) % n_out for k in range(n_out)]
    back = [i] if same_index else [len(p2)]
    hole_cw = [n_out] + [n_out + k for k in range(n_in - 1, 0, -1)]
    again = [n_out] if same_index else [len(p2) + 1]
    if not same_index:
        p2 = np.r_[p2, outer[i:i + 1], hole[:1]]
    corners = np.array(ring + back + hole_cw + again, np.int64)
    pts, scale = embed(rng, p2)
    offsets, fp = csr([corners])
    tris, tri_face = triangulate(pts, offsets, fp)
    check_faces(pts, offsets, fp, tris, tri_face, [(shoelace(outer) - shoelace(hole)) * scale**2])


# ---------------------------------------------------------------------------------------------- explicit cases


def keyhole():
    """A 3×3 square with a 1×1 hole, bridged by a slit from the outer corner (0, 0) to the hole's (1, 1):
    both slit ends are visited twice (same point index). Area 8."""
    pts = np.array([[0, 0, 0], [3, 0, 0], [3, 3, 0], [0, 3, 0], [1, 1, 0], [1, 2, 0], [2, 2, 0], [2, 1, 0]], float)
    return pts, np.array([0, 1, 2, 3, 0, 4, 5, 6, 7, 4], np.int64)


def test_self_touching_keyhole_is_triangulated_without_raising():
    # the former ear clipper raised GeometryError on this face
    pts, corners = keyhole()
    offsets, fp = csr([corners])
    tris, tri_face = triangulate(pts, offsets, fp)
    check_faces(pts, offsets, fp, tris, tri_face, [8.0])


def test_keyhole_bridged_from_an_edge_with_copied_points_in_a_tilted_plane():
    # the slit leaves the outer boundary in the middle of its left edge; the slit ends are separate points
    p2 = np.array([[0, 0], [3, 0], [3, 3], [0, 3], [0, 1.5], [1, 1.5], [1, 2], [2, 2], [2, 1], [1, 1], [1, 1.5],
                   [0, 1.5]])
    rng = np.random.default_rng(7)
    pts, scale = embed(rng, p2)
    offsets, fp = csr([np.arange(len(p2))])
    tris, tri_face = triangulate(pts, offsets, fp)
    check_faces(pts, offsets, fp, tris, tri_face, [8.0 * scale**2])


def test_the_face_that_stopped_aging_no_longer_raises_and_keeps_its_area():
    # Mesh.triangulate used to raise GeometryError("cannot triangulate a self-intersecting face") here:
    # a concave roof face touching itself at one corner (two lobes meeting at the point (0, 0))
    pts = np.array([[0, 0, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1], [-1, -1, 1], [-0.5, -1, 1]], float)
    m = Mesh.from_faces(pts, [[0, 1, 2, 0, 3, 4, 5]])
    tris, tri_face = m.triangulate()
    check_faces(m.points, m.face_offsets, m.face_points, tris, tri_face, [1.0 + 1.25])


def test_self_intersecting_bowtie_does_not_raise():
    pts = np.array([[0, 0, 0], [1, 1, 0], [1, 0, 0], [0, 1, 0], [0.5, 1.5, 0]], float)
    offsets, fp = csr([np.arange(5)])
    tris, tri_face = triangulate(pts, offsets, fp)
    assert tris.shape == (3, 3) and (tri_face == 0).all() and np.isin(tris, fp).all()


def test_non_planar_quad_faces_its_newell_normal_either_way_round():
    pts = np.array([[0, 0, 0], [1, 0, 0.4], [1, 1, 0], [0, 1, 0.4]], float)
    for corners in ([0, 1, 2, 3], [1, 2, 3, 0], [3, 2, 1, 0]):
        offsets, fp = csr([np.array(corners)])
        tris, tri_face = triangulate(pts, offsets, fp)
        check_faces(pts, offsets, fp, tris, tri_face)
        p = pts[tris]
        assert (np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]) @ newell(pts[corners]) > 0).all()


def test_non_planar_concave_face_takes_the_diagonal_its_first_corner_cannot():
    # a dart (arrowhead) fanned from a tip next to its notch would fold over; one tip is lifted
    pts = np.array([[0, 0, 0], [0.5, 1, 0.3], [1, 0, 0], [0.5, 0.4, 0]], float)
    offsets, fp = csr([np.arange(4)])
    assert concave_faces(pts, offsets, fp)[0]
    tris, tri_face = triangulate(pts, offsets, fp)
    check_faces(pts, offsets, fp, tris, tri_face)
    assert all({1, 3} <= set(t) for t in tris.tolist())  # the diagonal from the notch to the far tip


def test_all_collinear_face_gives_degenerate_triangles():
    pts = np.array([[0, 0, 0], [1, 1, 1], [2, 2, 2], [3, 3, 3], [1.5, 1.5, 1.5]], float)
    offsets, fp = csr([np.arange(5)])
    tris, tri_face = triangulate(pts, offsets, fp)
    check_faces(pts, offsets, fp, tris, tri_face, [0.0])
    assert triangulate_polygon(pts).shape == (3, 3)


def test_points_that_are_not_finite_do_not_raise():
    pts = np.array([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0], [0, 1, 0], [0.5, 0.5, np.inf]], float)
    offsets, fp = csr([np.arange(5)])
    tris, tri_face = triangulate(pts, offsets, fp)
    assert tris.shape == (3, 3) and (tri_face == 0).all()
    assert triangulate_polygon(pts).shape == (3, 3)


def test_mixed_mesh_keeps_face_order_and_mesh_triangulate_delegates():
    rng = np.random.default_rng(3)
    l_shape = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], float)
    parts = [np.array([[0, 0], [1, 0], [0, 1]], float),  # triangle
             np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float),  # quad
             l_shape[[1, 2, 3, 4, 5, 0]],  # concave, its fan folds over: ear-clipped
             np.array([[0, 0], [1, 0]], float),  # two corners: no triangle
             np.array([[0, 0], [0.5, 0], [1, 0], [1, 1], [1, 1], [0, 1]], float),  # collinear and repeated
             l_shape]  # concave, but its fan from (0, 0) is right: kept
    areas = [0.5, 1.0, 3.0, 0.0, 1.0, 3.0]
    points, faces, base = [], [], 0
    for i, p2 in enumerate(parts):
        pts, scale = embed(rng, p2)
        points.append(pts)
        faces.append(np.arange(len(p2)) + base)
        areas[i] *= scale**2
        base += len(p2)
    points = np.concatenate(points)
    offsets, fp = csr(faces)
    tris, tri_face = triangulate(points, offsets, fp)
    check_faces(points, offsets, fp, tris, tri_face, areas)
    m = Mesh(points, offsets, fp, np.zeros(len(faces), np.int32), [""], np.full(len(faces), -1, np.int64))
    mt, mf = m.triangulate()
    np.testing.assert_array_equal(mt, tris)
    np.testing.assert_array_equal(mf, tri_face)
    np.testing.assert_array_equal(m._concave_faces(), [False, False, True, False, False, True])


def test_empty_input():
    tris, tri_face = triangulate(np.zeros((0, 3)), np.zeros(1, np.int64), np.zeros(0, np.int64))
    assert tris.shape == (0, 3) and tri_face.shape == (0,)
    assert triangulate_polygon(np.zeros((2, 3))).shape == (0, 3)


def test_large_concave_polygon_through_the_cached_ears():
    # more corners than the small-polygon path handles: exercises the cached ears
    rng = np.random.default_rng(11)
    p2 = sorted_angles(rng, 300)
    pts, scale = embed(rng, p2)
    t = triangulate_polygon(pts)
    p = pts[t]
    vec = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert t.shape == (298, 3)
    assert (vec @ newell(pts) >= 0).all()
    assert 0.5 * np.linalg.norm(vec, axis=1).sum() == pytest.approx(shoelace(p2) * scale**2, rel=1e-9)


def test_many_faces_across_blocks_match_the_per_face_triangulation():
    # enough quads and hexagons for several blocks of the vectorized fan check; some of each are concave
    rng = np.random.default_rng(5)
    sizes = rng.permutation(np.r_[np.full(9000, 4), np.full(3000, 6)])
    offsets = np.r_[0, np.cumsum(sizes)].astype(np.int64)
    face = np.repeat(np.arange(len(sizes)), sizes)
    k = np.arange(offsets[-1]) - offsets[face]
    n = sizes[face]
    ang = (k + rng.uniform(-0.3, 0.3, len(k))) * 2 * np.pi / n
    bent = rng.random(len(sizes)) < 0.3
    r = np.where(bent[face], rng.uniform(0.1, 1.0, len(k)), 1.0)
    p2 = np.c_[r * np.cos(ang), r * np.sin(ang)]
    x, y = p2[:, 0], p2[:, 1]
    nxt = np.where(k + 1 < n, np.arange(len(k)) + 1, offsets[face])
    areas = 0.5 * np.bincount(face, x * y[nxt] - x[nxt] * y)  # shoelace per face
    rots = np.stack([rotation(rng) for _ in range(16)])
    points = np.einsum("cij,cj->ci", rots[face % 16], np.c_[p2, np.zeros(len(p2))]) + rng.uniform(-9, 9, 3)
    fp = np.arange(offsets[-1], dtype=np.int64)
    tris, tri_face = triangulate(points, offsets, fp)
    np.testing.assert_array_equal(tri_face, np.repeat(np.arange(len(sizes)), sizes - 2))
    # indices stay in their face (here: the face's corner range)
    assert (tris >= offsets[tri_face, None]).all() and (tris < offsets[tri_face + 1, None]).all()
    p = points[tris]
    vec = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    m = Mesh(points, offsets, fp, np.zeros(len(sizes), np.int32), [""], np.full(len(sizes), -1, np.int64))
    nrm = m.vector_areas()
    assert (np.einsum("ij,ij->i", vec, nrm[tri_face]) >= -1e-10 * np.einsum("ij,ij->i", nrm, nrm)[tri_face]).all()
    got = np.bincount(tri_face, 0.5 * np.linalg.norm(vec, axis=1), minlength=len(sizes))
    np.testing.assert_allclose(got, areas, rtol=1e-9)
    concave = concave_faces(points, offsets, fp)
    assert concave.sum() > 500
    robust = 0
    for f in np.flatnonzero(concave)[:50]:  # concave faces keep a right fan or get triangulate_polygon's
        n = int(sizes[f])
        fan = np.stack([np.zeros(n - 2, np.int64), np.arange(1, n - 1), np.arange(2, n)], 1) + offsets[f]
        own = triangulate_polygon(points[offsets[f]:offsets[f + 1]]) + offsets[f]
        mine = tris[tri_face == f]
        assert np.array_equal(mine, fan) or np.array_equal(mine, own)
        robust += not np.array_equal(mine, fan)
    assert robust > 10


@pytest.mark.parametrize("case", ["keyhole", "lobes"])
def test_grammar_convex_pieces_of_self_touching_faces_cover_them(case):
    from core.grammar.split import convex_pieces

    if case == "keyhole":
        pts, corners = keyhole()
        area = 8.0
    else:
        pts = np.array([[0, 0, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1], [-1, -1, 1], [-0.5, -1, 1]], float)
        corners, area = np.array([0, 1, 2, 0, 3, 4, 5]), 2.25
    m = Mesh.from_faces(pts, [corners.tolist()])
    work, origin = convex_pieces(m, np.array([0]))
    assert (origin == 0).all() and not work._concave_faces().any()
    assert work.areas().sum() == pytest.approx(area)
    fp = work.face_points
    assert (fp != fp[work.next_corner()]).all()  # no zero-length edge


def test_rain_cast_triangles_are_the_triangulators_in_int32():
    from core.simulation.rain_cast import mesh_triangles

    pts = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [1, 1, 0], [1, 2, 0], [0, 2, 0], [0.5, 0.5, 1],
                    [1, 0.4, 0], [1, 2, 0]], float)
    # a dart fanned from the tip beside its notch and the L-shape from a corner whose fan folds over
    # (rain_cast used to fan quads unchecked), a triangle, a face of two corners
    faces = [[1, 8, 0, 7], [1, 2, 3, 4, 5, 0], [0, 1, 6], [3, 4]]
    m = Mesh.from_faces(pts, faces)
    tris, tri_face = mesh_triangles(m)
    want, want_face = m.triangulate()
    assert tris.dtype == np.int32 and tri_face.dtype == np.int32
    np.testing.assert_array_equal(tris, want)
    np.testing.assert_array_equal(tri_face, want_face)
    check_faces(m.points, m.face_offsets, m.face_points, want, want_face, [1.6, 3.0, 5**0.5 / 2, 0.0])
