"""Vertex welding by quantized keys: points closer than about a tolerance become one point.

Two welds, for two tolerance contracts:

- :func:`weld_rounded` rounds every coordinate to a multiple of ``tol``; points with equal rounded keys are
  one point, numbered in the order of their sorted keys. Fast and simple, but two points straddling a
  rounding boundary stay apart however close they are (fine for points that are either equal or far apart:
  the corners of aged pieces, meshes from the grammar).
- :func:`weld_labels` guarantees that points closer than ``tol / 64`` merge wherever they lie (shifted
  lattices near cell walls, groups joined transitively), numbered by their lowest point index (the grid).
"""

from __future__ import annotations

import numpy as np

from .csr import owners
from .hashing import repeated_rows


def weld_rounded(points: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Merge points (C, 3) with equal keys ``round(p / tol)``: ``(first (U,) int64, inverse (C,) int64)`` —
    the first point of each merged point, in the order of the sorted keys (x, then y, then z), and the
    merged point of every input point."""
    if len(points) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    key = np.round(points / tol).astype(np.int64)
    lo = key.min(axis=0)
    span = [int(v) + 1 for v in key.max(axis=0) - lo]
    if span[0] * span[1] * span[2] < 2**62:  # one int64 key keeps the lexicographic order: a 1-D unique
        k = key - lo
        flat = (k[:, 0] * span[1] + k[:, 1]) * span[2] + k[:, 2]
        _, first, inverse = np.unique(flat, return_index=True, return_inverse=True)
    else:
        _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return first.astype(np.int64), inverse.reshape(-1).astype(np.int64)


def weld_labels(points: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Cluster points closer than about ``tol``.

    Points are grouped by the cells of a lattice of spacing ``tol`` whose walls lie halfway between
    multiples of ``tol`` (exact duplicates share a cell); the points within ``tol / 64`` of a cell wall
    are also grouped by three more lattices shifted by ``tol / 4``, ``tol / 2`` and ``3 tol / 4``, and all
    groups are joined transitively. (Grid points mostly have coordinates on the world lattice, multiples
    of ``cell_size = tol / WELD_REL``: halfway walls keep them away from walls, so few points need the
    shifted lattices.) Two points closer than ``tol / 64`` always merge: if a cell wall of the first
    lattice separates them, both are near it, and of the three shifted lattices at most two are
    separated by the two other axes. Plain rounding, instead, splits a pair that straddles a rounding
    boundary however close its points are. Points share a cell only when closer than ``tol`` in every
    coordinate; farther points merge only through a chain of such pairs. Only cells holding two points
    or more are grouped (:func:`core.geom.hashing.repeated_rows`), so the cost is one hash and one sort
    when few merge.

    Returns ``(labels (P,) int64 cluster of each point, reps (G,) int64 index of one point per cluster)``:
    each cluster is represented by its lowest point index, and clusters are numbered in that order.
    """
    p = np.asarray(points, dtype=np.float64)
    n = len(p)
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    q = p / tol + 0.5
    cells = np.floor(q)
    frac = q - cells
    risky = np.flatnonzero(np.any((frac < 1.0 / 64) | (frac > 63.0 / 64), axis=1))
    del frac
    groups = [repeated_rows(cells.astype(np.int64))]
    del cells
    if len(risky):
        qr = q[risky]
        for s in (1, 2, 3):
            idx, starts = repeated_rows(np.floor(qr + s / 4.0).astype(np.int64))
            groups.append((risky[idx], starts))
    lattices = [(idx, starts, owners(np.diff(np.append(starts, len(idx)))))
                for idx, starts in groups if len(idx)]
    lab = np.arange(n, dtype=np.int64)
    changed = bool(lattices)
    while changed:  # join the groups of all lattices: every point takes the least label of its cells
        changed = False
        for idx, starts, gid in lattices:
            new = np.minimum.reduceat(lab[idx], starts)[gid]
            if not np.array_equal(new, lab[idx]):
                lab[idx] = new
                changed = True
    # every label is the least index of its cluster: the clusters' own points are its representatives
    is_rep = lab == np.arange(n)
    new_id = np.cumsum(is_rep) - 1
    return new_id[lab], np.flatnonzero(is_rep)
