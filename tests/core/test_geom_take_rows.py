"""core.geom.csr.take_rows: the same rows, bytes for bytes, as numpy's row gather."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from core.geom.csr import take_rows


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 40), k=st.integers(1, 5), m=st.integers(0, 60), dtype=st.sampled_from(
    [np.float64, np.float32, np.int64, np.int32]), seed=st.integers(0, 2**31 - 1))
def test_take_rows_equals_the_row_gather(n, k, m, dtype, seed):
    rng = np.random.default_rng(seed)
    table = (rng.standard_normal((n, k)) * 100).astype(dtype)
    idx = rng.integers(0, n, m)
    got = take_rows(table, idx)
    want = table[idx]
    assert got.dtype == want.dtype and got.shape == want.shape
    assert got.tobytes() == want.tobytes()


def test_take_rows_keeps_nan_and_negative_zero_bits_and_reads_views():
    table = np.array([[np.nan, -0.0, 1.0], [2.0, 3.0, np.inf]])
    assert take_rows(table, [1, 0, 0]).tobytes() == table[[1, 0, 0]].tobytes()
    view = np.arange(24.0).reshape(4, 6)[:, ::2]  # not contiguous
    np.testing.assert_array_equal(take_rows(view, [3, 1]), view[[3, 1]])
    assert take_rows(np.zeros((0, 3)), np.zeros(0, np.int64)).shape == (0, 3)
