"""The shipped buildings: the thesis' mudbrick house (5.2.5), the CGA example (2.2.3), the 6.3 and 6.4 buildings."""

import numpy as np
import pytest
from grammar_util import signed_volume

from core.grammar import build
from core.grammar.occlusion import winding_numbers
from core.presets import load_building, preset_path
from core.schema import Pipeline


def preset(name):
    return load_building(preset_path("buildings", name))


def prefix(pipe, upto_type, occurrence=0):
    """The pipeline cut just after the ``occurrence``-th node of type ``upto_type``."""
    idx = [i for i, n in enumerate(pipe.nodes) if n.type == upto_type][occurrence]
    return Pipeline(pipe.nodes[:idx + 1], pipe.name, pipe.seed)


def assert_same_model(a, b):
    for k in ("points", "face_offsets", "face_points", "symbol", "facade"):
        np.testing.assert_array_equal(getattr(a.mesh, k), getattr(b.mesh, k))
    assert a.mesh.symbols == b.mesh.symbols
    for k in a.mesh.attrs:
        np.testing.assert_array_equal(a.mesh.attrs[k], b.mesh.attrs[k])
    for k in ("asset", "transform", "slot", "symbol"):
        np.testing.assert_array_equal(getattr(a.inserts, k), getattr(b.inserts, k))
    assert a.inserts.names == b.inserts.names


# ---------------------------------------------------------------------------------------------- mudbrick house
@pytest.fixture(scope="module")
def mudbrick():
    return build(preset("mudbrick_house"))


def slot_normals(model, asset):
    ins = model.inserts
    slots = ins.slot[ins.asset == ins.names.index(asset)]
    return model.mesh.normals()[slots], slots


def test_mudbrick_has_three_windows_and_one_door(mudbrick):
    counts = mudbrick.inserts.counts()
    assert counts["window"] == 3 and counts["door"] == 1
    n, slots = slot_normals(mudbrick, "window")
    # west, east and south walls (north = +Y, east = +X)
    assert sorted(map(tuple, np.round(n).astype(int).tolist())) == [(-1, 0, 0), (0, -1, 0), (1, 0, 0)]
    n, door = slot_normals(mudbrick, "door")
    np.testing.assert_allclose(n, [[0, 1, 0]], atol=1e-12)


def test_mudbrick_window_and_door_seams_follow_the_thesis(mudbrick):
    m = mudbrick.mesh
    x, y, _ = m.frames()
    for asset, width, height, bottom in (("window", 0.8, 0.8, 0.6), ("door", 1.2, 1.4, 0.0)):
        _, slots = slot_normals(mudbrick, asset)
        for f in slots:
            p = m.points[m.face_points[m.face_offsets[f]:m.face_offsets[f + 1]]]
            assert np.ptp(p @ x[f]) == pytest.approx(width) and np.ptp(p[:, 2]) == pytest.approx(height)
            assert p[:, 2].min() == pytest.approx(bottom)
            # centred on its wall (relative parts on both sides are equal)
            centre = p.mean(axis=0)[:2]
            wall_centre = np.array([2.5, 2.0])
            along = np.abs(x[f][:2])
            assert (centre - wall_centre) @ along == pytest.approx(0.0, abs=1e-12)


def test_mudbrick_tiles_cover_the_roof(mudbrick):
    pipe = preset("mudbrick_house")
    roofed = build(prefix(pipe, "roof_extrude")).mesh
    roof_area = roofed.areas()[roofed.select("roof")].sum()
    m = mudbrick.mesh
    tiles = m.select("tile")
    ins = mudbrick.inserts
    tile_slots = ins.slot[ins.asset == ins.names.index("tile")]
    assert set(tile_slots.tolist()) == set(np.flatnonzero(tiles).tolist())
    assert abs(m.areas()[tile_slots].sum() - roof_area) <= 1e-9 * roof_area
    assert len(tile_slots) > 1000
    assert "roof" not in m.symbol_counts()
    # the pointy roof: 4 faces, ridge along X at 3.8 m
    assert roofed.select("roof").sum() == 4 and roofed.bounds()[1][2] == pytest.approx(3.8)


def test_mudbrick_facades_keep_the_solid(mudbrick):
    # splits do not change the solid: its volume is the box plus the roof
    assert signed_volume(mudbrick.mesh) == pytest.approx(52 + 1.2 * 4 / 6 * (2 * 5 + 4.4))
    assert (mudbrick.mesh.attrs["part"] == 0).all()
    assert set(mudbrick.mesh.symbol_counts()) == {"wall", "window", "door", "tile", "ground"}


def test_mudbrick_same_seed_same_model(mudbrick):
    assert_same_model(mudbrick, build(preset("mudbrick_house")))
    # nothing stochastic in it: another seed gives the same house
    assert_same_model(mudbrick, build(preset("mudbrick_house"), seed=99))


# ---------------------------------------------------------------------------------------------- CGA example
@pytest.fixture(scope="module")
def cga():
    return build(preset("cga_example"))


def test_cga_example_assembles_three_solids_with_three_stories(cga):
    m = cga.mesh
    assert sorted(np.unique(m.attrs["part"]).tolist()) == [1, 2, 3]
    walls = np.abs(m.normals()[:, 2]) < 0.1
    for part in (1, 2, 3):
        floors = set(m.attrs["floor"][walls & (m.attrs["part"] == part) & (m.attrs["floor"] >= 0)].tolist())
        assert floors == {0, 1, 2}
    assert {"wall", "window", "door", "tile", "ground"} <= set(m.symbol_counts())


