"""Offset (CGA offset(d)): insets in the face's plane, inside and border tiling the face."""

import numpy as np
import pytest
from grammar_util import run

from core.errors import ProblemList

HOUSE = [{"type": "box", "size": [6, 4, 3], "symbol": "house"},
         {"type": "group_normal", "input": "house", "direction": [0, -1, 0], "symbol": "front"}]


def test_inset_of_a_wall_tiles_it():
    m = run(*HOUSE, {"type": "offset", "input": "front", "distance": -0.5, "inside": "panel", "border": "frame"}).mesh
    c = m.symbol_counts()
    assert c["panel"] == 1 and c["frame"] == 4
    area = m.areas()
    assert area[m.select("panel")].sum() == pytest.approx(5 * 2)
    assert area[m.select("frame")].sum() == pytest.approx(6 * 3 - 5 * 2)
    # the inside lies in the wall's plane, its normal unchanged
    np.testing.assert_allclose(m.normals()[m.select("panel")][0], [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(m.normals()[m.select("frame")], [[0, -1, 0]] * 4, atol=1e-12)


def test_inset_of_a_concave_cap_and_cga_inside_only():
    lot = {"type": "extrude", "footprint": [0, 0, 4, 0, 4, 1, 1, 1, 1, 3, 0, 3], "height": 3, "symbol": "b"}
    top = {"type": "group_normal", "input": "b", "direction": [0, 0, 1], "angle": 1, "symbol": "top"}
    m = run(lot, top, {"type": "offset", "input": "top", "distance": -0.2, "inside": "court", "border": "NIL"}).mesh
    assert m.symbol_counts()["court"] == 1 and "top" not in m.symbol_counts()
    # the L (6 m²) inset by 0.2: arms 0.6 wide, lengths 3.6 and 2.6 less the shared 0.6 × 0.6
    assert m.areas()[m.select("court")].sum() == pytest.approx(0.6 * 3.6 + 0.6 * 2.6 - 0.36)


def test_too_deep_an_inset_is_refused_with_the_face():
    with pytest.raises(ProblemList, match="nodes\\[2\\].distance"):
        run(*HOUSE, {"type": "offset", "input": "front", "distance": -2.0})
