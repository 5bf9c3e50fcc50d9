"""Welding the grid's points: points closer than about ``WELD_REL * cell_size`` are one grid point.

The clustering itself is :func:`core.geom.weld.weld_labels` (robust: points closer than a 64th of the
tolerance always merge, wherever they lie).
"""

from __future__ import annotations

from ..geom.weld import weld_labels
from ..mesh import Mesh

WELD_REL = 1e-4
"""Points closer than about ``WELD_REL * cell_size`` are one grid point."""


def weld_mesh(mesh: Mesh, tol: float) -> Mesh:
    """``mesh`` with points closer than about ``tol`` merged (:func:`weld_labels`), repeated corners
    and faces left with fewer than three corners removed. Face order and face data are kept."""
    if mesh.n_points == 0:
        return mesh.copy()
    labels, reps = weld_labels(mesh.points, tol)
    out = Mesh(mesh.points[reps], mesh.face_offsets.copy(), labels[mesh.face_points], mesh.symbol.copy(),
               list(mesh.symbols), mesh.facade.copy(), {k: v.copy() for k, v in mesh.attrs.items()})
    return out.drop_repeated_corners()
