"""Scopes: the extent of a face in its own facade frame, or of a part's solid along a world axis."""

from __future__ import annotations

import numpy as np

from ..geom.csr import owners
from ..mesh import Mesh
from .common import corner_offsets, face_minmax, part_groups

WORLD_AXES = {"X": np.array([1.0, 0.0, 0.0]), "Y": np.array([0.0, 1.0, 0.0]), "Z": np.array([0.0, 0.0, 1.0])}


def facade_frames(mesh: Mesh, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frames ``(x, y, n)`` of the selected faces, each (S, 3) float64: the facade frame (see
    :meth:`Mesh.frames`) turned about ``n`` by the face's ``spin`` attribute (degrees; none when absent)."""
    x, y, n = mesh.frames()
    x, y, n = x[faces], y[faces], n[faces]
    spin = mesh.attrs.get("spin")
    if spin is not None and np.any(spin[faces]):
        a = np.radians(spin[faces])[:, None]
        x, y = np.cos(a) * x + np.sin(a) * y, np.cos(a) * y - np.sin(a) * x
    return x, y, n


def extent_along(mesh: Mesh, faces: np.ndarray, direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-face ``(lo, hi)`` (S,) float64 of ``dot(corner, direction)``; direction (S, 3) or (3,)."""
    faces = np.asarray(faces, np.int64)
    corners, offs = corner_offsets(mesh, faces)
    d = np.broadcast_to(np.asarray(direction, np.float64), (len(faces), 3))
    owner = owners(np.diff(offs))
    t = np.einsum("ij,ij->i", mesh.points[mesh.face_points[corners]], d[owner])
    return face_minmax(t, offs)


def facade_scope(mesh: Mesh, faces: np.ndarray, axis: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The scope of each face along its own frame axis ``axis`` ("X" along the facade, "Y" up its slope).

    Returns ``(direction (S, 3), lo (S,), hi (S,))`` float64.
    """
    x, y, _ = facade_frames(mesh, faces)
    d = x if axis == "X" else y
    lo, hi = extent_along(mesh, faces, d)
    return d, lo, hi


def part_scope(mesh: Mesh, faces: np.ndarray, axis: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 3D scope along world ``axis`` of each selected face's part (over the selected faces of that part).

    Returns ``(direction (S, 3), lo (S,), hi (S,))`` float64: every face of a part gets its part's extent.
    """
    faces = np.asarray(faces, np.int64)
    d = np.broadcast_to(WORLD_AXES[axis], (len(faces), 3))
    lo, hi = extent_along(mesh, faces, d)
    group, uniq = part_groups(mesh.attrs["part"][faces])
    glo = np.full(len(uniq), np.inf)
    ghi = np.full(len(uniq), -np.inf)
    np.minimum.at(glo, group, lo)
    np.maximum.at(ghi, group, hi)
    return np.array(d), glo[group], ghi[group]


def facade_size(mesh: Mesh, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Width (along frame x) and height (along frame y) of each selected face, two (S,) float64."""
    x, y, _ = facade_frames(mesh, faces)
    xl, xh = extent_along(mesh, faces, x)
    yl, yh = extent_along(mesh, faces, y)
    return xh - xl, yh - yl
