"""Occlusion test before an insert (CGA's ``Shape.occ``): is a slot covered by another solid?

Every part of the model is a closed surface (a solid, or a box and the roof that replaced its top),
so the generalized winding number of a point against a part's faces is 1 inside it and 0 outside.
Sample points of the insert's box (just off the slot up to the insert's depth) inside any other
part mean the slot is covered. Vectorized over samples × triangles, per part (a handful), in chunks.
"""

from __future__ import annotations

import numpy as np

from ..geom.csr import owners
from ..mesh import Mesh
from .common import corner_offsets

PUSH = 1e-4
"""Distance (m) the samples are moved off their slot face before the test."""

SHRINK = 0.1
"""Corner samples are pulled this fraction toward the slot's centroid (edges touch neighbours)."""

CHUNK = 2_000_000
"""Largest samples × triangles block evaluated at once."""


def winding_numbers(mesh: Mesh, points: np.ndarray) -> np.ndarray:
    """(P,) float64 generalized winding number of each point (P, 3) against the faces of ``mesh``.

    Integer (the number of enclosing closed surfaces) for points off the surface; uses the
    Van Oosterom–Strackee solid angle of each triangle.
    """
    points = np.asarray(points, np.float64).reshape(-1, 3)
    out = np.zeros(len(points))
    if mesh.n_faces == 0 or len(points) == 0:
        return out
    tris, _ = mesh.triangulate()
    tri = mesh.points[tris]  # (T, 3, 3)
    step = max(1, CHUNK // max(1, len(tri)))
    for s in range(0, len(points), step):  # chunks of points, not a loop over points
        p = points[s:s + step]
        a = tri[None, :, 0, :] - p[:, None, :]
        b = tri[None, :, 1, :] - p[:, None, :]
        c = tri[None, :, 2, :] - p[:, None, :]
        la, lb, lc = (np.linalg.norm(v, axis=2) for v in (a, b, c))
        det = np.einsum("ptk,ptk->pt", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("ptk,ptk->pt", a, b) * lc + np.einsum("ptk,ptk->pt", a, c) * lb
               + np.einsum("ptk,ptk->pt", b, c) * la)
        out[s:s + step] = np.arctan2(det, den).sum(axis=1) / (2.0 * np.pi)
    return out


def slot_samples(mesh: Mesh, faces: np.ndarray, reach: np.ndarray | float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Sample points of the insert scopes on the selected faces.

    The slot's centroid and its corners pulled toward it, taken at three heights along the outward
    normal: just off the face (``PUSH``), at half the reach and at ``reach`` (S,) or scalar — the
    outer side of the insert's box, so a solid standing in front of the slot within the insert's
    depth covers it. Returns ``(points (N, 3) float64, owner (N,) int64 index into faces)``.
    """
    faces = np.asarray(faces, np.int64)
    cent = mesh.centroids()[faces]
    nrm = mesh.normals()[faces]
    corners, offs = corner_offsets(mesh, faces)
    owner_c = owners(np.diff(offs))
    cp = mesh.points[mesh.face_points[corners]]
    cp = cp + SHRINK * (cent[owner_c] - cp)
    base = np.concatenate([cent, cp])
    owner = np.concatenate([np.arange(len(faces)), owner_c])
    top = np.maximum(np.broadcast_to(np.asarray(reach, np.float64), (len(faces),)), PUSH)
    levels = [np.full(len(faces), PUSH), 0.5 * (PUSH + top), top]
    pts = np.concatenate([base + h[owner][:, None] * nrm[owner] for h in levels])
    return pts, np.tile(owner, 3)


def occluded(volume: Mesh, mesh: Mesh, faces: np.ndarray, mode: str = "any",
             reach: np.ndarray | float = 0.0) -> np.ndarray:
    """(S,) bool: which selected faces of ``mesh`` are covered by another solid of ``volume``.

    Each part of ``volume`` is a closed surface, so the winding number is summed part by part, and a
    part is only evaluated for samples inside its bounding box and not on the part itself (a sample
    pushed off its own solid is outside it). mode "any": covered when any sample is inside another
    solid (CGA ``occ != "none"``); "all": only when every sample is (fully occluded); "off": never.
    """
    faces = np.asarray(faces, np.int64)
    if mode == "off" or len(faces) == 0 or volume.n_faces == 0:
        return np.zeros(len(faces), bool)
    vpart = volume.attrs["part"] if "part" in volume.attrs else np.zeros(volume.n_faces, np.int64)
    solids = [(q, volume.subset(vpart == q)) for q in np.unique(vpart)]  # a handful of parts
    own = mesh.attrs["part"][faces] if "part" in mesh.attrs else np.full(len(faces), -2, np.int64)
    if mode == "all":
        # a slot is fully covered only if its centre is: the other samples are tested for those alone
        top = np.maximum(np.broadcast_to(np.asarray(reach, np.float64), (len(faces),)), PUSH)
        centre = mesh.centroids()[faces] + (0.5 * (PUSH + top))[:, None] * mesh.normals()[faces]
        out = _inside(solids, centre, own)
        if out.any():
            sub = np.flatnonzero(out)
            pts, owner = slot_samples(mesh, faces[sub], top[sub])
            inside = _inside(solids, pts, own[sub][owner])
            out[sub] = np.bincount(owner, weights=inside, minlength=len(sub)) >= np.bincount(owner,
                                                                                           minlength=len(sub))
        return out
    pts, owner = slot_samples(mesh, faces, reach)
    inside = _inside(solids, pts, own[owner])
    hits = np.bincount(owner, weights=inside, minlength=len(faces))
    return hits > 0


def _inside(solids: list[tuple[int, Mesh]], pts: np.ndarray, own: np.ndarray) -> np.ndarray:
    """(P,) bool: points inside a part other than their own (``own`` (P,) part ids)."""
    wind = np.zeros(len(pts))
    for q, solid in solids:  # loop over parts
        lo, hi = solid.bounds()
        cand = np.flatnonzero((own != q) & (pts >= lo - PUSH).all(axis=1) & (pts <= hi + PUSH).all(axis=1))
        if len(cand):
            wind[cand] += winding_numbers(solid, pts[cand])
    return wind > 0.5
