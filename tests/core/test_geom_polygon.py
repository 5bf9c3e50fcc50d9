"""core.geom.polygon: Newell vector areas, unit normals and polygon areas of CSR faces."""

import numpy as np

from core.geom import polygon
from core.geom.csr import offsets_of


def test_newell_vectors_match_a_per_face_loop_and_the_blocks_change_nothing(monkeypatch):
    rng = np.random.default_rng(1)
    sizes = rng.integers(0, 9, 300)
    pts = rng.normal(size=(200, 3))
    fp = rng.integers(0, 200, int(sizes.sum()))
    off = offsets_of(sizes)
    expected = np.zeros((len(sizes), 3))
    for f in range(len(sizes)):
        c = pts[fp[off[f]:off[f + 1]]]
        for k in range(len(c)):
            expected[f] += np.cross(c[k], c[(k + 1) % len(c)])
    got = polygon.vector_areas(pts, fp, off)
    assert np.allclose(got, expected, rtol=0, atol=1e-12)
    monkeypatch.setattr(polygon, "_BLOCK", 7)  # many blocks
    assert np.array_equal(polygon.vector_areas(pts, fp, off), got)


def test_unit_square_triangle_and_degenerate_faces():
    pts = np.array([(0, 0, 0), (2, 0, 0), (2, 2, 0), (0, 2, 0), (0, 0, 1), (0, 0, 2)], float)
    fp = np.array([0, 1, 2, 3, 0, 3, 2, 0, 4, 5])  # a 2×2 square up, a triangle down, a collinear triangle
    off = np.array([0, 4, 7, 10])
    assert polygon.areas(pts, fp, off).tolist() == [4.0, 2.0, 0.0]
    assert polygon.normals(pts, fp, off).tolist() == [[0, 0, 1], [0, 0, -1], [0, 0, 0]]
    empty = polygon.vector_areas(pts, np.zeros(0, np.int64), np.zeros(1, np.int64))
    assert empty.shape == (0, 3)
    assert polygon.unit(np.array([[3.0, 4.0, 0.0], [0, 0, 0]])).tolist() == [[0.6, 0.8, 0.0], [0, 0, 0]]
