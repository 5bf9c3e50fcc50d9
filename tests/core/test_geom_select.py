"""core.geom.select: masks of items whose symbol is among some names."""

import numpy as np

from core.geom.select import name_table, symbol_mask, table_mask


def test_symbol_mask_selects_by_name_star_and_ignores_unknown_names():
    table = ["", "wall", "roof", "window"]
    ids = np.array([1, 2, 3, 1, 0], np.int32)
    assert symbol_mask(ids, table, "wall").tolist() == [True, False, False, True, False]
    assert symbol_mask(ids, table, ["roof", "window", "tile"]).tolist() == [False, True, True, False, False]
    assert symbol_mask(ids, table, ("*",)).all()
    assert not symbol_mask(ids, table, []).any()
    assert symbol_mask(np.zeros(0, np.int32), [], "wall").tolist() == []


def test_table_mask_treats_ids_outside_the_table_as_unselected():
    wanted = name_table(["tile", "beam"], ["beam"])
    assert wanted.tolist() == [False, True]
    assert table_mask(np.array([-1, 0, 1, 2]), wanted).tolist() == [False, False, True, False]
    assert table_mask(np.array([0, 1]), np.zeros(0, bool)).tolist() == [False, False]
