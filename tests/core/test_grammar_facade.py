"""Facade operations: splits tile every face exactly (axis-aligned and sloped), repeats, stories, choices."""

import numpy as np
import pytest
from grammar_util import run
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st


def face_polygon(mesh, f):
    return mesh.points[mesh.face_points[mesh.face_offsets[f]:mesh.face_offsets[f + 1]]]


def inside_convex(poly, normal, pts):
    """(P,) bool: points strictly inside the convex polygon (edges shorter than 1e-9 m are ignored)."""
    a, b = poly, np.roll(poly, -1, axis=0)
    e = b - a
    ln = np.linalg.norm(e, axis=1)
    keep = ln > 1e-9
    a, e = a[keep], e[keep] / ln[keep, None]
    side = np.einsum("pnk,k->pn", np.cross(e[None], pts[:, None, :] - a[None]), normal)
    return (side > 1e-12).all(axis=1)


def assert_tiles(before, after, rng, samples=300):
    """Each face of ``before`` (by facade id) is tiled exactly by the faces of ``after`` with its id:
    equal total area (1e-9 relative) and random points of it covered exactly once."""
    for f in range(before.n_faces):
        fid = before.facade[f]
        pieces = np.flatnonzero(after.facade == fid)
        area = before.areas()[f]
        assert abs(after.areas()[pieces].sum() - area) <= 1e-9 * area
        n = before.normals()[f]
        # random points: barycentric in the face's triangles (ear clipping for concave faces), by area
        tris, tri_face = before.triangulate()
        tri = before.points[tris[tri_face == f]]
        ta = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        k = rng.choice(len(tri), samples, p=ta / ta.sum())
        w = rng.dirichlet(np.ones(3), samples)
        pts = np.einsum("sj,sjk->sk", w, tri[k])
        cover = np.zeros(samples, int)
        a_tris, a_face = after.triangulate()
        concave = after._concave_faces()
        for q in pieces:
            qn = after.normals()[q]
            assert qn @ n > 1 - 1e-9, "a piece lost its face's orientation"
            if concave[q]:
                for t in a_tris[a_face == q]:  # a concave piece: count it once over its triangles
                    cover += inside_convex(after.points[t], n, pts)
            else:
                cover += inside_convex(face_polygon(after, q), n, pts)
        assert (cover == 1).all(), f"face {f}: coverage counts {np.unique(cover)}"


BOX = {"type": "box", "size": [5, 4, 2.6], "symbol": "house"}
IDS = {"type": "component_split", "input": "*"}


def test_subdivide_facade_sizes_and_symbols():
    m = run(BOX, {"type": "group_normal", "input": "house", "direction": [0, -1, 0], "symbol": "front"},
            {"type": "subdivide_facade", "input": "front", "axis": "X",
             "sections": [{"size": 2, "symbol": "a"}, {"size": "1r", "symbol": "b"}, {"size": "1r", "symbol": "c"},
                          {"size": 0.5, "symbol": ""}]}).mesh
    front = m.normals()[:, 1] < -0.99
    x, _, _ = m.frames()
    names = m.face_symbols()[front]
    widths = [np.ptp(face_polygon(m, f) @ x[f]) for f in np.flatnonzero(front)]
    # 5 m: 2 | 1.25 | 1.25 | 0.5, left to right seen from the south (x grows to +X)
    order = np.argsort([face_polygon(m, f)[:, 0].min() for f in np.flatnonzero(front)])
    assert names[order].tolist() == ["a", "b", "c", "front"]
    np.testing.assert_allclose(np.array(widths)[order], [2, 1.25, 1.25, 0.5])


@pytest.mark.parametrize("axis", ["X", "Y"])
def test_subdivide_facade_tiles_every_box_face(axis):
    rng = np.random.default_rng(1)
    before = run(BOX, IDS).mesh
    after = run(BOX, IDS, {"type": "subdivide_facade", "input": "house", "axis": axis,
                           "sections": ["1r", 0.8, "2r", 0.3]}).mesh
    assert after.n_faces == 6 * 4
    assert_tiles(before, after, rng)


