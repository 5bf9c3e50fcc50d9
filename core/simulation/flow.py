"""Surface flow helpers shared by the weathering marks (:mod:`.stain`, :mod:`.growth`).

The water that ran over a point in a frame (the ``runoff`` layer, a water volume per point) is turned into a
*flux per width*: water per frame crossing 0.1 m of the surface across the flow. On a wall, the water of a
point's column above it runs through it: the volume per point grows with the cell size (its column is one cell
wide), the flux per width does not. The flow direction of a point is its steepest-descent neighbour over the
grid's CSR graph (static: geometry only, built once per grid and kept in the step's cache).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geom.csr import owners
from ..grid import GridModel
from .step import REFERENCE_CELL


@dataclass
class Downhill:
    """The steepest-descent neighbour of every point.

    below : (N,) int64 the neighbour with the largest drop per metre, -1 at a bottom (no lower neighbour)
    dist : (N,) float64 distance to it in metres (the cell size at bottoms)
    levels : list of ``(src (K,), targets (U,), inverse (K,))`` int64 in flow order: the points of a level that
        send to a point below, the distinct points they send to, and each one's index into those; every point
        comes after all the points whose ``below`` chain passes through it (Kahn's order of ``i → below[i]``)
    """

    below: np.ndarray
    dist: np.ndarray
    levels: list[tuple[np.ndarray, np.ndarray, np.ndarray]]


def downhill(grid: GridModel, cache: dict) -> Downhill:
    """The grid's :class:`Downhill` (built on first use, kept in ``cache`` under ``"downhill"``).

    A neighbour counts as lower when it lies more than ``1e-6 · cell_size`` below (as in the cascade)."""
    d = cache.get("downhill")
    if d is not None and len(d.below) == grid.n:
        return d
    n = grid.n
    src = owners(np.diff(grid.indptr))
    dst = grid.indices.astype(np.int64)
    p = grid.points
    drop = p[src, 2] - p[dst, 2]
    length = np.linalg.norm(p[src] - p[dst], axis=1)
    ok = drop > 1e-6 * grid.cell_size
    src, dst, length = src[ok], dst[ok], length[ok]
    slope = drop[ok] / np.maximum(length, 1e-12)
    order = np.lexsort((-slope, src))  # per point, the steepest first
    first = np.ones(len(order), bool)
    first[1:] = src[order][1:] != src[order][:-1]
    pick = order[first]
    below = np.full(n, -1, np.int64)
    dist = np.full(n, float(grid.cell_size))
    below[src[pick]] = dst[pick]
    dist[src[pick]] = length[pick]
    d = Downhill(below, dist, _levels(below))
    cache["downhill"] = d
    return d


def _levels(below: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Kahn's order of the forest ``i → below[i]`` (one numpy pass per level: the longest downhill path)."""
    n = len(below)
    indeg = np.bincount(below[below >= 0], minlength=n)
    frontier = np.flatnonzero(indeg == 0)
    out = []
    while len(frontier):
        src = frontier[below[frontier] >= 0]
        if len(src) == 0:
            break
        u, inv = np.unique(below[src], return_inverse=True)
        inv = inv.reshape(-1)
        out.append((src, u, inv))
        indeg[u] -= np.bincount(inv, minlength=len(u))
        frontier = u[indeg[u] == 0]
    return out


def carry(d: Downhill, source: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """(N,) float64 load arriving at and picked up by each point along the flow: ``load[i] = source[i] +
    Σ_{k: below[k] = i} load[k] · keep[k]`` for (N,) ``source`` and the (N,) fraction ``keep`` each point
    passes on (one vectorized pass per level of ``d``)."""
    load = np.asarray(source, np.float64).copy()
    keep = np.asarray(keep, np.float64)
    for src, u, inv in d.levels:  # upstream levels first
        load[u] += np.bincount(inv, weights=load[src] * keep[src], minlength=len(u))
    return load


def flux(grid: GridModel, runoff: np.ndarray) -> np.ndarray:
    """(N,) float32 flux per width ``q = runoff · REFERENCE_CELL / cell_size`` (water per frame per 0.1 m of
    width) of the (N,) float32 ``runoff`` layer (negative values count as 0)."""
    q = np.maximum(runoff, np.float32(0))
    q *= np.float32(REFERENCE_CELL / grid.cell_size)
    return q


def per_area(grid: GridModel) -> float:
    """``G = (REFERENCE_CELL / cell_size)²``: a water volume per point → water per 0.1 m × 0.1 m of surface."""
    return (REFERENCE_CELL / grid.cell_size) ** 2
