"""Sills: the water that runs off a smooth surface (glass) onto the porous wall below it gathers along the
sill and leaves it at its ends, so the dirt it carries comes down in two streaks below the sill's corners.

A *sill* is a connected run of the lowest points of a smooth surface: points on the faces of
``shed_input`` whose steepest-descent neighbour (:mod:`.flow`) is not. Each sill point belongs to the
nearer end of its sill. Its *drop row* is the points right under it. Each end pours onto the part of the
drop row within ``width`` of the end, inward (a streak ``width`` wide), every drop point by the share of
its cell's width in that streak, so the dirt per metre of the streak does not depend on the cell size.

All of it is geometry and symbols: built once per grid (kept in the stain step's cache).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geom.csr import owners
from ..grid import GridModel
from .flow import Downhill


@dataclass
class Sills:
    """The sills of a grid (module docstring).

    points : (S,) int64 the sill points; end : (S,) int64 the end each belongs to (``2 · sill + side``)
    drop : (D,) int64 drop points, drop_end : (D,) int64 the end pouring onto each, share : (D,) float64 the
    share of that end's dirt each receives (the covered part of its cell's width over the streak's; one end's
    shares add up to 1); ends : int, the number of ends.
    """

    points: np.ndarray
    end: np.ndarray
    drop: np.ndarray
    drop_end: np.ndarray
    share: np.ndarray
    ends: int


def _components(grid: GridModel, member: np.ndarray) -> np.ndarray:
    """(N,) int64 label of each ``member`` point's connected run over the grid graph (the run's smallest
    point index), -1 elsewhere; min-label propagation with pointer jumping, vectorized over the edges."""
    src = owners(np.diff(grid.indptr))
    dst = grid.indices.astype(np.int64)
    keep = member[src] & member[dst]
    src, dst = src[keep], dst[keep]
    label = np.where(member, np.arange(grid.n), -1)
    while True:
        lo = label.copy()
        np.minimum.at(lo, src, label[dst])
        lo[member] = lo[lo[member]]  # jump to the label's own label
        if np.array_equal(lo, label):
            return label
        label = lo


def smooth_region(grid: GridModel, names) -> np.ndarray:
    """(N,) bool the points on some grid face whose symbol is in ``names``: the smooth surface with its
    outline (the row where the glass meets the wall belongs to both)."""
    mesh = grid.mesh
    faces = mesh.select(names)
    sizes = mesh.face_sizes()
    out = np.zeros(grid.n, bool)
    corner = np.repeat(faces, sizes)
    fp = mesh.face_points[corner]
    out[fp[fp < grid.n]] = True
    return out


def find_sills(grid: GridModel, shed: np.ndarray, d: Downhill, width: float) -> Sills:
    """The :class:`Sills` of the smooth surface ``shed`` (N,) bool (:func:`smooth_region`), for streaks
    ``width`` metres wide."""
    below = d.below
    flows = below >= 0
    member = shed & flows
    member[member] = ~shed[below[member]]
    empty = np.zeros(0, np.int64)
    if not member.any():
        return Sills(empty, empty, empty, empty, np.zeros(0), 0)
    label = _components(grid, member)
    pts = np.flatnonzero(member)
    _, sill = np.unique(label[pts], return_inverse=True)
    sill = sill.reshape(-1)
    count = int(sill.max()) + 1
    # each sill's horizontal direction: across its mean normal
    normal = np.zeros((count, 3))
    np.add.at(normal, sill, grid.normals[pts].astype(np.float64))
    along = np.cross(np.array([0.0, 0.0, 1.0]), normal)
    size = np.linalg.norm(along, axis=1)
    along = np.where(size[:, None] > 1e-9, along / np.maximum(size, 1e-12)[:, None], np.array([1.0, 0.0, 0.0]))
    t = np.einsum("ij,ij->i", grid.points[pts], along[sill])
    half = 0.5 * float(grid.cell_size)
    lo = np.full(count, np.inf)
    hi = np.full(count, -np.inf)
    np.minimum.at(lo, sill, t)  # the region holds the outline: its end points lie on the sill's ends
    np.maximum.at(hi, sill, t)
    side = (t > 0.5 * (lo[sill] + hi[sill])).astype(np.int64)
    end = 2 * sill + side
    # the drop rows: the porous points right under the sill points, each in its sill
    drop, first = np.unique(below[pts], return_index=True)
    dsill = sill[first]
    td = np.einsum("ij,ij->i", grid.points[drop], along[dsill])
    w = min(float(width), 0.5 * float(np.max(hi - lo)))
    out_drop, out_end, out_share = [], [], []
    for s, (a, b) in ((0, (lo[dsill], lo[dsill] + w)), (1, (hi[dsill] - w, hi[dsill]))):
        cover = np.clip(np.minimum(td + half, b) - np.maximum(td - half, a), 0.0, None)
        ok = cover > 0
        out_drop.append(drop[ok])
        out_end.append(2 * dsill[ok] + s)
        out_share.append(cover[ok])
    drop_end = np.concatenate(out_end)
    share = np.concatenate(out_share)
    total = np.bincount(drop_end, weights=share, minlength=2 * count)
    return Sills(pts, end, np.concatenate(out_drop), drop_end, share / total[drop_end], 2 * count)


def pour(s: Sills, load: np.ndarray, keep: np.ndarray, run: float) -> tuple[np.ndarray, np.ndarray]:
    """``(source (N,), keep (N,))`` float64 for the carry of the dirt when ``run`` of what leaves each sill
    point runs to its end and pours onto the end's streak: the dirt the sill points pass on
    (``load · keep``, (N,) float64 each, of a carry without sills) is taken from their flow and added to their
    ends' drop points by share. What reaches an end's streak is conserved (its shares add up to 1)."""
    source = np.zeros(len(load))
    keep = np.array(keep, np.float64)
    if s.ends == 0 or run <= 0:
        return source, keep
    leaving = run * load[s.points] * keep[s.points]
    per_end = np.bincount(s.end, weights=leaving, minlength=s.ends)
    keep[s.points] *= 1.0 - run
    np.add.at(source, s.drop, per_end[s.drop_end] * s.share)
    return source, keep
