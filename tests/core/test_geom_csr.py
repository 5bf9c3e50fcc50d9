"""core.geom.csr: owners, ranges and gathers over CSR rows, against plain Python loops."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from core.geom import csr

counts_st = st.lists(st.integers(0, 6), min_size=0, max_size=30).map(lambda c: np.array(c, np.int64))


@settings(max_examples=60, deadline=None)
@given(counts_st)
def test_owners_local_index_and_offsets_match_loops(counts):
    assert csr.owners(counts).tolist() == [i for i, c in enumerate(counts) for _ in range(c)]
    assert csr.local_index(counts).tolist() == [k for c in counts for k in range(c)]
    off = csr.offsets_of(counts)
    assert off.dtype == np.int64 and off.tolist() == [0, *np.cumsum(counts).tolist()]
    assert csr.owners(counts).dtype == csr.local_index(counts).dtype == np.int64


@settings(max_examples=60, deadline=None)
@given(counts_st, st.integers(0, 2**31))
def test_ranges_rows_and_gathers_match_loops(counts, seed):
    rng = np.random.default_rng(seed)
    start = rng.integers(0, 100, len(counts))
    assert csr.ranges(start, counts).tolist() == [s + k for s, c in zip(start, counts) for k in range(c)]
    indptr = csr.offsets_of(counts)
    rows = rng.integers(0, len(counts), 8) if len(counts) else np.zeros(0, np.int64)
    entries, offsets = csr.row_gather(indptr, rows)
    assert entries.tolist() == [e for r in rows for e in range(indptr[r], indptr[r + 1])]
    assert np.diff(offsets).tolist() == counts[rows].tolist()
    e2, c2 = csr.row_entries(indptr, rows)
    assert np.array_equal(e2, entries) and np.array_equal(c2, counts[rows])


@settings(max_examples=60, deadline=None)
@given(counts_st)
def test_next_in_row_is_cyclic_within_each_row(counts):
    off = csr.offsets_of(counts)
    expected = [off[i] + (k + 1) % c for i, c in enumerate(counts) for k in range(c)]
    assert csr.next_in_row(off).tolist() == expected


def test_row_blocks_cover_the_rows_in_order_with_bounded_entries():
    counts = np.array([5, 1, 1, 9, 0, 2, 2, 2, 30, 1])
    off = csr.offsets_of(counts)
    blocks = list(csr.row_blocks(off, 6))
    assert blocks[0][0] == 0 and blocks[-1][1] == len(counts)
    assert all(a[1] == b[0] for a, b in zip(blocks, blocks[1:]))
    assert all(r1 - r0 == 1 or off[r1] - off[r0] <= 6 for r0, r1 in blocks)  # one big row may exceed the block
    assert list(csr.row_blocks(csr.offsets_of(np.zeros(0, np.int64)), 6)) == []


def test_run_starts_marks_the_first_of_each_run():
    assert csr.run_starts(np.array([1, 1, 2, 3, 3, 3])).tolist() == [True, False, True, True, False, False]
    assert csr.run_starts(np.zeros(0)).tolist() == []
