"""Mass modeling: solids are closed with outward normals; transforms; roofs of every type; component split."""

import numpy as np
import pytest
from grammar_util import run, signed_volume
from hypothesis import given, settings
from hypothesis import strategies as st

from core.errors import ProblemList
from core.grammar.component import orientation_labels


def assert_closed(mesh):
    """Every directed edge of the welded surface is matched by its reverse: closed and consistently wound."""
    w = mesh.weld(1e-7)
    a = w.face_points
    b = w.face_points[w.next_corner()]
    fwd = set(zip(a.tolist(), b.tolist()))
    assert len(fwd) == len(a), "an edge is used twice in the same direction"
    assert all((y, x) in fwd for x, y in fwd), "open boundary"


def assert_outward(mesh):
    """Closed, and each part's signed volume is positive (normals point out)."""
    for p in np.unique(mesh.attrs["part"]):
        solid = mesh.subset(mesh.attrs["part"] == p)
        assert_closed(solid)
        assert signed_volume(solid) > 0


def test_box_is_a_closed_solid_with_outward_normals():
    m = run({"type": "box", "size": [5, 4, 2.6], "position": [1, 2, 3], "symbol": "house"}).mesh
    assert m.n_faces == 6 and set(m.face_symbols()) == {"house"}
    assert_outward(m)
    assert signed_volume(m) == pytest.approx(52.0)
    lo, hi = m.bounds()
    assert lo.tolist() == [1, 2, 3] and hi.tolist() == [6, 6, 5.6]
    assert m.attrs["part"].tolist() == [0] * 6 and m.attrs["floor"].tolist() == [-1] * 6


def test_each_solid_gets_its_own_part():
    m = run({"type": "box"}, {"type": "cylinder", "position": [10, 0, 0]},
            {"type": "extrude", "footprint": [20, 0, 25, 0, 25, 5]}).mesh
    assert sorted(np.unique(m.attrs["part"]).tolist()) == [0, 1, 2]
    assert_outward(m)


def test_cylinder_volume_and_faces():
    m = run({"type": "cylinder", "radius": 2.0, "height": 3.0, "segments": 8}).mesh
    assert m.n_faces == 10
    assert signed_volume(m) == pytest.approx(0.5 * 8 * 4 * np.sin(2 * np.pi / 8) * 3)
    assert_outward(m)
    # with a multiple of 4 segments the first side faces -Y
    np.testing.assert_allclose(m.normals()[0], [0, -1, 0], atol=1e-12)


@pytest.mark.parametrize("footprint, area", [
    ([0, 0, 4, 0, 4, 1, 1, 1, 1, 3, 0, 3], 6.0),  # L, counter-clockwise
    ([0, 3, 1, 3, 1, 1, 4, 1, 4, 0, 0, 0], 6.0),  # the same L, clockwise
    ([0, 0, 6, 0, 6, 4, 4, 4, 4, 2, 2, 2, 2, 4, 0, 4], 20.0),  # U
])
def test_concave_footprint_extrusion(footprint, area):
    m = run({"type": "extrude", "footprint": footprint, "height": 2.0}).mesh
    assert_outward(m)
    assert signed_volume(m) == pytest.approx(2 * area)
    caps = np.abs(m.normals()[:, 2]) > 0.5
    assert m.areas()[caps].tolist() == pytest.approx([area, area])
    tris, tri_face = m.triangulate()
    p = m.points[tris]
    tn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    # cap triangles: orientation of their face, areas add up to the footprint
    for f in np.flatnonzero(caps):
        t = tn[tri_face == f]
        assert (t @ m.normals()[f] > 0).all()
        assert 0.5 * np.linalg.norm(t, axis=1).sum() == pytest.approx(area)


def test_self_intersecting_footprint_is_refused():
    with pytest.raises(ProblemList, match=r"nodes\[0\].footprint.*simple polygon"):
        run({"type": "extrude", "footprint": [0, 0, 2, 2, 2, 0, 0, 2]})


