"""Insert: detail models fitted into slot scopes, kept as instances; occlusion check; assets."""

import numpy as np
import pytest
from grammar_util import run, signed_volume

from core.errors import ProblemList, ProcAgeError
from core.grammar import load_asset
from core.grammar.assets import PROCEDURAL
from core.grammar.occlusion import winding_numbers
from core.meshio import write_ply

HOUSE = [
    {"type": "box", "size": [5, 4, 2.6], "symbol": "house"},
    {"type": "group_normal", "input": "house", "direction": [0, -1, 0], "symbol": "front"},
    {"type": "subdivide_facade", "input": "front", "axis": "X",
     "sections": [{"size": "1r", "symbol": "wall"}, {"size": 1.0, "symbol": "col"}, {"size": "1r", "symbol": "wall"}]},
    {"type": "subdivide_facade", "input": "col", "axis": "Y",
     "sections": [{"size": 1.0, "symbol": "wall"}, {"size": 1.2, "symbol": "window"},
                  {"size": "1r", "symbol": "wall"}]},
]


@pytest.mark.parametrize("name", PROCEDURAL)
def test_procedural_assets_are_closed_solids_in_the_unit_box(name):
    a = load_asset(name)
    lo, hi = a.bounds()
    assert (lo >= -1e-12).all() and (hi <= 1 + 1e-12).all()
    assert signed_volume(a) > 0
    w = a.weld(1e-9)
    e = set(zip(w.face_points.tolist(), w.face_points[w.next_corner()].tolist()))
    assert all((b, c) in e for c, b in e)
    # each piece (frame bar, pane, sill …) is a closed solid whose normals point out: crossing any of
    # its faces from the back to the front lowers the piece's winding number from 1 to 0
    label = components(a)
    for k in np.unique(label):
        piece = a.subset(label == k)
        c, n = piece.centroids(), piece.normals()
        np.testing.assert_allclose(winding_numbers(piece, c - 1e-6 * n), 1.0, atol=1e-6)
        np.testing.assert_allclose(winding_numbers(piece, c + 1e-6 * n), 0.0, atol=1e-6)


def components(mesh):
    """(F,) int64 connected component of each face (faces sharing a point are connected)."""
    label = np.arange(mesh.n_points)
    face = mesh.corner_face()
    while True:  # min-label propagation over corners
        m = np.full(mesh.n_faces, mesh.n_points)
        np.minimum.at(m, face, label[mesh.face_points])
        new = label.copy()
        np.minimum.at(new, mesh.face_points, m[face])
        if (new == label).all():
            return m
        label = new


def test_window_is_fitted_into_the_slot_scope():
    model = run(*HOUSE, {"type": "insert", "input": "window", "asset": "window", "depth": 0.3,
                         "offset": [0.0, 0.0, -0.2]})
    ins = model.inserts
    assert ins.counts() == {"window": 1}
    t = ins.transform[0]
    corners = np.array([[0, 0, 0, 1], [1, 0, 0, 1], [1, 1, 0, 1], [0, 1, 1, 1]], float)
    world = (t @ corners.T).T[:, :3]
    # the slot: x from 2 to 3, z from 1 to 2.2 on the south wall (y = 0); 0.2 into the wall, 0.3 deep outward
    np.testing.assert_allclose(world, [[2, 0.2, 1], [3, 0.2, 1], [3, 0.2, 2.2], [2, -0.1, 2.2]], atol=1e-12)
    slot = ins.slot[0]
    assert model.mesh.face_symbols()[slot] == "window" and model.mesh.attrs["slot"][slot] == 1
    assert model.mesh.attrs["slot"].sum() == 1


