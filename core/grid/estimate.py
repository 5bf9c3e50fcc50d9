"""The point budget: a cheap estimate of the grid points ``subdivide_grid`` makes, the lattice families that
cut each face, and the smallest cell size that fits a budget."""

from __future__ import annotations

import numpy as np

from ..mesh import Mesh
from .weld import WELD_REL, weld_mesh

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


ON_PLANE_REL = 1e-6
"""An edge lies in a lattice plane when both its ends are within this many cells of it."""


def estimate_points(mesh: Mesh, cell_size: float) -> int:
    """A cheap estimate of the number of grid points ``subdivide_grid`` makes from ``mesh``.

    The points are welded first (as the grid welds them), then counted as the grid makes them: the lattice
    nodes of each face's area (the two families that cut it, see :func:`cut_families`: ``area * |nz| / c**2``
    for a roof, ``area * max(|nx|, |ny|) / c**2`` for a wall), the crossings of every edge (once, however many
    faces share it) with the planes of the families that cut its faces, and every point. An edge lying in a
    lattice plane of such a family (split positions on multiples of the cell size, common on grammar
    buildings) meets the other families at lattice nodes the area term counted already: its crossings are left
    out. Returns an int (the mesh is not cut); within 15 % of the built grid on the shipped presets and the
    shared CityJSON buildings (tests/core/test_grid_estimate.py).
    """
    if mesh.n_faces == 0:
        return 0
    c = float(cell_size)
    m = weld_mesh(mesh, c * WELD_REL)
    if m.n_faces == 0:
        return 0
    n = m.normals()
    fam = cut_families(n)
    dens = np.where(fam[:, 2], np.where(fam[:, 0], np.abs(n[:, 1]), np.abs(n[:, 0])), np.abs(n[:, 2]))
    nodes = float((m.areas() * dens).sum()) / (c * c)
    a = m.face_points.astype(np.int64)
    b = a[m.next_corner()]
    key = np.minimum(a, b) * (m.n_points + 1) + np.maximum(a, b)
    _, first, inv = np.unique(key, return_index=True, return_inverse=True)
    efam = np.zeros((len(first), 3), bool)
    np.logical_or.at(efam, inv.reshape(-1), fam[m.corner_face()])
    p, q = m.points[a[first]] / c, m.points[b[first]] / c
    on_plane = np.zeros(len(first), bool)
    for ax in range(3):
        on_plane |= efam[:, ax] & (np.abs(p[:, ax] - np.round(p[:, ax])) < ON_PLANE_REL) & (
            np.abs(q[:, ax] - np.round(q[:, ax])) < ON_PLANE_REL)
    cross = (np.abs(q - p) * efam).sum(axis=1)
    crossings = float(cross[~on_plane].sum())
    return int(np.ceil(nodes + crossings + len(np.unique(a))))


def fitting_cell_size(mesh: Mesh, max_points: int) -> float:
    """The smallest cell size (three significant digits, rounded up, to 1 %) whose :func:`estimate_points` is at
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
    # the quadratic guess counts shared edges and corners more than once: walk down while a smaller size fits
    for _ in range(200):
        smaller = float(np.ceil(c * 0.99 / step) * step)
        if smaller >= c or estimate_points(mesh, smaller) > max_points:
            break
        c = smaller
    return c
