"""CSR rows: owners, ranges and gathers over ``(offsets, data)`` arrays (faces and their corners, graph rows).

A CSR table keeps the entries of row ``i`` at ``offsets[i]:offsets[i + 1]``; ``counts`` are the row sizes
``np.diff(offsets)``. Everything here is vectorized over rows; no loop runs over rows.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np


def offsets_of(counts: np.ndarray) -> np.ndarray:
    """(R + 1,) int64 row pointer of rows with ``counts`` (R,) entries: ``[0, cumsum(counts)]``."""
    counts = np.asarray(counts)
    out = np.zeros(len(counts) + 1, dtype=np.int64)
    np.cumsum(counts, out=out[1:])
    return out


def owners(counts: np.ndarray) -> np.ndarray:
    """(sum(counts),) int64 row of every entry: ``i`` repeated ``counts[i]`` times."""
    counts = np.asarray(counts)
    return np.repeat(np.arange(len(counts), dtype=np.int64), counts)


def local_index(counts: np.ndarray) -> np.ndarray:
    """(sum(counts),) int64 position of every entry inside its row (0, 1, … per row)."""
    counts = np.asarray(counts)
    return np.arange(int(counts.sum()), dtype=np.int64) - np.repeat(np.cumsum(counts) - counts, counts)


def ranges(start: np.ndarray, count: np.ndarray) -> np.ndarray:
    """(sum(count),) int64: the concatenated ``arange(start[i], start[i] + count[i])``."""
    return np.repeat(start - np.cumsum(count) + count, count) + np.arange(int(count.sum()), dtype=np.int64)


def row_entries(indptr: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(entries (E,) int64, counts (R,) int64)``: the positions in the CSR data array of every entry of
    ``rows`` (R,) int, row after row, and how many each row has."""
    starts = indptr[rows]
    counts = indptr[rows + 1] - starts
    return ranges(starts, counts), counts


def row_gather(indptr: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(entries (E,) int64, offsets (R + 1,) int64)``: the data positions of the entries of ``rows`` (R,)
    int, row after row, as a new CSR table (the entries of ``rows[j]`` at ``offsets[j]:offsets[j + 1]``)."""
    rows = np.asarray(rows, np.int64)
    entries, counts = row_entries(indptr, rows)
    return entries, offsets_of(counts)


def next_in_row(offsets: np.ndarray) -> np.ndarray:
    """(C,) int64 position of the next entry of the same row, cyclic (a face's next corner)."""
    c = np.arange(int(offsets[-1]), dtype=np.int64) + 1
    sizes = np.diff(offsets)
    c[offsets[1:][sizes > 0] - 1] = offsets[:-1][sizes > 0]
    return c


def row_blocks(offsets: np.ndarray, block: int) -> Iterator[tuple[int, int]]:
    """Yield ``(r0, r1)`` ranges of consecutive rows with about ``block`` entries each (at least one row), so
    that the entry-level temporaries of one block stay small."""
    n = len(offsets) - 1
    r0 = 0
    while r0 < n:
        r1 = min(max(int(np.searchsorted(offsets, offsets[r0] + block, side="right")) - 1, r0 + 1), n)
        yield r0, r1
        r0 = r1


def run_starts(sorted_values: np.ndarray) -> np.ndarray:
    """(K,) bool: True where a run of equal values of a sorted (K,) array starts."""
    run = np.ones(len(sorted_values), dtype=bool)
    run[1:] = sorted_values[1:] != sorted_values[:-1]
    return run


def take_rows(table: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``table[idx]`` of a 2-D ``table`` (N, k), as a 1-D take of one opaque item per row: the same bytes,
    2–3× faster than numpy's row gather for small rows (points, colours)."""
    table = np.ascontiguousarray(table)
    if table.ndim != 2 or table.shape[1] == 0:
        return table[idx]
    item = np.dtype((np.void, table.itemsize * table.shape[1]))
    return table.view(item).reshape(-1).take(np.asarray(idx, np.intp)).view(table.dtype).reshape(-1,
                                                                                             table.shape[1])
