"""CSR graph helpers shared by the graph steps (cascade levels, collapse BFS)."""

from __future__ import annotations

import numpy as np


def ranges(start: np.ndarray, count: np.ndarray) -> np.ndarray:
    """(sum(count),) int64: the concatenated ``arange(start[i], start[i] + count[i])``."""
    return np.repeat(start - np.cumsum(count) + count, count) + np.arange(int(count.sum()), dtype=np.int64)


def row_entries(indptr: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(entries (E,) int64, counts (R,) int64)``: the positions in the CSR data array of every entry of
    ``rows`` (R,) int, row after row, and how many each row has (vectorized; no loop over rows)."""
    starts = indptr[rows]
    counts = indptr[rows + 1] - starts
    return ranges(starts, counts), counts
