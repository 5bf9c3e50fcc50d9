"""Trim planes: inserted roof tiles cut where their roof plane meets its neighbour (hips, valleys, ridges)."""

import numpy as np
import pytest
from grammar_util import run

from core.grammar import build
from core.grammar.cga_file import compile_rules
from core.grammar.trim import clip_triangles, roof_trim_planes

S, C = np.sin(np.radians(30)), np.cos(np.radians(30))


def tiled(fp, trim, kind="hip"):
    lot = {"type": "extrude", "footprint": fp, "height": 3, "symbol": "m"}
    return run(lot, {"type": "roof", "input": "m", "kind": kind, "pitch": 30, "symbol": "roof"},
               {"type": "repeat", "input": "roof", "axis": "Y", "size": 0.5, "symbol": "row"},
               {"type": "repeat", "input": "row", "axis": "X", "size": 0.5, "symbol": "tile"},
               {"type": "insert", "input": "tile", "asset": "tile", "depth": 0.05, "trim": trim, "occlusion": "off"})


def tile_points(model, normal):
    """The realized points of the tiles on the roof plane of ``normal``."""
    r = model.realize()
    inst = r.attrs["instance"]
    slot_n = model.mesh.normals()[model.inserts.slot]
    on = np.flatnonzero((inst >= 0) & (np.abs(slot_n[np.maximum(inst, 0)] - normal).max(axis=1) < 1e-9))
    corners = np.concatenate([r.face_points[r.face_offsets[f]:r.face_offsets[f + 1]] for f in on])
    return r.points[corners]


def test_tiles_end_at_the_hips_and_the_ridge():
    plain, cut = tiled([0, 0, 10, 0, 10, 6, 0, 6], False), tiled([0, 0, 10, 0, 10, 6, 0, 6], True)
    assert plain.inserts.n == cut.inserts.n == 316
    for model, past in ((plain, True), (cut, False)):
        front = tile_points(model, [0, -S, C])  # its hips: the vertical planes y = x and y = 10 − x; ridge y = 3
        over = max((front[:, 1] - front[:, 0]).max(), (front[:, 1] - (10 - front[:, 0])).max(),
                   (front[:, 1] - 3).max())
        left = tile_points(model, [-S, 0, C])  # the hip triangle at x = 0: x <= y and x <= 6 − y
        over = max(over, (left[:, 0] - left[:, 1]).max(), (left[:, 0] - (6 - left[:, 1])).max())
        assert (over > 0.1) if past else (over <= 1e-9)
    # tiles away from the hips are whole: the same faces as untrimmed; cut ones are triangles
    assert cut.inserts.trimmed().all() and cut.inserts.trim.shape == (316, 3, 4)
    assert cut.realize().n_faces > plain.realize().n_faces


def test_the_trim_planes_of_a_hip_roof():
    m = run({"type": "extrude", "footprint": [0, 0, 10, 0, 10, 6, 0, 6], "height": 3, "symbol": "m"},
            {"type": "roof", "input": "m", "kind": "hip", "pitch": 30, "symbol": "roof"}).mesh
    planes, face = roof_trim_planes(m)
    # 4 hips and a ridge, each seen from both sides
    assert len(planes) == 10
    front = np.flatnonzero(np.abs(m.normals() - [0, -S, C]).max(axis=1) < 1e-9)[0]
    mine = planes[face == front]
    got = {tuple(np.round(r / np.linalg.norm(r[:3]), 9) + 0.0) for r in mine}
    h = np.sqrt(0.5)
    want = {(-h, h, 0.0, 0.0), (h, h, 0.0, 10 * h), (0.0, 1.0, 0.0, 3.0)}  # y <= x, x + y <= 10, y <= 3
    assert got == {tuple(np.round(w, 9) + 0.0) for w in want}


def test_a_valley_trims_both_wings():
    fp = [0, 0, 10, 0, 10, 4, 4, 4, 4, 10, 0, 10]
    plain, cut = tiled(fp, False), tiled(fp, True)
    # the valley from the inner corner (4, 4) runs along y = x toward the ridges' meeting point (2, 2)
    for model, past in ((plain, True), (cut, False)):
        facing = tile_points(model, [0, S, C])  # planes facing +y: the lower wing's back one lies at y 2 … 4
        inner = facing[(facing[:, 1] > 2.0) & (facing[:, 1] < 5.0)]
        assert bool((inner[:, 0] - inner[:, 1]).min() < -0.05) is past  # points across the valley line y = x


def test_trim_in_a_rule_file():
    text = """footprint(0, 0, 10, 0, 10, 6, 0, 6)
Lot --> extrude(3) Mass
Mass --> comp(f) { top: Top }
Top --> roofHip(30) Roof
Roof --> split(y) { { 0.5: Row }* }
Row --> split(x) { { 0.5: Tile }* }
Tile --> i("tile", depth = 0.05, trim = true, occlusion = off)
"""
    model = build(compile_rules(text, "t.cga"))
    assert model.inserts.n == 316 and model.inserts.trimmed().all()


def test_clip_triangles_cases():
    tri = np.array([[[0, 0, 0], [2, 0, 0], [0, 2, 0]]] * 4, float)
    planes = np.array([[1, 0, 0, 5], [1, 0, 0, -1], [1, 0, 0, 1], [-1, 0, 0, -1]], float)  # keep x<=5, <=-1, <=1, >=1
    out, src = clip_triangles(tri, planes)
    area = 0.5 * np.linalg.norm(np.cross(out[:, 1] - out[:, 0], out[:, 2] - out[:, 0]), axis=1)
    by = np.bincount(src, weights=area, minlength=4)
    np.testing.assert_allclose(by, [2.0, 0.0, 1.5, 0.5])
    assert np.bincount(src, minlength=4).tolist() == [1, 0, 2, 1]
    # orientation kept: every piece faces +z like its triangle
    assert (np.cross(out[:, 1] - out[:, 0], out[:, 2] - out[:, 0])[:, 2] > 0).all()
    assert pytest.approx(out[src == 3][:, :, 0].min()) == 1.0