# ---------------------------------------------------------------------------------------------- transforms
def test_scale_translate_copy_keep_the_original():
    m = run({"type": "box", "size": [1, 1, 1], "symbol": "footprint"},
            {"type": "scale", "input": "footprint", "factors": [6, 12, 9], "copy": True, "symbol": "block"},
            {"type": "translate", "input": "block", "offset": [1, 2, 3]}).mesh
    fp = m.subset(m.select("footprint"))
    block = m.subset(m.select("block"))
    assert fp.bounds()[1].tolist() == [1, 1, 1]
    assert block.bounds()[0].tolist() == [1, 2, 3] and block.bounds()[1].tolist() == [7, 14, 12]
    assert set(fp.attrs["part"].tolist()) != set(block.attrs["part"].tolist())
    assert_outward(m)


def test_rotate_about_the_centre_and_mirror():
    m = run({"type": "box", "size": [4, 2, 1]},
            {"type": "rotate", "input": "building", "angles": [0, 0, 90], "pivot": "center"}).mesh
    lo, hi = m.bounds()
    np.testing.assert_allclose(lo, [1, -1, 0], atol=1e-12)
    np.testing.assert_allclose(hi, [3, 3, 1], atol=1e-12)
    assert_outward(m)
    mirrored = run({"type": "box", "size": [4, 2, 1]},
                   {"type": "scale", "input": "building", "factors": [-1, 1, 1]}).mesh
    assert_outward(mirrored)
    assert mirrored.bounds()[0][0] == pytest.approx(-4.0)


def test_transforms_work_per_part():
    m = run({"type": "box", "size": [1, 1, 1]}, {"type": "box", "size": [1, 1, 1], "position": [5, 0, 0]},
            {"type": "scale", "input": "building", "factors": [2, 2, 2]}).mesh
    for p, x0 in ((0, 0.0), (1, 5.0)):
        lo, hi = m.subset(m.attrs["part"] == p).bounds()
        assert lo.tolist() == [x0, 0, 0] and hi.tolist() == [x0 + 2, 2, 2]


