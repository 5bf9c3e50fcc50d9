"""Setback (CGA setback(d){ front: … | remainder: … }): bands along chosen edges, tiling the face."""

import numpy as np
import pytest
from grammar_util import run

from core.errors import ProblemList

LOT = [{"type": "box", "size": [10, 20, 3], "symbol": "b"},
       {"type": "group_normal", "input": "b", "direction": [0, 0, 1], "angle": 1, "symbol": "lot"}]


def test_setback_of_the_front_edge():
    m = run(*LOT, {"type": "setback", "input": "lot", "distance": 3, "edges": ["front"], "symbol": "yard",
                   "remainder": "site"}).mesh
    a = m.areas()
    assert a[m.select("yard")].sum() == pytest.approx(30.0) and a[m.select("site")].sum() == pytest.approx(170.0)
    yard = m.points[m.face_points[m.face_offsets[np.flatnonzero(m.select("yard"))[0]]:][:4]]
    assert yard[:, 1].max() == pytest.approx(3.0) and np.allclose(yard[:, 2], 3.0)
    np.testing.assert_allclose(m.normals()[m.select(["yard", "site"])], [[0, 0, 1]] * 2, atol=1e-12)


def test_setback_of_two_edges_and_of_a_rotated_lot():
    m = run(*LOT, {"type": "setback", "input": "lot", "distance": 2, "edges": ["front", "left"], "symbol": "yard",
                   "remainder": "site"}).mesh
    a = m.areas()
    assert a[m.select("yard")].sum() == pytest.approx(10 * 2 + 18 * 2)
    assert a[m.select("site")].sum() == pytest.approx(8 * 18)
    # the labels follow the shape's scope: rotated 90°, the front is the old right side
    r = run(LOT[0], {"type": "rotate", "input": "b", "angles": [0, 0, 90]}, LOT[1],
            {"type": "setback", "input": "lot", "distance": 3, "edges": ["front"], "symbol": "yard"}).mesh
    assert r.areas()[r.select("yard")].sum() == pytest.approx(30.0)


def test_setback_all_edges_and_nil():
    m = run(*LOT, {"type": "setback", "input": "lot", "distance": 1, "edges": ["all"], "symbol": "NIL",
                   "remainder": "court"}).mesh
    assert "setback" not in m.symbol_counts() and m.symbol_counts()["court"] == 1
    assert m.areas()[m.select("court")].sum() == pytest.approx(8 * 18)


def test_a_setback_deeper_than_a_concave_lot_allows_is_refused_with_the_face():
    lot = [{"type": "extrude", "footprint": [0, 0, 4, 0, 4, 1, 1, 1, 1, 3, 0, 3], "height": 3, "symbol": "b"},
           {"type": "group_normal", "input": "b", "direction": [0, 0, 1], "angle": 1, "symbol": "lot"}]
    # the 1 m wide wings: 0.6 m all round takes the whole lot (tests/core/test_cga_setback.py), 0.6 m of two edges
    # is more than the offset allows
    m = run(*lot, {"type": "setback", "input": "lot", "distance": 0.6, "edges": ["all"], "remainder": "site"}).mesh
    assert "site" not in m.symbol_counts() and m.areas()[m.select("setback")].sum() == pytest.approx(6.0)
    with pytest.raises(ProblemList, match=r"a setback the concave face \d+ allows"):
        run(*lot, {"type": "setback", "input": "lot", "distance": 0.6, "edges": ["front", "back"]})