@pytest.mark.parametrize("kind", ["gable", "hip", "shed", "pyramid"])
def test_sloped_roof_faces_split_like_walls(kind):
    rng = np.random.default_rng(2)
    nodes = [BOX, {"type": "roof", "input": "house", "kind": kind, "pitch": 40, "overhang": 0.2},
             {"type": "component_split", "input": "roof", "bottom": "eaves"}, IDS]
    before = run(*nodes).mesh
    after = run(*nodes, {"type": "subdivide_facade", "input": "roof", "axis": "X", "sections": ["1r", 0.7, "1r"]},
                {"type": "subdivide_facade", "input": "roof", "axis": "Y", "sections": [0.4, "1r", 0.25]}).mesh
    assert_tiles(before, after, rng)
    # on a slope y runs up the slope: the lowest 0.4 m band sits at the eaves
    roof = np.flatnonzero(after.select("roof") & (after.normals()[:, 2] > 0.1))
    assert len(roof) > 0


def test_repeat_tiles_sloped_faces_with_remainders():
    rng = np.random.default_rng(3)
    nodes = [BOX, {"type": "roof_extrude", "input": "house", "height": 1.2, "inset": 0.3}, IDS]
    before = run(*nodes).mesh
    after = run(*nodes, {"type": "repeat", "input": "roof", "axis": "X", "size": 0.37},
                {"type": "repeat", "input": "roof", "axis": "Y", "size": 0.29, "symbol": "tile"}).mesh
    assert_tiles(before, after, rng, samples=200)
    tiles = after.select("tile")
    roof_area = before.areas()[before.select("roof")].sum()
    assert abs(after.areas()[tiles].sum() - roof_area) <= 1e-9 * roof_area


L_FOOTPRINT = [0, 0, 4, 0, 4, 1, 1, 1, 1, 3, 0, 3]


def test_concave_caps_split_exactly_and_stay_whole_in_a_story_split():
    rng = np.random.default_rng(4)
    base = [{"type": "extrude", "footprint": L_FOOTPRINT, "height": 6, "symbol": "b"}, IDS]
    before = run(*base).mesh
    after = run(*base, {"type": "repeat", "input": "*", "axis": "X", "size": 0.7},
                {"type": "repeat", "input": "*", "axis": "Y", "size": 0.45}).mesh
    assert_tiles(before, after, rng)
    stories = run(*base, {"type": "subdivide_scope", "input": "b", "axis": "Z", "sections": ["1r", "1r"],
                          "set_floor": True, "close": False}).mesh
    caps = np.abs(stories.normals()[:, 2]) > 0.5
    assert caps.sum() == 2 and stories.face_sizes()[caps].tolist() == [6, 6]
    assert sorted(stories.attrs["floor"][caps].tolist()) == [0, 1]
    assert_tiles(before, stories, rng)


def test_repeat_chunks_and_remainder_on_a_wall():
    m = run({"type": "box", "size": [10, 1, 3], "symbol": "w"},
            {"type": "group_normal", "input": "w", "direction": [0, -1, 0], "symbol": "front"},
            {"type": "repeat", "input": "front", "axis": "X", "size": 3, "symbol": "bay"}).mesh
    bays = np.flatnonzero(m.select("bay"))
    widths = sorted(np.ptp(face_polygon(m, f)[:, 0]) for f in bays)
    np.testing.assert_allclose(widths, [1, 3, 3, 3])
    floating = run({"type": "box", "size": [10, 1, 3], "symbol": "w"},
                   {"type": "group_normal", "input": "w", "direction": [0, -1, 0], "symbol": "front"},
                   {"type": "repeat", "input": "front", "axis": "X", "size": "~3", "symbol": "bay"}).mesh
    widths = [np.ptp(face_polygon(floating, f)[:, 0]) for f in np.flatnonzero(floating.select("bay"))]
    np.testing.assert_allclose(widths, [10 / 3] * 3)
    counted = run({"type": "box", "size": [10, 1, 3], "symbol": "w"},
                  {"type": "repeat", "input": "w", "axis": "Y", "count": 5, "symbol": "band", "set_floor": True}).mesh
    # every face, the top and bottom too (their frame's y is world Y), is cut into 5 bands
    assert counted.symbol_counts()["band"] == 6 * 5
    assert sorted(set(counted.attrs["floor"][counted.select("band")].tolist())) == [0, 1, 2, 3, 4]


