"""Grid state → model points by spatial lookup (thesis 4.3, Houdini's Attribute Transfer).

Exact nearest grid point by :class:`core.geom.spatial.NearestHash` (a uniform-cube hash, then a pruned
octree descent for the queries far from every grid point).
"""

from __future__ import annotations

import numpy as np

from ..errors import GeometryError
from ..geom.spatial import NearestHash
from ..grid import GridModel

_FIRST_LEVEL_SCALE = 1.5  # level-0 cube side in cell sizes: on-surface points resolve in the first pass


def grid_hash(grid: GridModel) -> NearestHash:
    """The lookup structure of a grid's points (build once, query many times)."""
    return NearestHash(grid.points, grid.cell_size * _FIRST_LEVEL_SCALE)


def nearest_grid_points(grid: GridModel | NearestHash, points: np.ndarray) -> np.ndarray:
    """(M,) int64 index of the grid point nearest to each of ``points`` (M, 3) float."""
    h = grid if isinstance(grid, NearestHash) else grid_hash(grid)
    return h.nearest(points)[0]


def transfer_to_points(grid: GridModel | NearestHash, values: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The grid state onto arbitrary points by nearest grid point (vectorized, exact).

    Parameters
    ----------
    grid : GridModel (or a prebuilt :class:`NearestHash` of its points)
    values : (N,) or (N, K) array over the grid points (any dtype; float32 state layers)
    points : (M, 3) float positions, e.g. the procedural model's vertices

    Returns
    -------
    (M,) or (M, K) array of ``values``' dtype: the value of each point's nearest grid point.
    """
    h = grid if isinstance(grid, NearestHash) else grid_hash(grid)
    values = np.asarray(values)
    if values.ndim == 0 or len(values) != h.n:
        got = values.shape if values.ndim else "a scalar"
        raise GeometryError(f"values to transfer must have one row per grid point ({h.n}); got shape {got}")
    return values[h.nearest(points)[0]]
