"""core.geom.weld: the rounded-key weld and the robust weld of grid points."""

import numpy as np

from core.geom.weld import weld_labels, weld_rounded


def test_weld_labels_merges_close_pairs_across_rounding_boundaries():
    tol = 1e-4
    rng = np.random.default_rng(0)
    for shift in (0.0, 0.5):  # pairs straddling cell walls and rounding boundaries, on 1 to 3 axes at once
        base = (rng.integers(0, 1000, size=(500, 3)) + shift) * tol
        near = base + rng.choice([-1, 1], size=base.shape) * 1e-13
        labels, reps = weld_labels(np.concatenate([base, near]), tol)
        assert len(reps) == len(np.unique(base, axis=0))
        assert np.array_equal(labels[:500], labels[500:])
    far = np.array([[0.0, 0, 0], [3 * tol, 0, 0], [0, 3 * tol, 0]])
    assert len(weld_labels(far, tol)[1]) == 3



def test_weld_rounded_merges_as_the_row_wise_unique_does():
    rng = np.random.default_rng(3)
    base = np.round(rng.uniform(-50, 50, (300, 3)), 3)
    pos = base[rng.integers(0, 300, 2000)] + rng.uniform(-2e-7, 2e-7, (2000, 3))
    for p in (pos, np.r_[pos, [[1e9, -1e9, 3e8]]]):  # the second spans more than one int64 key holds
        first, inverse = weld_rounded(p, 1e-5)
        key = np.round(p / 1e-5).astype(np.int64)
        _, f_ref, i_ref = np.unique(key, axis=0, return_index=True, return_inverse=True)
        np.testing.assert_array_equal(first, f_ref)
        np.testing.assert_array_equal(inverse, i_ref.reshape(-1))
