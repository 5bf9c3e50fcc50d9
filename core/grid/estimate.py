"""The point budget: a cheap estimate of the grid points ``subdivide_grid`` makes, the lattice families that
cut each face, and the smallest cell size that fits a budget."""

from __future__ import annotations

import numpy as np

from ..mesh import Mesh

VERTICAL_NZ = 1e-3
"""A face is vertical (gets the Z cut) when the Z component of its unit normal is below this."""


def cut_families(normals: np.ndarray) -> np.ndarray:
    """(F, 3) bool: which lattice families (planes x = k c, y = k c, z = k c) cut each face.

    normals : (F, 3) float64 unit face normals. Every non-vertical face is cut along X and Y (its
    projection on the ground becomes c × c cells). A vertical face (``|nz| < VERTICAL_NZ``) is cut along
    Z and along the one horizontal axis that runs more nearly along it (X when ``|ny| >= |nx|``): on an
    axis-aligned wall that is the thesis' rule, and on an oblique wall the other family would only add a
    second set of vertical lines between the first (the "double splits" the thesis avoids on roofs).
    """
    n = np.asarray(normals, dtype=np.float64)
    vertical = np.abs(n[:, 2]) < VERTICAL_NZ
    along_x = np.abs(n[:, 1]) >= np.abs(n[:, 0])
    return np.stack([~vertical | along_x, ~vertical | ~along_x, vertical], axis=1)


def _estimate_terms(mesh: Mesh) -> tuple[float, float, float]:
    """``(area term, edge term, corner term)`` so that points ≈ a / c² + b / c + k (see estimate_points)."""
    n = mesh.normals()
    fam = cut_families(n)
    # lattice nodes per unit area: the product of the densities of the two families that cut the face
    dens = np.where(fam[:, 2], np.where(fam[:, 0], np.abs(n[:, 1]), np.abs(n[:, 0])), np.abs(n[:, 2]))
    d = np.abs(mesh.points[mesh.face_points[mesh.next_corner()]] - mesh.points[mesh.face_points])
    cross = (d * fam[mesh.corner_face()]).sum(axis=1)
    return float((mesh.areas() * dens).sum()), float(cross.sum()) / 2.0, 0.5 * len(mesh.face_points)


def estimate_points(mesh: Mesh, cell_size: float) -> int:
    """A cheap estimate of the number of grid points ``subdivide_grid`` makes from ``mesh``.

    Each face contributes the lattice nodes of its area (the two families that cut it, see
    :func:`cut_families`: ``area * |nz| / c**2`` for a roof, ``area * max(|nx|, |ny|) / c**2`` for a wall)
    and the crossings of its edges with those lattice planes, half each since an edge is shared by two
    faces, plus half a point per corner. Returns an int (the mesh is not cut).
    """
    if mesh.n_faces == 0:
        return 0
    qa, qb, qc = _estimate_terms(mesh)
    c = float(cell_size)
    return int(np.ceil(qa / (c * c) + qb / c + qc))


def fitting_cell_size(mesh: Mesh, max_points: int) -> float:
    """The smallest cell size (three significant digits, rounded up) whose :func:`estimate_points` is at
    most ``max_points``; ``inf`` when the faces' corners alone exceed it."""
    if mesh.n_faces == 0:
        return 0.0
    qa, qb, qc = _estimate_terms(mesh)
    room = max_points - qc - 1.0
    if room <= 0:
        return float("inf")
    # qa u^2 + qb u = room with u = 1 / c
    u = room / qb if qa <= 0 else (-qb + np.sqrt(qb * qb + 4.0 * qa * room)) / (2.0 * qa)
    c = 1.0 / u
    step = 10.0 ** (np.floor(np.log10(c)) - 2)
    c = float(np.ceil(c / step) * step)
    while estimate_points(mesh, c) > max_points:
        c = float(np.ceil(c * 1.01 / step) * step)
    return c