def test_realize_swaps_slots_for_instances():
    model = run(*HOUSE, {"type": "insert", "input": "window", "asset": "window"})
    mesh = model.realize()
    window = load_asset("window")
    assert mesh.n_faces == model.mesh.n_faces - 1 + window.n_faces
    inst = mesh.attrs["instance"]
    assert (inst >= 0).sum() == window.n_faces
    assert (mesh.face_symbols()[inst >= 0] == "window").all()
    # instance faces carry their slot's facade, part and floor, and are no slots themselves
    slot = model.inserts.slot[0]
    assert (mesh.facade[inst >= 0] == model.mesh.facade[slot]).all()
    assert (mesh.attrs["part"][inst >= 0] == model.mesh.attrs["part"][slot]).all()
    assert (mesh.attrs["slot"] == 0).all()
    dropped = model.realize(keep=np.zeros(1, bool))
    assert dropped.n_faces == model.mesh.n_faces - 1


def test_slots_are_terminal_and_survive_later_splits():
    model = run(*HOUSE, {"type": "insert", "input": "window", "asset": "window"},
                {"type": "insert", "input": "window", "asset": "door"},
                {"type": "repeat", "input": "wall", "axis": "Y", "size": 0.5})
    assert model.inserts.counts() == {"window": 1}
    slot = model.inserts.slot[0]
    assert model.mesh.face_symbols()[slot] == "window" and model.mesh.attrs["slot"][slot] == 1
    assert model.mesh.n_faces > 20


def test_instance_symbol_and_several_slots():
    model = run(*HOUSE, {"type": "repeat", "input": "wall", "axis": "X", "size": 1.0, "symbol": "panel"},
                {"type": "insert", "input": "panel", "asset": "beam", "symbol": "beam", "depth": 0.1})
    ins = model.inserts
    assert ins.n == model.mesh.symbol_counts()["panel"]
    assert {model.mesh.symbols[s] for s in ins.symbol} == {"beam"}
    assert (model.mesh.attrs["slot"][ins.slot] == 1).all()


COVER = {"type": "box", "size": [1.6, 0.5, 1.6], "position": [1.7, -0.6, 0.8], "symbol": "shed"}


def test_a_window_covered_by_another_solid_is_not_placed():
    free = run(*HOUSE, {"type": "insert", "input": "window"})
    covered = run(*HOUSE[:1], COVER, *HOUSE[1:], {"type": "insert", "input": "window", "occluded_symbol": "wall"})
    assert free.inserts.n == 1 and covered.inserts.n == 0
    assert "window" not in covered.mesh.symbol_counts()
    # a solid next to the window, or in front of it beyond the insert's depth, does not matter
    aside = dict(COVER, position=[3.5, -0.6, 0.8], size=[1.0, 0.5, 1.6])
    assert run(*HOUSE[:1], aside, *HOUSE[1:], {"type": "insert", "input": "window"}).inserts.n == 1
    far = dict(COVER, position=[1.7, -1.6, 0.8])
    assert run(*HOUSE[:1], far, *HOUSE[1:], {"type": "insert", "input": "window", "depth": 0.2}).inserts.n == 1
    assert run(*HOUSE[:1], far, *HOUSE[1:], {"type": "insert", "input": "window", "depth": 1.2}).inserts.n == 0


def test_partial_cover_any_versus_all():
    half = dict(COVER, size=[0.8, 0.5, 1.6])  # covers x 1.7 … 2.5 of the window's 2 … 3
    nodes = [*HOUSE[:1], half, *HOUSE[1:]]
    assert run(*nodes, {"type": "insert", "input": "window", "occlusion": "any"}).inserts.n == 0
    assert run(*nodes, {"type": "insert", "input": "window", "occlusion": "all"}).inserts.n == 1
    assert run(*nodes, {"type": "insert", "input": "window", "occlusion": "off"}).inserts.n == 1


def test_touching_solids_cover_each_others_walls():
    # two boxes side by side: the walls where they touch are covered, the outer ones are not
    nodes = [{"type": "box", "size": [4, 4, 3], "symbol": "a"}, {"type": "box", "size": [4, 4, 3],
                                                                  "position": [4, 0, 0], "symbol": "a"},
             {"type": "component_split", "input": "a", "side": "wall"},
             {"type": "insert", "input": "wall", "asset": "window"}]
    model = run(*nodes)
    assert model.inserts.n == 6
    centres = model.mesh.centroids()[model.inserts.slot]
    assert not np.isclose(centres[:, 0], 4.0).any()


