"""What the water and the load see of the grid surface: the area each point stands for, the open edges, the
ground, and which points rest on what.

All figures are static (they depend on the grid only) and computed once per grid.

- ``area`` (N,) float64: each face's area split evenly among its corners and summed per point, so the
  areas add up to the surface's area exactly, on any slope and any cell size. Rain collected by a point is
  ``amount · area · max(0, −n·d)`` per :data:`REFERENCE_AREA`: the projected area, right on any slope.
- ``edge`` (N,) bool: points on an open edge of the surface (an edge of one face only): eaves, sills, the
  foot of a wall standing on nothing, the rim of an opening. Water that reaches such a point and has no
  lower neighbour to go to drips off: it leaves the building there.
- ``ground`` (N,) bool: points within ``ground_band`` of the lowest point: the building's foot. Water that
  arrives there soaks away into the ground, and what stands on the ground is held by it.
- ``nz`` (N,) float64: the z of the normal of each point's largest adjacent face. Where a wall meets a
  roof, a point's (averaged) normal is tilted; its largest face says whether it is wall or roof, at any cell
  size (on a coarse grid the band of tilted normals is wide).
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from ..geom.csr import owners
from ..grid import GridModel
from .step import REFERENCE_CELL

REFERENCE_AREA = REFERENCE_CELL * REFERENCE_CELL
"""Surface (m²) of one point of the reference grid: rates per point are given per this area."""


class Surface:
    """Static per-point figures of a grid (module docstring); arrays are (N,). Each is computed the first time
    it is asked for (the open edges and the largest faces sort the grid mesh's corners: only the steps that
    need them pay for them)."""

    def __init__(self, grid: GridModel) -> None:
        self._grid = grid
        self.zmin = float(grid.points[:, 2].min()) if grid.n else 0.0

    @cached_property
    def area(self) -> np.ndarray:
        """(N,) float64 surface each point stands for (m²)."""
        return point_areas(self._grid)

    @cached_property
    def edge(self) -> np.ndarray:
        """(N,) bool points on an open edge."""
        return open_edge_points(self._grid)

    @cached_property
    def ground(self) -> np.ndarray:
        """(N,) bool points within the ground band of the lowest point."""
        return self._grid.points[:, 2] <= self.zmin + ground_band(self._grid)

    @cached_property
    def nz(self) -> np.ndarray:
        """(N,) float64 normal z of each point's largest face."""
        return dominant_nz(self._grid)


def point_areas(grid: GridModel) -> np.ndarray:
    """(N,) float64 surface area each point stands for: a face's area shared evenly by its corners."""
    mesh = grid.mesh
    area = np.zeros(grid.n)
    if mesh is None or mesh.n_faces == 0:
        return np.full(grid.n, grid.cell_size ** 2)
    sizes = mesh.face_sizes()
    share = np.divide(mesh.areas(), sizes, out=np.zeros(mesh.n_faces), where=sizes > 0)
    area += np.bincount(mesh.face_points, weights=np.repeat(share, sizes), minlength=grid.n)[:grid.n]
    lonely = area <= 0  # a point no face covers still stands for a cell of surface
    area[lonely] = grid.cell_size ** 2
    return area


def open_edge_points(grid: GridModel) -> np.ndarray:
    """(N,) bool points on an edge used by one face only (the surface's open edges)."""
    mesh = grid.mesh
    out = np.zeros(grid.n, bool)
    if mesh is None or mesh.n_faces == 0:
        return out
    a = mesh.face_points.astype(np.int64)
    b = a[mesh.next_corner()]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo * np.int64(max(grid.n, 1)) + hi
    uniq, counts = np.unique(key, return_counts=True)
    single = uniq[counts == 1]
    n = np.int64(max(grid.n, 1))
    out[single // n] = True
    out[single % n] = True
    return out


def dominant_nz(grid: GridModel) -> np.ndarray:
    """(N,) float64 normal z of each point's adjacent face of largest area (the point normal's where no face
    covers it; ties: the lower face index). Faces are ranked by (area descending, index); each point keeps the
    best rank among its corners (``np.minimum.at``)."""
    mesh = grid.mesh
    out = grid.normals[:, 2].astype(np.float64)
    if mesh is None or mesh.n_faces == 0:
        return out
    order = np.lexsort((np.arange(mesh.n_faces), -mesh.areas()))  # best face first
    rank = np.empty(mesh.n_faces, np.int64)
    rank[order] = np.arange(mesh.n_faces)
    best = np.full(grid.n, mesh.n_faces, np.int64)
    np.minimum.at(best, mesh.face_points, np.repeat(rank, mesh.face_sizes()))
    hit = best < mesh.n_faces
    out[hit] = mesh.normals()[order[best[hit]], 2]
    return out


def ground_band(grid: GridModel) -> float:
    """Height above the lowest point (m) that counts as the ground: half a cell, at least 2 cm."""
    return max(0.5 * grid.cell_size, 0.02)


def surface_of(grid: GridModel) -> Surface:
    """The :class:`Surface` of ``grid`` (computed once, kept on the grid object)."""
    got = grid.__dict__.get("_procage_surface")
    if got is None:
        got = grid.__dict__["_procage_surface"] = Surface(grid)
    return got


def neighbour_any(grid: GridModel, mask: np.ndarray, of: np.ndarray) -> np.ndarray:
    """(K,) bool: for each point of ``of`` (K,) int64, whether any of its neighbours is in ``mask`` (N,) bool."""
    start = grid.indptr[of]
    counts = grid.indptr[of + 1] - start
    if counts.sum() == 0:
        return np.zeros(len(of), bool)
    idx = np.repeat(start - np.cumsum(counts) + counts, counts) + np.arange(int(counts.sum()))
    hit = mask[grid.indices[idx]]
    return np.bincount(owners(counts), weights=hit, minlength=len(of)) > 0