def test_primitive_replaces_a_scope_by_a_fitted_cylinder():
    m = run({"type": "box", "size": [4, 2, 3], "symbol": "scope"},
            {"type": "primitive", "input": "scope", "shape": "cylinder", "segments": 32, "symbol": "tower"}).mesh
    assert set(m.face_symbols()) == {"tower"} and m.n_faces == 34
    lo, hi = m.bounds()
    np.testing.assert_allclose(lo, [0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(hi, [4, 2, 3], atol=1e-12)
    assert_outward(m)


def test_delete():
    m = run({"type": "box", "symbol": "a"}, {"type": "box", "symbol": "b", "position": [9, 0, 0]},
            {"type": "delete", "input": "a"}).mesh
    assert set(m.face_symbols()) == {"b"} and m.n_faces == 6


# ---------------------------------------------------------------------------------------------- roofs
BOX = {"type": "box", "size": [6, 4, 3], "symbol": "house"}
ROOF_VOLUME = {
    # box 6 x 4 x 3, pitch 45 (tan = 1) along the 4 m width: ridge height 2 (shed: 4)
    "gable": 6 * 4 * 2 / 2,
    "hip": 2 * 4 / 6 * (3 * 6 - 4),
    "shed": 6 * 4 * 4 / 2,
    "pyramid": 6 * 4 * 2 / 3,
}


@pytest.mark.parametrize("kind", ["gable", "hip", "shed", "pyramid"])
def test_roofs_close_the_box_with_outward_normals(kind):
    m = run(BOX, {"type": "roof", "input": "house", "kind": kind, "pitch": 45}).mesh
    assert_outward(m)
    assert signed_volume(m) == pytest.approx(72 + ROOF_VOLUME[kind])
    assert m.attrs["part"].tolist() == [0] * m.n_faces


@pytest.mark.parametrize("kind", ["gable", "hip", "shed", "pyramid"])
def test_roof_overhang_adds_the_eaves_underside(kind):
    m = run(BOX, {"type": "roof", "input": "house", "kind": kind, "pitch": 45, "overhang": 0.5}).mesh
    assert_outward(m)
    # the overhang runs in the roof plane: 0.5 cos 45 out, 0.5 sin 45 down (on the shed's high side it rises)
    oc = 0.5 * np.cos(np.radians(45))
    lo, hi = m.subset(m.select("roof")).bounds()
    assert lo[2] == pytest.approx(3 - oc)
    plain = run(BOX, {"type": "roof", "input": "house", "kind": kind, "pitch": 45}).mesh
    if kind in ("hip", "pyramid"):  # eaves all round: a sheet in the roof planes, no volume added
        assert signed_volume(m) == pytest.approx(signed_volume(plain))
    else:  # the gable ends (shed sides) reach out horizontally: a wedge under the rake
        assert signed_volume(m) > signed_volume(plain)
    if kind == "hip":
        np.testing.assert_allclose([lo[0], lo[1], hi[0], hi[1]], [-oc, -oc, 6 + oc, 4 + oc])
        assert hi[2] == pytest.approx(5.0)  # the ridge stays at half the width × tan 45 above the wall


def test_roof_overhang_in_the_roof_plane_cga_numbers():
    # a 6 m wide house at 30° with a 0.5 m overhang: the ridge 1.73 m above the 3 m wall top, the eaves at 2.75
    m = run({"type": "box", "size": [10, 6, 3], "symbol": "house"},
            {"type": "roof", "input": "house", "kind": "gable", "pitch": 30, "overhang": 0.5}).mesh
    assert_outward(m)
    lo, hi = m.subset(m.select("roof")).bounds()
    assert hi[2] - 3 == pytest.approx(3 * np.tan(np.radians(30)))  # 1.732
    assert lo[2] == pytest.approx(2.75)
    np.testing.assert_allclose([lo[1], hi[1]], [-0.5 * np.cos(np.radians(30)), 6 + 0.5 * np.cos(np.radians(30))])
    np.testing.assert_allclose([lo[0], hi[0]], [-0.5, 10.5])  # along the ridge the gable ends reach out 0.5
    # every roof plane keeps the pitch
    roof = m.subset(m.select("roof"))
    up = roof.normals()[:, 2]
    slopes = np.degrees(np.arccos(up[up > 0.1]))
    np.testing.assert_allclose(slopes, 30.0, atol=1e-9)


def comp_labels(mesh, symbol="roof"):
    """{label: count} of the component split of the faces of ``symbol``."""
    from core.grammar.component import LABELS

    lab = orientation_labels(mesh.normals()[mesh.select(symbol)])
    return {LABELS[k]: int((lab == k).sum()) for k in np.unique(lab)}


def test_component_split_of_a_box():
    m = run(BOX, {"type": "component_split", "input": "house", "top": "t", "bottom": "b", "front": "f",
                  "back": "k", "left": "l", "right": "r"}).mesh
    names = m.face_symbols().tolist()
    assert sorted(names) == ["b", "f", "k", "l", "r", "t"]
    n = m.normals()
    expect = {"t": [0, 0, 1], "b": [0, 0, -1], "f": [0, -1, 0], "k": [0, 1, 0], "l": [-1, 0, 0], "r": [1, 0, 0]}
    for name, normal in zip(names, n):
        np.testing.assert_allclose(normal, expect[name], atol=1e-12)
    assert sorted(m.facade.tolist()) == list(range(6))


def test_component_split_side_fallback_and_heading():
    m = run(BOX, {"type": "component_split", "input": "house", "front": "street", "side": "wall", "top": "flat"}).mesh
    assert m.symbol_counts() == {"house": 1, "street": 1, "wall": 3, "flat": 1}
    turned = run(BOX, {"type": "component_split", "input": "house", "heading": 90, "front": "street"}).mesh
    # turned by 90 degrees the front faces +X
    np.testing.assert_allclose(turned.normals()[turned.select("street")][0], [1, 0, 0], atol=1e-12)


@pytest.mark.parametrize("kind, labels", [
    ("gable", {"front": 1, "back": 1, "left": 1, "right": 1}),  # pitch 70: steep slopes are walls
    ("hip", {"front": 1, "back": 1, "left": 1, "right": 1}),
    ("shed", {"front": 1, "back": 1, "left": 1, "right": 1}),
    ("pyramid", {"front": 1, "back": 1, "left": 1, "right": 1}),
])
def test_component_split_labels_of_steep_roofs(kind, labels):
    m = run(BOX, {"type": "roof", "input": "house", "kind": kind, "pitch": 70}).mesh
    assert comp_labels(m) == labels


@pytest.mark.parametrize("kind, labels", [
    ("gable", {"top": 2, "left": 1, "right": 1}),
    ("hip", {"top": 4}),
    ("shed", {"top": 1, "front": 1, "left": 1, "right": 1}),
    ("pyramid", {"top": 4}),
])
def test_component_split_labels_of_roofs(kind, labels):
    m = run(BOX, {"type": "roof", "input": "house", "kind": kind, "pitch": 30, "ridge": "long"}).mesh
    assert comp_labels(m) == labels


def test_the_pointy_roof_by_extrude_and_collapse():
    m = run({"type": "box", "size": [5, 4, 2.6], "symbol": "house"},
            {"type": "roof_extrude", "input": "house", "height": 1.2, "inset": 0.3, "collapse": "short"}).mesh
    assert_outward(m)
    roof = m.subset(m.select("roof"))
    assert roof.face_sizes().tolist() == [4, 3, 4, 3]
    # ridge along X from x = 0.3 to 4.7 at y = 2, z = 3.8
    top = roof.points[roof.points[:, 2] > 3.7]
    np.testing.assert_allclose(sorted(top[:, 0]), [0.3, 4.7])
    np.testing.assert_allclose(top[:, 1:], [[2.0, 3.8]] * 2)
    # a prismatoid: base 5 x 4, ridge 4.4 long, height 1.2 → h W / 6 (2 L + ridge)
    assert signed_volume(m) == pytest.approx(52 + 1.2 * 4 / 6 * (2 * 5 + 4.4))
    assert comp_labels(m) == {"top": 2, "left": 1, "right": 1}


@pytest.mark.parametrize("collapse, sizes", [("long", [3, 4, 3, 4]), ("all", [3, 3, 3, 3]), ("none", [4, 4, 4, 4, 4])])
def test_extrude_collapse_variants(collapse, sizes):
    m = run({"type": "box", "size": [5, 4, 2.6], "symbol": "house"},
            {"type": "roof_extrude", "input": "house", "height": 1.0, "inset": 0.5, "collapse": collapse}).mesh
    assert_outward(m)
    assert m.subset(m.select("roof")).face_sizes().tolist() == sizes


def test_roof_extrude_on_a_polygon_top():
    m = run({"type": "cylinder", "radius": 2, "height": 3, "segments": 12},
            {"type": "roof_extrude", "input": "building", "height": 1.0, "inset": 0.2, "collapse": "all"}).mesh
    assert_outward(m)


def test_roof_on_a_cylinder_is_a_cone_and_gable_needs_a_ridge():
    m = run({"type": "cylinder", "radius": 2, "height": 3, "segments": 12},
            {"type": "roof", "input": "building", "kind": "pyramid", "pitch": 40}).mesh
    assert_outward(m)
    with pytest.raises(ProblemList, match=r"nodes\[1\].input.*ridge for a gable roof"):
        run({"type": "cylinder"}, {"type": "roof", "input": "building", "kind": "gable"})


COMP_ALL = {"type": "component_split", "input": "house", "top": "t", "bottom": "b", "front": "f", "back": "k",
            "left": "l", "right": "r"}


def test_component_split_labels_in_the_rotated_scope():
    # a box rotated 50° keeps its labels: front→front, back→back, left→left, right→right (issue 12)
    plain = run(BOX, COMP_ALL).mesh
    turned = run(BOX, {"type": "rotate", "input": "house", "angles": [0, 0, 50]}, COMP_ALL).mesh
    c, s = np.cos(np.radians(50)), np.sin(np.radians(50))
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    for name in "tbfklr":
        want = rot @ plain.normals()[plain.select(name)][0]
        np.testing.assert_allclose(turned.normals()[turned.select(name)][0], want, atol=1e-12)
    # the node's own heading turns the frame further
    again = run(BOX, {"type": "rotate", "input": "house", "angles": [0, 0, 50]}, dict(COMP_ALL, heading=-50)).mesh
    np.testing.assert_allclose(again.normals()[again.select("f")][0], [-c, -s, 0.0], atol=1e-12)


def test_component_split_of_an_extruded_lot_follows_its_first_edge():
    # a lot whose first edge runs north-east: that edge's wall is the front
    fp = [0, 0, 4, 4, 1, 7, -3, 3]
    m = run({"type": "extrude", "footprint": fp, "height": 3, "symbol": "house"}, COMP_ALL).mesh
    np.testing.assert_allclose(m.normals()[m.select("f")][0], np.array([1, -1, 0]) / np.sqrt(2), atol=1e-12)
    # the same lot given clockwise from the same corner: its first edge is the west one, whose wall is the front
    cw = run({"type": "extrude", "footprint": [0, 0, -3, 3, 1, 7, 4, 4], "height": 3, "symbol": "house"},
             COMP_ALL).mesh
    np.testing.assert_allclose(cw.normals()[cw.select("f")][0], np.array([-1, -1, 0]) / np.sqrt(2), atol=1e-12)


def test_component_split_side_is_all_but_horizontal():
    # a 30° and a 50° gable: side takes the sloped planes and the gable ends, never the bottom
    for pitch, top in ((30, 2), (50, 0)):
        m = run(BOX, {"type": "roof", "input": "house", "kind": "gable", "pitch": pitch},
                {"type": "component_split", "input": ["house", "roof"], "side": "s", "top": "t"}).mesh
        assert m.symbol_counts() == {"house": 1, "s": 8 - top, **({"t": top} if top else {})}
    # a 50° roof plane is not top (CGA: the largest normal component decides)
    m = run(BOX, {"type": "roof", "input": "house", "kind": "gable", "pitch": 50})
    assert comp_labels(m.mesh) == {"front": 1, "back": 1, "left": 1, "right": 1}


def test_component_split_slope_classes_and_all():
    m = run(BOX, {"type": "roof", "input": "house", "kind": "gable", "pitch": 30, "overhang": 0.3},
            {"type": "component_split", "input": "roof", "vertical": "gable", "aslant": "plane", "nutant": "under",
             "horizontal": "eaves"}).mesh
    # the eaves' underside runs parallel to the roof planes (the overhang is in the plane): sloped down
    assert m.symbol_counts() == {"house": 5, "gable": 2, "plane": 2, "under": 4}
    # 11.25°: a 10° pitch is horizontal, a 12° one aslant
    for pitch, cls in ((10, "h"), (12, "a")):
        m = run(BOX, {"type": "roof", "input": "house", "kind": "shed", "pitch": pitch},
                {"type": "component_split", "input": "roof", "horizontal": "h", "aslant": "a", "all": "rest"}).mesh
        assert m.symbol_counts()[cls] == 1 and m.symbol_counts()["rest"] == 3


def test_component_split_by_index():
    m = run(BOX, {"type": "component_split", "input": "house", "indexed": ["first", "", "third"], "all": "x"}).mesh
    assert m.symbol_counts() == {"first": 1, "third": 1, "x": 4}


@pytest.mark.parametrize("kind", ["gable", "hip", "shed", "pyramid"])
def test_roofs_tolerate_a_redundant_collinear_corner(kind):
    # a 10 × 6 lot with an extra corner halfway along its first side (common in GIS lots)
    lot = {"type": "extrude", "footprint": [0, 0, 5, 0, 10, 0, 10, 6, 0, 6], "height": 3, "symbol": "house"}
    rect = {"type": "extrude", "footprint": [0, 0, 10, 0, 10, 6, 0, 6], "height": 3, "symbol": "house"}
    roof = {"type": "roof", "input": "house", "kind": kind, "pitch": 30, "overhang": 0.4}
    m, r = run(lot, roof).mesh, run(rect, roof).mesh
    assert_outward(m)
    assert signed_volume(m) == pytest.approx(signed_volume(r))
    assert m.subset(m.select("roof")).areas().sum() == pytest.approx(r.subset(r.select("roof")).areas().sum())


@pytest.mark.parametrize("footprint", [
    [0, 0, 8, 0, 6, 5, 1, 5],  # a trapezoid
    [0, 0, 6, 1, 7, 5, 2, 6],  # a general convex quadrilateral
    [3, 0, 6, 2, 5, 5, 1, 5, 0, 2],  # a pentagon
])
def test_pyramid_on_any_convex_polygon(footprint):
    m = run({"type": "extrude", "footprint": footprint, "height": 3, "symbol": "house"},
            {"type": "roof", "input": "house", "kind": "pyramid", "pitch": 35, "overhang": 0.3}).mesh
    assert_outward(m)
    roof = m.subset(m.select("roof"))
    fp = np.array(footprint, float).reshape(-1, 2)
    apex = roof.points[np.argmax(roof.points[:, 2])]
    np.testing.assert_allclose(apex[:2], fp.mean(axis=0), atol=1e-9)  # above the corners' mean
    # the plane over the nearest edge has the pitch; all eaves at one height, below the wall top
    up = roof.normals()[:, 2]
    slopes = np.degrees(np.arccos(up[up > 0.2]))
    assert slopes.max() == pytest.approx(35.0)
    lo = roof.bounds()[0]
    assert lo[2] == pytest.approx(3 - 0.3 * np.sin(np.radians(35)))


def test_a_pyramid_on_a_concave_lot_is_refused_naming_the_face():
    # an L lot: the corners' mean is outside the inner corner's edges, whose planes would hang upside down
    from core.errors import ProblemList

    with pytest.raises(ProblemList, match="pyramid roof.*concave; a hip roof fits"):
        run({"type": "extrude", "footprint": [0, 0, 16, 0, 16, 7, 7, 7, 7, 12, 0, 12], "height": 3, "symbol": "h"},
            {"type": "roof", "input": "h", "kind": "pyramid", "pitch": 30})


@pytest.mark.parametrize("footprint", [
    [0, 0, 10, 0, 8, 6, 2, 6],  # a trapezoid
    [0, 0, 9, 1, 8, 6, 1, 5],  # a general convex quadrilateral
    [3, 0, 7, 1, 8, 5, 4, 8, 0, 5],  # a pentagon
])
@pytest.mark.parametrize("overhang", [0.0, 0.4])
def test_hip_roof_on_convex_lots(footprint, overhang):
    m = run({"type": "extrude", "footprint": footprint, "height": 3, "symbol": "house"},
            {"type": "roof", "input": "house", "kind": "hip", "pitch": 30, "overhang": overhang}).mesh
    assert_outward(m)
    roof = m.subset(m.select("roof"))
    up = roof.normals()[:, 2]
    # every roof plane has the pitch; the eaves lie 'overhang' down the slope
    np.testing.assert_allclose(np.degrees(np.arccos(up[up > 0])), 30.0, atol=1e-7)
    assert roof.bounds()[0][2] == pytest.approx(3 - overhang * np.sin(np.radians(30)))
    # the top is the inscribed circle's centre for a triangle-free skeleton: never above it
    fp = np.array(footprint, float).reshape(-1, 2)
    assert roof.bounds()[1][2] <= 3 + np.tan(np.radians(30)) * 0.5 * np.ptp(fp, axis=0).min() + 1e-9


def test_hip_roof_on_a_trapezoid_by_height():
    m = run({"type": "extrude", "footprint": [0, 0, 10, 0, 8, 6, 2, 6], "height": 3, "symbol": "house"},
            {"type": "roof", "input": "house", "kind": "hip", "height": 2.0}).mesh
    assert_outward(m)
    assert m.subset(m.select("roof")).bounds()[1][2] == pytest.approx(5.0)


@pytest.mark.parametrize("footprint", [
    [0, 0, 4, 0, 4, 1, 1, 1, 1, 3, 0, 3],  # L
    [0, 0, 9, 0, 9, 3, 6, 3, 6, 6, 3, 6, 3, 3, 0, 3],  # T
    [0, 0, 9, 0, 9, 6, 6, 6, 6, 2, 3, 2, 3, 6, 0, 6],  # U
])
@pytest.mark.parametrize("overhang", [0.0, 0.3])
def test_hip_roof_on_concave_lots_by_the_straight_skeleton(footprint, overhang):
    m = run({"type": "extrude", "footprint": footprint, "height": 3, "symbol": "house"},
            {"type": "roof", "input": "house", "kind": "hip", "pitch": 30, "overhang": overhang}).mesh
    assert_outward(m)
    roof = m.subset(m.select("roof"))
    up = roof.normals()[:, 2]
    np.testing.assert_allclose(np.degrees(np.arccos(up[up > 0])), 30.0, atol=1e-7)
    # the ridge stands half the narrowest arm above the wall top (arms 1 m wide for the L, 3 m for T and U)
    arm = 1.0 if len(footprint) == 12 else 3.0
    assert roof.bounds()[1][2] == pytest.approx(3 + 0.5 * arm * np.tan(np.radians(30)))
    assert len(roof.face_sizes()) >= len(footprint) // 2


@settings(max_examples=40, deadline=None)
@given(n=st.integers(3, 30), seed=st.integers(0, 100_000))
def test_hip_roofs_on_random_simple_lots_are_closed_and_keep_the_pitch(n, seed):
    rng = np.random.default_rng(seed)
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    gaps = np.diff(np.r_[ang, ang[0] + 2 * np.pi])
    if gaps.min() < 0.02 or gaps.max() > np.pi * 0.9:
        return
    r = rng.uniform(2.0, 8.0, n)
    fp = np.c_[r * np.cos(ang), r * np.sin(ang)].reshape(-1).tolist()
    m = run({"type": "extrude", "footprint": fp, "height": 3, "symbol": "house"},
            {"type": "roof", "input": "house", "kind": "hip", "pitch": 35}).mesh
    assert_outward(m)
    roof = m.subset(m.select("roof"))
    up = roof.normals()[:, 2]
    big = roof.areas() > 1e-6
    np.testing.assert_allclose(np.degrees(np.arccos(up[big])), 35.0, atol=1e-5)


def test_gable_roof_on_a_concave_lot_has_a_gable_on_each_wing_end():
    m = run({"type": "extrude", "footprint": [0, 0, 4, 0, 4, 1, 1, 1, 1, 3, 0, 3], "height": 3, "symbol": "house"},
            {"type": "roof", "input": "house", "kind": "gable"}).mesh
    assert_outward(m)
    nz = m.normals()[m.select("roof")][:, 2]
    assert int((np.abs(nz) < 1e-9).sum()) == 2 and m.bounds()[1][2] == pytest.approx(3 + 0.5 * np.tan(np.radians(30)))


@pytest.mark.parametrize("footprint, edge", [
    ([0, 0, 10, 0, 8, 6, 2, 6], 0),  # a trapezoid from its long side
    ([0, 0, 10, 0, 8, 6, 2, 6], 2),  # … from its short side
    ([0, 0, 4, 0, 4, 1, 1, 1, 1, 3, 0, 3], 0),  # an L from its first edge
    ([0, 0, 10, 0, 10, 6, 0, 6], 1),  # a rectangle from a given edge
])
@pytest.mark.parametrize("overhang", [0.0, 0.3])
def test_shed_roof_from_an_edge_of_any_lot(footprint, edge, overhang):
    m = run({"type": "extrude", "footprint": footprint, "height": 3, "symbol": "house"},
            {"type": "roof", "input": "house", "kind": "shed", "pitch": 20, "edge": edge, "overhang": overhang}).mesh
    assert_outward(m)
    roof = m.subset(m.select("roof"))
    up = roof.normals()[:, 2]
    np.testing.assert_allclose(np.degrees(np.arccos(up[up > 0.1])), 20.0, atol=1e-9)
    # the plane rises away from the chosen edge; the low eave lies 'overhang' down the plane
    fp = np.array(footprint, float).reshape(-1, 2)
    e = fp[(edge + 1) % len(fp)] - fp[edge]
    inward = np.array([-e[1], e[0]]) / np.linalg.norm(e)
    far = ((fp - fp[edge]) @ inward).max()
    lo, hi = roof.bounds()
    assert hi[2] == pytest.approx(3 + (far + (overhang if overhang else 0)) * np.tan(np.radians(20)))
    assert lo[2] == pytest.approx(3 - overhang * np.sin(np.radians(20)))


def test_shed_edge_outside_the_lot_is_refused():
    with pytest.raises(ProblemList, match="nodes\\[1\\].edge"):
        run({"type": "extrude", "footprint": [0, 0, 4, 0, 4, 1, 1, 1, 1, 3, 0, 3], "height": 3, "symbol": "house"},
            {"type": "roof", "input": "house", "kind": "shed", "edge": 2})