def test_external_obj_and_ply_assets(tmp_path):
    obj = tmp_path / "panel.obj"
    obj.write_text("v 0 0 0\nv 2 0 0\nv 2 4 0\nv 0 4 0\nv 0 0 1\nf 1 2 3 4\nf 1 2 5\n")
    a = load_asset(str(obj))
    lo, hi = a.bounds()
    assert lo.tolist() == [0, 0, 0] and hi.tolist() == [1, 1, 1]
    model = run(*HOUSE, {"type": "insert", "input": "window", "asset": str(obj)})
    assert model.inserts.counts() == {"panel": 1} and model.assets["panel"].n_faces == 2
    ply = tmp_path / "thing.ply"
    write_ply(str(ply), load_asset("beam"))
    assert run(*HOUSE, {"type": "insert", "input": "window", "asset": str(ply)}).inserts.counts() == {"thing": 1}


def test_unknown_or_missing_assets_are_errors(tmp_path):
    with pytest.raises(ProblemList, match=r"nodes\[4\].asset = 'chimney'"):
        run(*HOUSE, {"type": "insert", "input": "window", "asset": "chimney"})
    with pytest.raises(ProblemList, match="not found"):
        run(*HOUSE, {"type": "insert", "input": "window", "asset": str(tmp_path / "none.obj")})
    with pytest.raises(ProcAgeError):
        load_asset("chimney")


def test_winding_numbers_count_enclosing_solids():
    box = load_asset("beam")
    pts = np.array([[0.5, 0.5, 0.5], [2, 0.5, 0.5], [0.5, 0.5, 1.0001]])
    np.testing.assert_allclose(winding_numbers(box, pts), [1, 0, 0], atol=1e-9)


def test_insert_depth_zero_keeps_the_asset_proportions():
    # CGA i() with a zero scope depth: the depth is scaled like the width and height
    from core.grammar.assets import NATIVE_SIZE

    m = run(*HOUSE, {"type": "insert", "input": "window", "asset": "window", "depth": 0})
    t = m.inserts.transform
    w, h, d = (np.linalg.norm(t[:, :3, k], axis=1) for k in range(3))
    sx, sy, sz = NATIVE_SIZE["window"]
    np.testing.assert_allclose(d, sz * 0.5 * (w / sx + h / sy))
    # a window slot of the asset's own size gets its own depth
    box = run({"type": "box", "size": [sx, 1, sy], "symbol": "b"},
              {"type": "group_normal", "input": "b", "direction": [0, -1, 0], "symbol": "slot"},
              {"type": "insert", "input": "slot", "asset": "window", "depth": 0, "occlusion": "off"})
    assert np.linalg.norm(box.inserts.transform[0, :3, 2]) == pytest.approx(sz)


def test_insert_depth_zero_of_a_file_asset_uses_its_bounding_box(tmp_path):
    path = tmp_path / "slab.obj"
    path.write_text("v 0 0 0\nv 2 0 0\nv 2 1 0\nv 0 1 0\nv 0 0 0.5\nv 2 0 0.5\nv 2 1 0.5\nv 0 1 0.5\n"
                    "f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n")
    box = run({"type": "box", "size": [4, 1, 2], "symbol": "b"},
              {"type": "group_normal", "input": "b", "direction": [0, -1, 0], "symbol": "slot"},
              {"type": "insert", "input": "slot", "asset": str(path), "depth": 0, "occlusion": "off"})
    # a 2 × 1 × 0.5 model into a 4 × 2 slot: scaled by 2 both ways, so 1 m deep
    assert np.linalg.norm(box.inserts.transform[0, :3, 2]) == pytest.approx(1.0)
