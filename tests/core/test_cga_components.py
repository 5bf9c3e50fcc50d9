"""comp(v): a square face on each eave corner, ridge end, peak or vertex of the selected faces, usable by insert;
comp(f)'s component scope (x along the face's first edge) as ``component_split.scope = "edge"``."""

import numpy as np
import pytest
from grammar_util import run

from core.grammar import build
from core.grammar.cga_file import compile_rules

RECT = [0, 0, 10, 0, 10, 6, 0, 6]
T30 = np.tan(np.radians(30))
VERTS = {"type": "component_vertices", "input": "roof", "eave": "corner", "ridge": "end", "peak": "peak",
         "all": "vertex"}


def roof(kind, fp=RECT, **verts):
    lot = {"type": "extrude", "footprint": fp, "height": 3, "symbol": "m"}
    return run(lot, {"type": "roof", "input": "m", "kind": kind, "pitch": 30}, {**VERTS, **verts}).mesh


def centres(m, name):
    c = m.centroids()[m.select(name)]
    return c[np.lexsort(np.round(c, 9).T[::-1])]


def test_a_hip_roof_has_four_eave_corners_and_two_ridge_ends():
    m = roof("hip")
    counts = m.symbol_counts()
    assert counts["corner"] == 4 and counts["end"] == 2 and "peak" not in counts and "vertex" not in counts
    np.testing.assert_allclose(centres(m, "corner"), [[0, 0, 3], [0, 6, 3], [10, 0, 3], [10, 6, 3]], atol=1e-9)
    np.testing.assert_allclose(centres(m, "end"), [[3, 3, 3 + 3 * T30], [7, 3, 3 + 3 * T30]], atol=1e-9)
    sq = m.select("corner") | m.select("end")
    np.testing.assert_allclose(m.areas()[sq], 0.09, rtol=1e-12)  # 0.3 m squares
    assert (m.attrs["part"][sq] == -1).all() and len(np.unique(m.facade[sq])) == 6
    # a ridge end faces the mean of its two long planes and its hip triangle: (∓sin 30°, 0, 3 cos 30°) / √7
    np.testing.assert_allclose(m.normals()[m.select("end")][np.argsort(m.centroids()[m.select("end")][:, 0])],
                               [[-0.5 / np.sqrt(7), 0, 1.5 * np.sqrt(3) / np.sqrt(7)],
                                [0.5 / np.sqrt(7), 0, 1.5 * np.sqrt(3) / np.sqrt(7)]], atol=1e-12)
    n = m.normals()[m.select("corner")]
    assert (n[:, 2] > 0.8).all() and (np.abs(n[:, :2]) > 0.1).all()


def test_peaks_and_all_take_what_the_earlier_kinds_leave():
    m = roof("pyramid", ridge="")
    counts = m.symbol_counts()
    assert counts["corner"] == 4 and counts["peak"] == 1 and "vertex" not in counts
    np.testing.assert_allclose(centres(m, "peak"), [[5, 3, 3 + 3 * T30]], atol=1e-9)
    only_all = roof("hip", eave="", ridge="", peak="")
    assert only_all.symbol_counts()["vertex"] == 6
    # without a ridge symbol the hip roof's ridge ends are its peaks
    assert roof("hip", ridge="").symbol_counts()["peak"] == 2


def test_a_gable_roof_ridge_ends_and_a_flat_top():
    m = roof("gable")
    assert m.symbol_counts()["corner"] == 4 and m.symbol_counts()["end"] == 2
    np.testing.assert_allclose(centres(m, "end"), [[0, 3, 3 + 3 * T30], [10, 3, 3 + 3 * T30]], atol=1e-9)
    box = run({"type": "box", "size": [4, 2, 3], "symbol": "b"},
              {"type": "component_split", "input": "b", "top": "roof"}, VERTS).mesh
    # a flat roof: its edges are eaves (as in comp(e)), and every corner is a peak too
    assert box.symbol_counts()["corner"] == 4 and "peak" not in box.symbol_counts()
    box = run({"type": "box", "size": [4, 2, 3], "symbol": "b"},
              {"type": "component_split", "input": "b", "top": "roof"}, dict(VERTS, eave="")).mesh
    assert box.symbol_counts()["peak"] == 4


