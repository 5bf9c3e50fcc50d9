"""Polygons given as CSR corner lists: Newell vector areas, unit normals and areas.

The Newell vector of a polygon is the sum of ``p_i × p_{i+1}`` over its corners: its direction is the
polygon's normal and its length twice the polygon's area (exact for planar polygons, the best-fit plane's
for slightly non-planar ones). Degenerate polygons get a zero vector and a zero normal.
"""

from __future__ import annotations

import numpy as np

from .csr import next_in_row, row_blocks

_BLOCK = 1 << 18  # corners per block: corner-level temporaries of one block are reused from the cache


def vector_areas(points: np.ndarray, corner_points: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(F, 3) float64 Newell vector (normal × twice the area) of the faces with corner point indices
    ``corner_points`` (C,) into ``points`` (P, 3) and CSR ``offsets`` (F + 1,); computed block by block."""
    out = np.zeros((len(offsets) - 1, 3))
    if len(corner_points) == 0:
        return out
    cols = np.ascontiguousarray(np.asarray(points, np.float64).T)  # gathers of contiguous columns are cheaper
    for f0, f1 in row_blocks(offsets, _BLOCK):
        o = offsets[f0:f1 + 1] - offsets[f0]
        fp = corner_points[offsets[f0]:offsets[f1]]
        full = np.diff(o) > 0  # faces without corners keep their zero vector
        if not full.any():
            continue
        starts = o[:-1][full]
        nxt = next_in_row(o)
        p = [c[fp] for c in cols]
        q = [c[fp[nxt]] for c in cols]
        block = out[f0:f1]
        for k in range(3):
            a, b = (k + 1) % 3, (k + 2) % 3
            block[full, k] = np.add.reduceat(p[a] * q[b] - p[b] * q[a], starts)
    return out


def lengths(v: np.ndarray) -> np.ndarray:
    """(F,) float64 Euclidean length of each row of (F, 3) ``v``."""
    return np.sqrt(np.einsum("ij,ij->i", v, v))


def unit(v: np.ndarray) -> np.ndarray:
    """(F, 3) float64 rows of ``v`` scaled to unit length (zero rows stay zero)."""
    length = lengths(v)[:, None]
    return np.divide(v, length, out=np.zeros_like(v), where=length > 0)


def normals(points: np.ndarray, corner_points: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(F, 3) float64 unit Newell normals of CSR faces (zero for degenerate faces; see :func:`vector_areas`)."""
    return unit(vector_areas(points, corner_points, offsets))


def areas(points: np.ndarray, corner_points: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(F,) float64 polygon areas of CSR faces (half the Newell vector's length; see :func:`vector_areas`)."""
    return 0.5 * lengths(vector_areas(points, corner_points, offsets))
