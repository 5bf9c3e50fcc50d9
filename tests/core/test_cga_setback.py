"""setback on concave faces: the polygon offset of the chosen edges, bands and remainder tiling the face."""

import numpy as np
import pytest
from grammar_util import run

from core.errors import ProblemList
from core.grammar import build
from core.grammar.cga_file import compile_rules

L_LOT = [0, 0, 10, 0, 10, 4, 4, 4, 4, 10, 0, 10]  # 64 m², wings 4 m wide
T_LOT = [0, 0, 12, 0, 12, 3, 8, 3, 8, 9, 4, 9, 4, 3, 0, 3]  # 60 m²
U_LOT = [0, 0, 9, 0, 9, 8, 6, 8, 6, 3, 3, 3, 3, 8, 0, 8]  # 57 m²


def setback(fp, edges, d):
    lot = [{"type": "extrude", "footprint": fp, "height": 3, "symbol": "b"},
           {"type": "group_normal", "input": "b", "direction": [0, 0, 1], "angle": 1, "symbol": "lot"}]
    return run(*lot, {"type": "setback", "input": "lot", "distance": d, "edges": edges, "symbol": "yard",
                      "remainder": "site"}).mesh


def areas(m):
    a = m.areas()
    return float(a[m.select("yard")].sum()), float(a[m.select("site")].sum()), m.symbol_counts()


def ring(m, name):
    f = int(np.flatnonzero(m.select(name))[0])
    return m.points[m.face_points[m.face_offsets[f]:m.face_offsets[f + 1]]]


def test_the_back_edges_of_an_l_lot():
    m = setback(L_LOT, ["back"], 1.0)  # the edges facing +y: the inner one (y = 4) and the top one (y = 10)
    yard, site, counts = areas(m)
    assert counts["yard"] == 2 and counts["site"] == 1
    assert yard == pytest.approx(6.0 + 4.0) and site == pytest.approx(54.0)
    # the remainder is the L with both edges moved down by 1 m, its corners sliding along the kept edges
    got = {tuple(np.round(p[:2], 9)) for p in ring(m, "site")}
    assert got == {(0, 0), (10, 0), (10, 3), (4, 3), (4, 9), (0, 9)}
    np.testing.assert_allclose(ring(m, "site")[:, 2], 3.0)
    np.testing.assert_allclose(m.normals()[m.select(["yard", "site"])][:, 2], 1.0)


def test_all_edges_give_the_inset_polygon():
    m = setback(L_LOT, ["all"], 1.0)
    yard, site, counts = areas(m)
    assert counts["yard"] == 6 and site == pytest.approx(8 * 2 + 2 * 6) and yard == pytest.approx(64 - 28)
    got = {tuple(np.round(p[:2], 9)) for p in ring(m, "site")}
    assert got == {(1, 1), (9, 1), (9, 3), (3, 3), (3, 9), (1, 9)}
    # a corner between two chosen edges is shared along its bisector: the bands are quadrilaterals, the inner
    # corner's two bands meeting on the segment from (4, 4) to (3, 3)
    yards = np.flatnonzero(m.select("yard"))
    assert (np.diff(m.face_offsets)[yards] == 4).all()
    quads = [{tuple(np.round(p[:2], 9)) for p in m.points[m.face_points[m.face_offsets[f]:m.face_offsets[f + 1]]]}
             for f in yards]
    assert sum({(4, 4), (3, 3)} <= q for q in quads) == 2


@pytest.mark.parametrize("fp, area", [(L_LOT, 64.0), (T_LOT, 60.0), (U_LOT, 57.0)])
@pytest.mark.parametrize("edges", [["all"], ["front"], ["back"], ["left", "right"], ["front", "back"]])
def test_bands_and_remainder_tile_concave_lots(fp, area, edges):
    m = setback(fp, edges, 0.5)
    yard, site, counts = areas(m)
    assert yard + site == pytest.approx(area, rel=1e-12)
    assert counts["site"] == 1 and yard > 0
    pieces = m.select(["yard", "site"])
    np.testing.assert_allclose(m.normals()[pieces], [[0, 0, 1]] * int(pieces.sum()), atol=1e-12)
    assert (m.areas()[pieces] > 0).all()


def test_the_u_lot_inset_area():
    # all edges 0.5 m: perimeter 44 m, the inset loses 0.5 × 44 − 0.25 × (6 convex − 2 reflex corners) = 21 m²
    yard, site, _ = areas(setback(U_LOT, ["all"], 0.5))
    assert site == pytest.approx(57 - 21, rel=1e-12) and yard == pytest.approx(21.0, rel=1e-12)


NARROW_L = [0, 0, 10, 0, 10, 2, 4, 2, 4, 10, 0, 10]  # 52 m²: a 2 m wing along x, a 4 m wing along y


def test_every_edge_past_the_offsets_events_by_the_straight_skeleton():
    # 1.5 m all round closes the 2 m wing (at 1 m): the remainder is the 4 m wing's inset, 1 × 7 m
    m = setback(NARROW_L, ["all"], 1.5)
    yard, site, counts = areas(m)
    assert counts["site"] == 1 and counts["yard"] == 6
    assert site == pytest.approx(7.0, rel=1e-9) and yard == pytest.approx(45.0, rel=1e-9)
    assert {tuple(np.round(p[:2], 9)) for p in ring(m, "site")} == {(1.5, 1.5), (2.5, 1.5), (2.5, 8.5), (1.5, 8.5)}
    np.testing.assert_allclose(m.normals()[m.select(["yard", "site"])][:, 2], 1.0)
    # past the skeleton's highest node (2 m on the L's 4 m wings) the bands are the whole lot
    yard, site, counts = areas(setback(L_LOT, ["all"], 2.5))
    assert yard == pytest.approx(64.0, rel=1e-9) and "site" not in counts and counts["yard"] == 6


def test_too_deep_a_setback_of_some_edges_is_refused():
    with pytest.raises(ProblemList, match="leaves the face|shrinks") as exc:
        setback(U_LOT, ["left"], 4.0)  # the left wing is 3 m wide
    assert "with every edge chosen its straight skeleton would" in str(exc.value)


def test_setback_of_a_concave_lot_in_a_rule_file():
    text = """footprint(0, 0, 10, 0, 10, 4, 4, 4, 4, 10, 0, 10)
Lot --> extrude(3) Mass
Mass --> comp(f) { top: Top }
Top --> setback(1) { back: Yard | remainder: Site }
"""
    m = build(compile_rules(text, "t.cga")).mesh
    a = m.areas()
    assert a[m.select("Yard")].sum() == pytest.approx(10.0) and a[m.select("Site")].sum() == pytest.approx(54.0)


@pytest.mark.parametrize("seed", range(12))
def test_random_concave_lots_tile_or_are_refused(seed):
    # star-shaped lots of 5 … 30 corners: a setback of every edge tiles the lot (bands + remainder = its area, every
    # piece facing up), by the offset or past its events by the straight skeleton
    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 31))
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    rad = rng.uniform(4.0, 10.0, n)
    fp = np.c_[rad * np.cos(ang), rad * np.sin(ang)]
    x, y = fp[:, 0], fp[:, 1]
    area = 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    for d in (0.02, 0.5, 3.0):
        yard, site, counts = areas(setback(fp.reshape(-1).tolist(), ["all"], d))
        assert yard + site == pytest.approx(area, rel=1e-9)
        m = setback(fp.reshape(-1).tolist(), ["all"], d)
        pieces = m.select(["yard", "site"])
        assert (m.normals()[pieces][:, 2] > 1 - 1e-9).all() and (m.areas()[pieces] > 0).all()
