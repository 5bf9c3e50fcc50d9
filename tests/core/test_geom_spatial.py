"""core.geom.spatial: BoxHash box queries (NearestHash is tested with the grid transfer in test_aging_transfer)."""

import numpy as np

from core.geom.spatial import BoxHash, hash_cell


def test_hash_cell_stays_near_the_box_size_for_many_small_boxes_over_few_points():
    # the T-junction repair's case: more query boxes (short edges) than points
    rng = np.random.default_rng(3)
    lo = rng.uniform(0, 10, size=(5000, 3))
    hi = lo + 0.1
    pts = rng.uniform(0, 10, size=(200, 3))
    h = hash_cell(lo, hi, len(pts), 0.1)
    assert h == 0.1
    # a big box over many points still coarsens the cell until the cells fit the budget
    assert hash_cell(np.zeros((1, 3)), np.full((1, 3), 100.0), 1000, 0.1) == 0.1 * 2 ** 7
    # the pairs are exactly the points inside each box
    got = set()
    for b, p in BoxHash(pts, h).pairs(lo, hi):
        got |= set(zip(b.tolist(), p.tolist()))
    inside = np.all((pts[None] >= lo[:, None]) & (pts[None] <= hi[:, None]), axis=2)
    assert got == set(zip(*map(lambda a: a.tolist(), np.nonzero(inside))))