def test_subdivide_scope_makes_stories_with_floor_index():
    m = run({"type": "box", "size": [6, 4, 9], "symbol": "b"},
            {"type": "subdivide_scope", "input": "b", "axis": "Z", "sections": ["1r", "1r", "1r"], "set_floor": True,
             "close": False}).mesh
    walls = np.abs(m.normals()[:, 2]) < 0.5
    assert walls.sum() == 12 and m.n_faces == 14
    z = np.array([face_polygon(m, f)[:, 2].mean() for f in range(m.n_faces)])
    np.testing.assert_allclose(np.sort(np.unique(np.round(z[walls], 9))), [1.5, 4.5, 7.5])
    np.testing.assert_array_equal(m.attrs["floor"][walls], np.floor(z[walls] / 3).astype(int))
    # the top goes whole into the top story, the bottom into the ground floor: no face doubled or lost
    top = m.normals()[:, 2] > 0.5
    bottom = m.normals()[:, 2] < -0.5
    assert m.attrs["floor"][top].tolist() == [2] and m.attrs["floor"][bottom].tolist() == [0]
    assert m.areas().sum() == pytest.approx(2 * (6 * 4 + 6 * 9 + 4 * 9))


def test_subdivide_scope_per_part_and_world_repeat():
    m = run({"type": "box", "size": [2, 2, 6], "symbol": "b"}, {"type": "box", "size": [2, 2, 3], "position": [5, 0, 0],
                                                                "symbol": "b"},
            {"type": "subdivide_scope", "input": "b", "axis": "Z", "sections": ["1r", "1r"], "set_floor": True,
             "close": False}).mesh
    for part, h in ((0, 3.0), (1, 1.5)):
        walls = (m.attrs["part"] == part) & (np.abs(m.normals()[:, 2]) < 0.5) & (m.attrs["floor"] == 0)
        assert {round(np.ptp(face_polygon(m, f)[:, 2]), 9) for f in np.flatnonzero(walls)} == {h}
    rep = run({"type": "box", "size": [2, 2, 10], "symbol": "b"},
              {"type": "repeat", "input": "b", "space": "world", "axis": "Z", "size": 3, "set_floor": True,
               "close": False}).mesh
    assert sorted(set(rep.attrs["floor"].tolist())) == [0, 1, 2, 3]


def test_overflowing_sections_are_clipped():
    m = run(BOX, {"type": "group_normal", "input": "house", "direction": [0, -1, 0], "symbol": "front"},
            {"type": "subdivide_facade", "input": "front", "axis": "X",
             "sections": [{"size": 3, "symbol": "a"}, {"size": 3, "symbol": "b"}, {"size": 3, "symbol": "c"}]}).mesh
    counts = m.symbol_counts()
    assert counts["a"] == 1 and counts["b"] == 1 and "c" not in counts
    b = np.flatnonzero(m.select("b"))[0]
    assert np.ptp(face_polygon(m, b)[:, 0]) == pytest.approx(2.0)


def test_floating_sections_without_room_are_not_created():
    # one rule {~1 | 2: win | ~1} on a 10 m and a 1.5 m wall: 4 / 2 / 4 on the first, one cut piece on the second
    m = run({"type": "box", "size": [10, 1.5, 3], "symbol": "house"}, IDS,
            {"type": "group_normal", "input": "house", "direction": [0, -1, 0], "symbol": "long"},
            {"type": "group_normal", "input": "house", "direction": [1, 0, 0], "symbol": "short"},
            {"type": "subdivide_facade", "input": ["long", "short"], "axis": "X",
             "sections": [{"size": "~1", "symbol": "wall"}, {"size": 2, "symbol": "win"},
                          {"size": "~1", "symbol": "wall"}]}).mesh
    widths = {(m.symbols[m.symbol[f]], round(float(np.ptp(face_polygon(m, f)[:, 0 if m.normals()[f, 1] else 1])), 9))
              for f in np.flatnonzero(m.select(["wall", "win"]))}
    assert widths == {("wall", 4.0), ("win", 2.0), ("win", 1.5)}
    assert int(m.select("win").sum()) == 2 and int(m.select("wall").sum()) == 2


