"""core.mesh basics (normals, areas, centroids, frames, triangulation, weld, subset, merge) and core.meshio."""

import numpy as np
import pytest
from grammar_util import signed_volume

from core.errors import ProcAgeError
from core.mesh import Mesh, merge
from core.meshio import read_obj, read_ply, write_ply

UNIT_BOX_FACES = ((0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5))


def unit_box(size=(1.0, 1.0, 1.0)):
    i = np.arange(8)
    pts = np.stack([(i & 1) > 0, (i & 2) > 0, (i & 4) > 0], 1) * np.asarray(size, float)
    return Mesh.from_faces(pts, UNIT_BOX_FACES, symbol="box")


L_SHAPE = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [1, 1, 0], [1, 2, 0], [0, 2, 0]], float)


def test_box_normals_areas_centroids():
    m = unit_box((2.0, 3.0, 4.0))
    n = m.normals()
    np.testing.assert_allclose(n, [[0, 0, -1], [0, 0, 1], [0, -1, 0], [0, 1, 0], [-1, 0, 0], [1, 0, 0]])
    np.testing.assert_allclose(m.areas(), [6, 6, 8, 8, 12, 12])
    np.testing.assert_allclose(m.centroids()[1], [1.0, 1.5, 4.0])
    assert signed_volume(m) == pytest.approx(24.0)


def test_frames_are_right_handed_with_x_horizontal():
    m = unit_box()
    x, y, n = m.frames()
    np.testing.assert_allclose(np.cross(x, y), n, atol=1e-12)
    vertical = np.abs(n[:, 2]) < 0.5
    assert np.allclose(x[vertical, 2], 0) and np.allclose(y[vertical], [0, 0, 1])
    # front face (normal -Y) seen from outside: x points to +X (right)
    np.testing.assert_allclose(x[2], [1, 0, 0])
    # north face (normal +Y): x points to -X
    np.testing.assert_allclose(x[3], [-1, 0, 0])


def test_sloped_face_frame_runs_up_the_slope():
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 1], [0, 1, 1]], float)
    m = Mesh.from_faces(pts, [[0, 1, 2, 3]])
    x, y, n = m.frames()
    np.testing.assert_allclose(x[0], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(y[0], np.array([0, 1, 1]) / np.sqrt(2), atol=1e-12)


@pytest.mark.parametrize("normal_axis", [0, 1, 2])
@pytest.mark.parametrize("flip", [False, True])
def test_concave_faces_triangulate_in_every_orientation(normal_axis, flip):
    # the L-shape put into the plane perpendicular to each axis, both windings
    perm = {2: [0, 1, 2], 0: [2, 0, 1], 1: [1, 2, 0]}[normal_axis]
    pts = L_SHAPE[:, perm]
    m = Mesh.from_faces(pts, [list(range(6))])
    if flip:
        m = m.flipped()
    tris, tri_face = m.triangulate()
    assert len(tris) == 4 and (tri_face == 0).all()
    p = m.points[tris]
    tri_n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    # every triangle has the face's orientation and the areas add up to the polygon's (3)
    assert (tri_n @ m.normals()[0] > 0).all()
    assert 0.5 * np.linalg.norm(tri_n, axis=1).sum() == pytest.approx(3.0)
    assert m.areas()[0] == pytest.approx(3.0)


def test_weld_and_drop_repeated_corners():
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 1, 1e-9], [0, 1, 0]], float)
    m = Mesh.from_faces(pts, [[0, 1, 2, 3, 4]])
    w = m.weld(1e-6)
    assert w.n_points == 4 and w.face_sizes().tolist() == [4]


def test_subset_and_merge_keep_symbols_and_attrs():
    a = unit_box()
    a.attrs["part"] = np.arange(6, dtype=np.int64)
    b = unit_box()
    b.symbols = ["other"]
    sub = a.subset(np.array([1, 0, 1, 0, 0, 0], bool))
    assert sub.n_faces == 2 and sub.attrs["part"].tolist() == [0, 2]
    m = merge([sub, b])
    assert m.n_faces == 8 and m.symbols == ["box", "other"]
    assert m.face_symbols().tolist() == ["box"] * 2 + ["other"] * 6
    assert m.attrs["part"].tolist() == [0, 2] + [-1] * 6