def test_vertex_squares_take_an_insert():
    lot = {"type": "extrude", "footprint": RECT, "height": 3, "symbol": "m"}
    model = run(lot, {"type": "roof", "input": "m", "kind": "hip", "pitch": 30},
                {"type": "component_vertices", "input": "roof", "ridge": "finial", "size": 0.4, "facing": "up"},
                {"type": "insert", "input": "finial", "asset": "beam", "depth": 1.0, "occlusion": "off"})
    assert model.inserts.counts() == {"beam": 2}
    t = model.inserts.transform
    np.testing.assert_allclose(t[:, :3, 2], [[0, 0, 1]] * 2, atol=1e-12)  # standing up, 1 m tall
    np.testing.assert_allclose(np.sort(t[:, 0, 3]), [2.8, 6.8], atol=1e-9)  # the 0.4 m squares' corners


def test_comp_v_in_a_rule_file():
    text = """footprint(0, 0, 10, 0, 10, 6, 0, 6)
Lot --> extrude(3) Mass
Mass --> comp(f) { top: Top | side: Wall }
Top --> roofHip(30) Roof
Roof --> comp(v, size = 0.5, facing = up) { eave: Corner | ridge: Finial }
Finial --> i("beam", depth = 0.8)
"""
    model = build(compile_rules(text, "t.cga"))
    assert model.inserts.counts() == {"beam": 2}
    assert model.mesh.symbol_counts()["Corner"] == 4
    assert model.mesh.areas()[model.mesh.select("Corner")].tolist() == pytest.approx([0.25] * 4)


def test_the_component_scope_runs_along_the_first_edge():
    box = {"type": "box", "size": [4, 2, 3], "symbol": "b"}
    rep = {"type": "repeat", "input": "B", "axis": "X", "size": 1.0, "symbol": "P"}
    facade = run(box, {"type": "component_split", "input": "b", "back": "B"}, rep).mesh
    edge = run(box, {"type": "component_split", "input": "b", "back": "B", "scope": "edge"}, rep).mesh
    # the back face's first edge runs up: in its own scope x is vertical, so 1 m pieces stack as storeys
    assert facade.symbol_counts()["P"] == 4 and edge.symbol_counts()["P"] == 3
    np.testing.assert_allclose(np.sort(edge.centroids()[edge.select("P")][:, 2]), [0.5, 1.5, 2.5])
    np.testing.assert_allclose(edge.attrs["spin"][edge.select("P")], 90.0)
    # the front face's first edge is horizontal: the same frame either way
    front = run(box, {"type": "component_split", "input": "b", "front": "B", "scope": "edge"}, rep).mesh
    assert front.symbol_counts()["P"] == 4 and not front.attrs["spin"].any()


def test_the_component_scope_of_an_insert():
    box = {"type": "box", "size": [4, 2, 3], "symbol": "b"}
    for scope, x_axis in (("facade", [-1, 0, 0]), ("edge", [0, 0, 1])):
        m = run(box, {"type": "component_split", "input": "b", "back": "B", "scope": scope},
                {"type": "insert", "input": "B", "asset": "window", "occlusion": "off"})
        t = m.inserts.transform[0]
        size = np.linalg.norm(t[:3, 0])
        np.testing.assert_allclose(t[:3, 0] / size, x_axis, atol=1e-12)
        assert size == pytest.approx(4.0 if scope == "facade" else 3.0)


def test_comp_scope_in_a_rule_file():
    text = """footprint(0, 0, 4, 0, 4, 2, 0, 2)
Lot --> extrude(3) Mass
Mass --> comp(f, scope = edge) { top: Top }
Top --> split(x) { 1: P }*
"""
    m = build(compile_rules(text, "t.cga")).mesh
    assert m.symbol_counts()["P"] == 4  # the lot's first edge: 4 m along x
    text = text.replace("footprint(0, 0, 4, 0, 4, 2, 0, 2)", "footprint(0, 0, 0, 2, 4, 2, 4, 0)")
    assert build(compile_rules(text, "t.cga")).mesh.symbol_counts()["P"] == 2