def test_fraction_sizes_and_the_cga_gap():
    nodes = [{"type": "box", "size": [10, 4, 3], "symbol": "house"}, IDS,
             {"type": "group_normal", "input": "house", "direction": [0, -1, 0], "symbol": "front"}]
    secs = [{"size": "'0.5", "symbol": "a"}, {"size": "'0.1", "symbol": "b"}, {"size": "'0.2", "symbol": "c"}]
    keep = run(*nodes, {"type": "subdivide_facade", "input": "front", "axis": "X", "sections": secs,
                        "remainder": "rest"}).mesh
    gap = run(*nodes, {"type": "subdivide_facade", "input": "front", "axis": "X", "sections": secs,
                       "underflow": "gap"}).mesh
    area = {n: float(keep.areas()[keep.select(n)].sum()) for n in "abc"}
    assert area == pytest.approx({"a": 15.0, "b": 3.0, "c": 6.0})
    assert float(keep.areas()[keep.select("rest")].sum()) == pytest.approx(6.0)  # the documented choice: no hole
    assert "rest" not in gap.symbol_counts() and gap.n_faces == keep.n_faces - 1  # CGA: 2 m left uncovered
    assert float(gap.areas()[gap.select("front")].sum()) == 0.0


def test_interleaved_repeat_in_a_facade_split():
    m = run({"type": "box", "size": [10, 4, 3], "symbol": "house"}, IDS,
            {"type": "group_normal", "input": "house", "direction": [0, -1, 0], "symbol": "front"},
            {"type": "subdivide_facade", "input": "front", "axis": "X",
             "sections": [{"size": 1, "symbol": "edge"},
                          {"repeat": [{"size": "~1", "symbol": "wall"}, {"size": 0.2, "symbol": "pillar"},
                                      {"size": "~1", "symbol": "wall"}]},
                          {"size": 1, "symbol": "edge"}]}).mesh
    c = m.symbol_counts()
    assert (c["edge"], c["wall"], c["pillar"]) == (2, 8, 4)
    w = {round(float(np.ptp(face_polygon(m, f)[:, 0])), 9) for f in np.flatnonzero(m.select("wall"))}
    assert w == {0.9}


@settings(max_examples=40, deadline=None)
@given(sizes=st.lists(st.one_of(st.floats(0.05, 3.0), st.sampled_from(["1r", "2r", "0.5r"])), min_size=1, max_size=6),
       axis=st.sampled_from(["X", "Y"]), pitch=st.floats(5, 80))
def test_random_splits_tile_a_gable_house(sizes, axis, pitch):
    rng = np.random.default_rng(0)
    nodes = [BOX, {"type": "roof", "input": "house", "kind": "gable", "pitch": pitch}, IDS]
    before = run(*nodes).mesh
    after = run(*nodes, {"type": "subdivide_facade", "input": "*", "axis": axis, "sections": sizes}).mesh
    assert_tiles(before, after, rng, samples=60)


def test_choose_is_seeded_per_facade_and_honours_conditions():
    nodes = [{"type": "box", "size": [20, 3, 9], "symbol": "b"},
             {"type": "subdivide_scope", "input": "b", "axis": "Z", "sections": ["1r"] * 3, "set_floor": True},
             {"type": "component_split", "input": "b", "side": "wall"},
             {"type": "choose", "input": "wall", "symbols": ["p", "q"], "weights": [1, 3], "min_width": 5,
              "max_floor": 1}]
    a = run(*nodes, seed=1).mesh
    walls = (np.abs(a.normals()[:, 2]) < 0.5)
    wide = walls & (np.abs(a.normals()[:, 1]) > 0.5)
    chosen = np.isin(a.face_symbols(), ["p", "q"])
    # only the wide (20 m) walls of floors 0 and 1 are eligible
    assert set(np.flatnonzero(chosen)) == set(np.flatnonzero(wide & (a.attrs["floor"] <= 1)))
    assert (a.face_symbols()[walls & ~chosen] == "wall").all()
    assert run(*nodes, seed=1).mesh.face_symbols().tolist() == a.face_symbols().tolist()
    # over many seeds the weights show: q about three times as often as p
    picks = []
    for seed in range(60):
        s = run(*nodes, seed=seed).mesh.face_symbols()
        picks += s[np.isin(s, ["p", "q"])].tolist()
    share = picks.count("q") / len(picks)
    assert 0.6 < share < 0.9


def test_copy_flipped_faces_belong_to_no_solid():
    m = run(BOX, {"type": "roof", "input": "house", "kind": "gable"},
            {"type": "copy", "input": "roof", "symbol": "under", "flip": True, "offset": -0.1}).mesh
    under = m.select("under")
    roof = m.select("roof")
    assert under.sum() == roof.sum() == 4
    np.testing.assert_allclose(m.normals()[under], -m.normals()[roof], atol=1e-12)
    assert (m.attrs["part"][under] == -1).all()
    assert len(set(m.facade[under].tolist())) == 4