def test_subset_does_not_share_the_symbol_table():
    a = unit_box()
    sub = a.subset(np.array([1, 0, 0, 0, 0, 0], bool))
    sub.symbol_id("new")
    assert a.symbols == ["box"]


def test_flipped_reverses_normals():
    m = unit_box()
    np.testing.assert_allclose(m.flipped().normals(), -m.normals())
    assert signed_volume(m.flipped()) == pytest.approx(-1.0)


# ---------------------------------------------------------------------------------------------- meshio
def test_ply_round_trip_keeps_geometry_symbols_and_facades(tmp_path):
    m = merge([unit_box(), Mesh.from_faces(L_SHAPE + [0, 0, 3], [list(range(6))], symbol="door wall")])
    m.facade = np.arange(m.n_faces, dtype=np.int64)
    path = tmp_path / "m.ply"
    write_ply(str(path), m)
    r = read_ply(str(path))
    np.testing.assert_array_equal(r.points, m.points)
    np.testing.assert_array_equal(r.face_offsets, m.face_offsets)
    np.testing.assert_array_equal(r.face_points, m.face_points)
    assert r.symbols == m.symbols
    np.testing.assert_array_equal(r.symbol, m.symbol)
    np.testing.assert_array_equal(r.facade, m.facade)


def test_read_ascii_ply_with_mixed_face_sizes_and_extra_properties(tmp_path):
    text = """ply
format ascii 1.0
element vertex 5
property float x
property float y
property float z
property uchar red
element face 2
property uchar flags
property list uchar int vertex_indices
property int symbol
end_header
0 0 0 1
1 0 0 2
1 1 0 3
0 1 0 4
0.5 0.5 1 5
7 4 0 1 2 3 0
9 3 0 1 4 0
"""
    path = tmp_path / "a.ply"
    path.write_text(text)
    r = read_ply(str(path))
    assert r.n_points == 5 and r.face_sizes().tolist() == [4, 3]
    assert r.face_points.tolist() == [0, 1, 2, 3, 0, 1, 4]
    np.testing.assert_allclose(r.points[4], [0.5, 0.5, 1.0])


def test_read_binary_ply_with_uchar_counts(tmp_path):
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 1]], "<f4")
    head = (b"ply\nformat binary_little_endian 1.0\nelement vertex 5\nproperty float x\nproperty float y\n"
            b"property float z\nelement face 3\nproperty list uchar int vertex_indices\nproperty short tag\n"
            b"end_header\n")
    body = pts.tobytes()
    for face, tag in (([0, 1, 2, 3], 5), ([0, 1, 4], 6), ([1, 2, 4], 7)):
        body += np.uint8(len(face)).tobytes() + np.array(face, "<i4").tobytes() + np.int16(tag).tobytes()
    path = tmp_path / "b.ply"
    path.write_bytes(head + body)
    r = read_ply(str(path))
    assert r.face_sizes().tolist() == [4, 3, 3]
    assert r.face_points.tolist() == [0, 1, 2, 3, 0, 1, 4, 1, 2, 4]


def test_read_obj_with_groups_slashes_and_negative_indices(tmp_path):
    text = """# a quad and a triangle
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
g glass
f 1/1/1 2/2/1 3/3/1 4/4/1
usemtl frame
f -4 -3 -1
"""
    path = tmp_path / "m.obj"
    path.write_text(text)
    r = read_obj(str(path))
    assert r.face_sizes().tolist() == [4, 3]
    assert r.face_points.tolist() == [0, 1, 2, 3, 0, 1, 3]
    assert r.face_symbols().tolist() == ["glass", "frame"]


@pytest.mark.parametrize("content", [b"not a ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                                     b"property float y\nproperty float z\nend_header\n0 0\n"])
def test_bad_ply_is_a_procage_error(tmp_path, content):
    path = tmp_path / "bad.ply"
    path.write_bytes(content)
    with pytest.raises(ProcAgeError, match="bad.ply"):
        read_ply(str(path))


def test_bad_obj_line_names_the_line(tmp_path):
    path = tmp_path / "bad.obj"
    path.write_text("v 0 0 0\nv 1 0\n")
    with pytest.raises(ProcAgeError, match="line 2"):
        read_obj(str(path))


def test_missing_file_is_a_procage_error(tmp_path):
    with pytest.raises(ProcAgeError):
        read_ply(str(tmp_path / "nope.ply"))
    with pytest.raises(ProcAgeError):
        read_obj(str(tmp_path / "nope.obj"))
