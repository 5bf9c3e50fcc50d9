"""Synthetic lattice meshes for tests and benchmarks: planes, boxes, a shed roof, a block of boxes.

Every builder returns a :class:`~core.mesh.Mesh` of quads already at lattice resolution, so that
``GridModel.from_mesh(mesh, cell)`` turns it straight into a grid model (shared edges weld).
"""

from __future__ import annotations

import numpy as np

from core.mesh import Mesh, merge


def quad_lattice(origin, du, dv, nu: int, nv: int, symbol: str = "", facade: int = -1) -> Mesh:
    """``nu`` × ``nv`` quads with corners ``origin + i·du + j·dv``; normals along ``du × dv``.

    ``origin``, ``du``, ``dv`` are 3-vectors (metres). Points (nu+1)(nv+1), float64.
    """
    o = np.asarray(origin, np.float64)
    du = np.asarray(du, np.float64)
    dv = np.asarray(dv, np.float64)
    i, j = np.meshgrid(np.arange(nu + 1), np.arange(nv + 1), indexing="ij")
    pts = o + i.reshape(-1, 1) * du + j.reshape(-1, 1) * dv
    qi, qj = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    qi, qj = qi.ravel(), qj.ravel()

    def idx(a, b):
        return a * (nv + 1) + b

    quads = np.stack([idx(qi, qj), idx(qi + 1, qj), idx(qi + 1, qj + 1), idx(qi, qj + 1)], axis=1)
    n = len(quads)
    return Mesh(pts, np.arange(0, 4 * n + 1, 4, dtype=np.int64), quads.ravel().astype(np.int64),
                np.zeros(n, np.int32), [symbol], np.full(n, facade, np.int64), {})


def box_lattice(lo, hi, cell: float, symbol: str = "box", bottom: bool = True, facade0: int = 0) -> Mesh:
    """The surface of the axis-aligned box ``lo``..``hi`` cut into quads of about ``cell`` (outward normals).

    Side faces get symbol ``symbol``, the top ``symbol + "_top"``; ``bottom=False`` leaves the box open below.
    """
    lo = np.asarray(lo, np.float64)
    hi = np.asarray(hi, np.float64)
    size = hi - lo
    n = np.maximum(np.round(size / cell).astype(int), 1)
    ex, ey, ez = np.eye(3) * (size / n)
    nx, ny, nz = (int(k) for k in n)
    faces = [
        quad_lattice(lo, ez, ey, nz, ny, symbol, facade0),  # -x
        quad_lattice(lo + [size[0], 0, 0], ey, ez, ny, nz, symbol, facade0 + 1),  # +x
        quad_lattice(lo, ex, ez, nx, nz, symbol, facade0 + 2),  # -y
        quad_lattice(lo + [0, size[1], 0], ez, ex, nz, nx, symbol, facade0 + 3),  # +y
        quad_lattice(lo + [0, 0, size[2]], ex, ey, nx, ny, symbol + "_top", facade0 + 4),  # +z
    ]
    if bottom:
        faces.append(quad_lattice(lo, ey, ex, ny, nx, symbol + "_bottom", facade0 + 5))  # -z
    return merge(faces)


def shed_roof(width: float, depth: float, low: float, rise: float, cell: float, symbol: str = "roof") -> Mesh:
    """A single-slope roof plane: ``width`` along x (falling by ``rise`` toward +x from ``low + rise``),
    ``depth`` along y, cut into about ``cell`` quads along the slope and across it. Normals up and to +x."""
    nu = max(1, int(round(np.hypot(width, rise) / cell)))
    nv = max(1, int(round(depth / cell)))
    return quad_lattice([0.0, 0.0, low + rise], [width / nu, 0.0, -rise / nu], [0.0, depth / nv, 0.0], nu, nv,
                        symbol, 0)


def block_of_boxes(nx: int, ny: int, size=(6.0, 5.0, 7.0), gap: float = 3.0, cell: float = 0.1,
                   seed: int = 0) -> Mesh:
    """``nx`` × ``ny`` closed boxes of about ``size`` metres (heights varied by ±30 %) on a street lattice,
    for benchmarks: about ``nx·ny·2(wd + wh + dh)/cell²`` points."""
    rng = np.random.default_rng(seed)
    boxes = []
    w, d, h = size
    for i in range(nx):  # a handful of boxes per row
        for j in range(ny):
            hh = h * (0.7 + 0.6 * rng.random())
            hh = max(cell, round(hh / cell) * cell)
            lo = np.array([i * (w + gap), j * (d + gap), 0.0])
            boxes.append(box_lattice(lo, lo + [w, d, hh], cell, "wall", bottom=False, facade0=6 * (i * ny + j)))
    return merge(boxes)