def closed_shells(mesh):
    """{part: (faces, signed volume)} after checking every edge of every part is used once each way."""
    from grammar_util import signed_volume

    out = {}
    for p in np.unique(mesh.attrs["part"]):
        sub = mesh.subset(mesh.attrs["part"] == p).weld(1e-7)
        a = sub.face_points
        b = a[sub.next_corner()]
        fwd = {(int(x), int(y)) for x, y in zip(a, b)}
        assert len(fwd) == len(a), "an edge used twice the same way"
        assert all((y, x) in fwd for x, y in fwd), "an open edge"
        out[int(p)] = (sub.n_faces, signed_volume(sub))
    return out


def test_story_split_closes_every_floor():
    # three floors of a 6 x 4 x 9 box: 18 faces, three closed shells of 72 m³ each
    m = run({"type": "box", "size": [6, 4, 9], "symbol": "b"},
            {"type": "subdivide_scope", "input": "b", "axis": "Z", "sections": ["~1", "~1", "~1"], "set_floor": True}
            ).mesh
    assert m.n_faces == 18
    shells = closed_shells(m)
    assert len(shells) == 3 and all(n == 6 and v == pytest.approx(72.0) for n, v in shells.values())
    # per-floor component split: every floor has its own top and bottom
    comp = run({"type": "box", "size": [6, 4, 9], "symbol": "b"},
               {"type": "subdivide_scope", "input": "b", "axis": "Z", "sections": ["~1", "~1", "~1"]},
               {"type": "component_split", "input": "b", "top": "ceiling", "bottom": "floor", "side": "wall"}).mesh
    assert comp.symbol_counts() == {"ceiling": 3, "floor": 3, "wall": 12}


def test_closed_split_of_a_concave_lot_and_a_world_repeat():
    m = run({"type": "extrude", "footprint": L_FOOTPRINT, "height": 6, "symbol": "b"},
            {"type": "subdivide_scope", "input": "b", "axis": "Y", "sections": [1.0, "~1", 0.5]}).mesh
    shells = closed_shells(m)
    vol = run({"type": "extrude", "footprint": L_FOOTPRINT, "height": 6, "symbol": "b"}).mesh
    from grammar_util import signed_volume

    assert len(shells) == 3 and sum(v for _, v in shells.values()) == pytest.approx(signed_volume(vol))
    rep = run({"type": "box", "size": [2, 2, 10], "symbol": "b"},
              {"type": "repeat", "input": "b", "space": "world", "axis": "Z", "size": 3}).mesh
    shells = closed_shells(rep)
    assert sorted(round(v, 9) for _, v in shells.values()) == [4.0, 12.0, 12.0, 12.0]


@settings(max_examples=25, deadline=None)
@given(n=st.integers(3, 12), seed=st.integers(0, 10_000), cuts=st.lists(st.floats(0.05, 3.0), min_size=1, max_size=4),
       axis=st.sampled_from(["X", "Y", "Z"]))
@example(n=5, seed=6517, cuts=[1.0], axis="X")  # a wall 7e-12 m wide at the scope's end: no sliver piece
def test_random_star_lots_split_into_closed_pieces(n, seed, cuts, axis):
    rng = np.random.default_rng(seed)
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    gaps = np.diff(np.r_[ang, ang[0] + 2 * np.pi])
    # star-shaped about the origin (every gap under a half turn), so the lot is a simple polygon
    assume(gaps.min() >= 0.05 and gaps.max() < np.pi - 0.05)
    r = rng.uniform(2.0, 6.0, n)
    fp = np.c_[r * np.cos(ang), r * np.sin(ang)].reshape(-1).tolist()
    base = {"type": "extrude", "footprint": fp, "height": 5, "symbol": "b"}
    from grammar_util import signed_volume

    whole = signed_volume(run(base).mesh)
    m = run(base, {"type": "subdivide_scope", "input": "b", "axis": axis, "sections": cuts + ["~1"]}).mesh
    shells = closed_shells(m)
    assert all(v > 0 for _, v in shells.values())
    assert sum(v for _, v in shells.values()) == pytest.approx(whole, rel=1e-9)
