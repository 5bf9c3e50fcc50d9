"""extrude of selected faces along their normals and taper: closed, outward, volume-exact."""

import numpy as np
import pytest
from grammar_util import run, signed_volume
from test_grammar_mass import assert_outward

from core.errors import ProblemList
from core.grammar import build
from core.grammar.cga_file import compile_rules

BOX = {"type": "box", "size": [2, 3, 4], "symbol": "b"}
COMP = {"type": "component_split", "input": "b", "top": "t", "right": "r"}


@pytest.mark.parametrize("distance, volume", [(1.5, 33.0), (-1.0, 18.0)])
def test_extruding_the_top_face_grows_or_carves_the_solid(distance, volume):
    m = run(BOX, COMP, {"type": "extrude_faces", "input": "t", "distance": distance, "symbol": "x"}).mesh
    assert_outward(m)
    assert signed_volume(m) == pytest.approx(volume, abs=1e-12)
    assert m.symbol_counts() == {"b": 4, "r": 1, "x": 5} and m.n_faces == 10
    assert m.bounds()[1].tolist() == [2, 3, max(4, 4 + distance)]


def test_a_side_face_extrudes_along_its_own_normal():
    m = run(BOX, COMP, {"type": "extrude_faces", "input": "r", "distance": 1.0}).mesh
    assert_outward(m)
    assert signed_volume(m) == pytest.approx(24 + 3 * 4 * 1, abs=1e-12)
    assert m.bounds()[1].tolist() == [3, 3, 4]


def test_solid_mode_stands_a_closed_solid_on_each_face():
    roof = {"type": "roof", "input": "b", "kind": "gable", "pitch": 30, "symbol": "roof"}
    m = run(BOX, roof, {"type": "extrude_faces", "input": "roof", "distance": 0.2, "mode": "solid",
                        "symbol": "slab"}).mesh
    assert_outward(m)  # the house and every slab, each a closed part
    planes = run(BOX, roof).mesh
    slope = planes.areas()[planes.select("roof") & (np.abs(planes.normals()[:, 2]) > 0.1)]
    slabs = [signed_volume(m.subset(m.attrs["part"] == p)) for p in np.unique(m.attrs["part"]) if p > 0]
    assert sorted(slabs) == pytest.approx(sorted(0.2 * planes.areas()[planes.select("roof")]), abs=1e-12)
    assert len(slope) == 2 and slope == pytest.approx([3 * 1 / np.cos(np.radians(30))] * 2)  # half of 2 m, 3 m long


def test_faces_of_no_solid_become_solids_and_negative_distances_keep_them_outward():
    copy = {"type": "copy", "input": "t", "symbol": "lone", "offset": 1.0}
    for d in (0.5, -0.5):
        m = run(BOX, COMP, copy, {"type": "extrude_faces", "input": "lone", "distance": d}).mesh
        assert_outward(m)
        lone = m.subset(m.attrs["part"] == 1)
        assert signed_volume(lone) == pytest.approx(6 * 0.5, abs=1e-12) and lone.n_faces == 6
        assert lone.bounds()[0][2] == pytest.approx(5 + min(d, 0))


@pytest.mark.parametrize("height, volume", [(1.5, 24 + 6 * 1.5 / 3), (-1.0, 24 - 6 / 3)])
def test_taper_draws_a_face_up_to_its_apex(height, volume):
    m = run(BOX, COMP, {"type": "taper", "input": "t", "height": height, "symbol": "spire"}).mesh
    assert_outward(m)
    assert signed_volume(m) == pytest.approx(volume, abs=1e-12)
    apex = m.points[m.face_points[m.face_offsets[np.flatnonzero(m.select("spire"))[0]] + 2]]
    assert apex.tolist() == pytest.approx([1.0, 1.5, 4 + height])


def test_taper_solid_and_random_polygons():
    rng = np.random.default_rng(4)
    for _ in range(20):
        n = int(rng.integers(3, 30))
        ang = np.sort(rng.uniform(0, 2 * np.pi, n))
        r = rng.uniform(2, 5, n)  # star-shaped about the origin, concave in general
        fp = np.c_[r * np.cos(ang), r * np.sin(ang)].reshape(-1).tolist()
        lot = {"type": "extrude", "footprint": fp, "height": 3, "symbol": "m"}
        top = {"type": "component_split", "input": "m", "top": "t", "side": "s"}
        base = run(lot)
        area = base.mesh.areas()[np.argmax(base.mesh.normals()[:, 2])]
        m = run(lot, top, {"type": "extrude_faces", "input": "s", "distance": 0.3, "mode": "solid"},
                {"type": "extrude_faces", "input": "t", "distance": 2.0}).mesh
        assert_outward(m)
        parts = {int(p): signed_volume(m.subset(m.attrs["part"] == p)) for p in np.unique(m.attrs["part"])}
        assert parts[0] == pytest.approx(area * 5, rel=1e-9)
        walls = base.mesh.areas()[np.abs(base.mesh.normals()[:, 2]) < 0.5]
        assert sorted(v for p, v in parts.items() if p) == pytest.approx(sorted(0.3 * walls), rel=1e-9)


def test_taper_refuses_a_face_not_star_shaped_about_its_centroid():
    lot = {"type": "extrude", "footprint": [0, 0, 4, 0, 4, 1, 1, 1, 1, 4, 0, 4], "height": 3, "symbol": "m"}
    top = {"type": "component_split", "input": "m", "top": "t"}
    with pytest.raises(ProblemList, match="star-shaped about their centroid"):
        run(lot, top, {"type": "taper", "input": "t", "height": 2})
    with pytest.raises(ProblemList, match="a height other than 0"):
        run(BOX, COMP, {"type": "taper", "input": "t", "height": 0})


def test_rule_files_extrude_faces_and_taper():
    text = ("footprint(0, 0, 2, 0, 2, 3, 0, 3)\nLot --> extrude(4) M\nM --> comp(f) { top: T | right: R }\n"
            "T --> taper(1.5) Spire\nR --> extrude(1, mode = solid) Annex\n")
    m = build(compile_rules(text, "x.cga")).mesh
    assert_outward(m)
    assert m.symbol_counts() == {"M": 4, "R": 1, "Spire": 4, "Annex": 6}
    assert signed_volume(m) == pytest.approx(24 + 3 + 12, abs=1e-12)
