"""Gable roofs on any simple lot: the hip roof's straight skeleton with a vertical gable on each wing's short edge;
closed, outward, every plane at the pitch, volumes exact."""

import numpy as np
import pytest
from grammar_util import run, signed_volume
from test_grammar_mass import assert_outward

from core.errors import ProblemList
from core.grammar.roof_polygons import gable_roof_polygon
from core.mesh import Mesh

TAN = np.tan(np.radians(30))
LOTS = {  # footprint, wing ends (gables), arm width
    "L": ([0, 0, 10, 0, 10, 4, 4, 4, 4, 10, 0, 10], 2),
    "T": ([0, 0, 12, 0, 12, 4, 8, 4, 8, 12, 4, 12, 4, 4, 0, 4], 3),
    "U": ([0, 0, 12, 0, 12, 10, 8, 10, 8, 4, 4, 4, 4, 10, 0, 10], 2),
    "L with a collinear corner": ([0, 0, 5, 0, 10, 0, 10, 4, 4, 4, 4, 10, 0, 10], 2),
}


def roofed(fp, kind, overhang=0.0, pitch=30):
    lot = {"type": "extrude", "footprint": fp, "height": 3, "symbol": "m"}
    return run(lot, {"type": "roof", "input": "m", "kind": kind, "pitch": pitch, "overhang": overhang}).mesh


def check_planes(m, pitch=30):
    """Every roof face is a gable end (vertical), a plane at the pitch or the eaves' underside (facing down);
    returns the number of gable ends."""
    nz = m.normals()[m.select("roof")][:, 2]
    nz = nz[nz > -1e-9]
    vertical = np.abs(nz) < 1e-9
    assert nz[~vertical] == pytest.approx(np.cos(np.radians(pitch)), abs=1e-9)
    return int(vertical.sum())


@pytest.mark.parametrize("name", list(LOTS))
def test_wings_get_gable_ends_and_the_gable_adds_the_end_wedges_to_the_hip(name):
    fp, ends = LOTS[name]
    g, h = roofed(fp, "gable"), roofed(fp, "hip")
    assert_outward(g)
    assert check_planes(g) == ends
    # each 4 m wide wing end: the hip's end triangle becomes a vertical gable, the roof gains a pyramid of base
    # (4 × 2 tan 30° / 2) and depth 2: 4² · 2 tan 30° / 12
    assert signed_volume(g) == pytest.approx(signed_volume(h) + ends * 16 * 2 * TAN / 12, rel=1e-12)
    assert g.bounds()[1][2] == pytest.approx(3 + 2 * TAN, abs=1e-9)  # the ridge: half the 4 m width at 30°


def test_a_trapezoid_gets_gables_on_its_slanted_sides():
    g = roofed([0, 0, 10, 0, 8, 4, 2, 4], "gable")
    assert_outward(g)
    assert check_planes(g) == 2
    # z = tan 30° · min(y, 4 − y) over the trapezoid of width 10 − y: ∫ = 32 tan 30°
    assert signed_volume(g) == pytest.approx(32 * 3 + 32 * TAN, rel=1e-12)
    ridge = g.points[np.isclose(g.points[:, 2], 3 + 2 * TAN)]
    assert sorted(ridge[:, 0].tolist()) == pytest.approx([1.0, 9.0]) and ridge[:, 1] == pytest.approx(2.0)


def test_overhang_reaches_out_horizontally_at_gable_ends_and_down_the_planes_elsewhere():
    g = roofed(LOTS["L"][0], "gable", overhang=0.5)
    assert_outward(g)
    assert check_planes(g) == 2
    lo, hi = g.bounds()
    assert [lo[0], lo[1], hi[0], hi[1]] == pytest.approx([-0.5 * np.cos(np.radians(30)), -0.5 * np.cos(np.radians(30)),
                                                         10.5, 10.5])
    assert g.subset(g.select("roof")).bounds()[0][2] == pytest.approx(3 - 0.25) and hi[2] == pytest.approx(3 + 2 * TAN)
    assert int((g.normals()[g.select("roof")][:, 2] < 0).sum()) == 6  # the underside of the eaves, one per edge


@pytest.mark.parametrize("overhang", [0.0, 0.5])
def test_the_skeleton_gable_of_a_rectangle_is_the_rectangle_roof(overhang):
    c = np.array([[0, 0, 3], [10, 0, 3], [10, 6, 3], [0, 6, 3.0]])
    p, faces = gable_roof_polygon(c, 30, 0.0, overhang)
    general = Mesh.from_faces(p, faces)
    rect = run({"type": "box", "size": [10, 6, 3], "symbol": "h"},
               {"type": "roof", "input": "h", "kind": "gable", "pitch": 30, "overhang": overhang}).mesh
    rect = rect.subset(rect.select("roof"))
    assert general.n_faces == rect.n_faces
    assert signed_volume(general) == pytest.approx(signed_volume(rect), rel=1e-12)
    np.testing.assert_allclose(general.bounds(), rect.bounds(), atol=1e-12)


def test_height_sets_the_ridge_and_lots_without_a_ridge_are_refused():
    lot = {"type": "extrude", "footprint": LOTS["L"][0], "height": 3, "symbol": "m"}
    g = run(lot, {"type": "roof", "input": "m", "kind": "gable", "height": 2.0}).mesh
    assert_outward(g)
    assert g.bounds()[1][2] == pytest.approx(5.0) and check_planes(g, np.degrees(np.arctan(1.0))) == 2
    with pytest.raises(ProblemList, match="ridge for a gable roof"):
        roofed([0, 0, 6, 0, 3, 5], "gable")


def test_random_lots_get_closed_gable_roofs_at_the_pitch():
    rng = np.random.default_rng(12)
    built = 0
    for _ in range(30):
        n = int(rng.integers(3, 31))
        ang = np.sort(rng.uniform(0, 2 * np.pi, n))
        r = rng.uniform(3, 8, n)  # star-shaped about the origin, concave in general
        fp = np.c_[r * np.cos(ang), r * np.sin(ang)].reshape(-1).tolist()
        for overhang in (0.0, 0.4):
            try:
                g = roofed(fp, "gable", overhang)
            except ProblemList as exc:
                assert "ridge for a gable roof" in str(exc)  # 6 of the 60: every plane meets at one apex
                continue
            assert_outward(g)
            check_planes(g)
            built += 1
    assert built == 54