def test_cga_ground_floor_patterns_equally_likely_upper_floors_two_and_three():
    pipe = preset("cga_example")
    ground = prefix(pipe, "choose", 1)
    upper = prefix(pipe, "choose", 2)
    counts = {"pattern1": 0, "pattern2": 0, "pattern3": 0}
    for seed in range(150):
        m = build(ground, seed).mesh
        c = m.symbol_counts()
        for k in counts:
            counts[k] += c.get(k, 0)
        floors = m.attrs["floor"][np.isin(m.face_symbols(), list(counts))]
        assert (floors == 0).all()
    total = sum(counts.values())
    assert total > 1000  # one draw per ground-floor facade wide enough for a pattern
    assert all(abs(v / total - 1 / 3) < 0.05 for v in counts.values()), counts
    m = build(upper, 5).mesh
    up = m.attrs["floor"] >= 1
    assert set(m.face_symbols()[up & np.isin(m.face_symbols(), list(counts))]) <= {"pattern2", "pattern3"}


def test_cga_no_window_or_door_where_another_solid_covers_the_wall(cga):
    m = cga.mesh
    ins = cga.inserts
    keep = np.isin(ins.asset, [ins.names.index("window"), ins.names.index("door")])
    c = m.centroids()[ins.slot[keep]]
    # the block/wing junction (x = 6, y 2.25 … 9.75, below 7.5 m) has none
    assert not ((np.abs(c[:, 0] - 6) < 1e-6) & (c[:, 1] > 2.25) & (c[:, 1] < 9.75) & (c[:, 2] < 7.5)).any()
    # none inside another part
    solids = build(prefix(preset("cga_example"), "roof", 2)).mesh
    n = m.normals()[ins.slot[keep]]
    for part in (1, 2, 3):
        other = ins.slot[keep][m.attrs["part"][ins.slot[keep]] != part]
        sel = np.isin(ins.slot[keep], other)
        w = winding_numbers(solids.subset(solids.attrs["part"] == part), c[sel] + 1e-4 * n[sel])
        assert (w < 0.5).all()
    # but windows exist on every part
    assert set(m.attrs["part"][ins.slot[keep]].tolist()) == {1, 2, 3}


def test_cga_seed_changes_only_the_stochastic_choices(cga):
    pipe = preset("cga_example")
    assert_same_model(cga, build(pipe))
    other = build(pipe, seed=11)
    # everything before the first choice is identical
    first = prefix(pipe, "choose", 0)
    assert_same_model(build(Pipeline(first.nodes[:-1], "p", 3)), build(Pipeline(first.nodes[:-1], "p", 11)))
    # the facades are the same (same ids, same areas), only their patterns differ
    a, b = cga.mesh, other.mesh
    area_a = np.bincount(a.facade, weights=a.areas())
    area_b = np.bincount(b.facade, weights=b.areas())
    np.testing.assert_allclose(area_a, area_b)
    pat_a = {f: tuple(sorted(a.face_symbols()[a.facade == f])) for f in np.unique(a.facade)}
    pat_b = {f: tuple(sorted(b.face_symbols()[b.facade == f])) for f in np.unique(b.facade)}
    assert pat_a != pat_b
    # the roofs are not stochastic: the same tiles in the same places
    ta = cga.inserts.transform[cga.inserts.asset == cga.inserts.names.index("tile")]
    tb = other.inserts.transform[other.inserts.asset == other.inserts.names.index("tile")]
    np.testing.assert_array_equal(ta, tb)


def test_cga_tiles_hidden_in_other_solids_are_left_out(cga):
    m = cga.mesh
    ins = cga.inserts
    tiles = int((ins.asset == ins.names.index("tile")).sum())
    assert 0 < m.symbol_counts()["tile"] - tiles < 0.2 * tiles


# ---------------------------------------------------------------------------------------------- chapter 6 buildings
def test_shed_house_roof_descends_east_and_is_tiled():
    model = build(preset("shed_house"))
    m = model.mesh
    tiles = m.select("tile")
    np.testing.assert_allclose(m.normals()[tiles].mean(axis=0), [np.sin(np.radians(15)), 0, np.cos(np.radians(15))])
    assert model.inserts.counts()["tile"] == tiles.sum()
    roof = build(prefix(preset("shed_house"), "component_split", 1)).mesh
    slope = roof.select("roof")
    assert slope.sum() == 1
    assert m.areas()[tiles].sum() == pytest.approx(roof.areas()[slope].sum(), rel=1e-9)


def test_roof_test_has_tiles_and_rafters_under_the_roof():
    model = build(preset("roof_test"))
    ins = model.inserts
    assert ins.counts()["beam"] == 20 and ins.counts()["tile"] == model.mesh.symbol_counts()["tile"]
    solid = build(prefix(preset("roof_test"), "roof")).mesh
    # every rafter lies inside the house, right under a roof plane
    beam = ins.asset == ins.names.index("beam")
    centre = np.einsum("ikl,l->ik", ins.transform[beam], [0.5, 0.5, 0.5, 1.0])[:, :3]
    assert (winding_numbers(solid, centre) > 0.99).all()
    assert (centre[:, 2] > 3.0).all()
    # without the beam insert the roof has no support
    pipe = preset("roof_test")
    nodes = tuple(n for n in pipe.nodes if not (n.type == "insert" and n.params.asset == "beam"))
    assert "beam" not in build(Pipeline(nodes, "p")).inserts.counts()
