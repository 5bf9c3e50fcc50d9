"""Occlusion test before an insert (CGA's ``Shape.occ``): is a slot covered by another solid?

Every part of the model is a closed surface (a solid, or a box and the roof that replaced its top),
so the generalized winding number of a point against a part's faces is 1 inside it and 0 outside.
Sample points of the insert's box (just off the slot up to the insert's depth, and just behind the slot
for planar contact) inside another part or another building's solid (CGA's ``inside``, ``overlaps``,
``touches``; ``intra``/``inter`` targets and labels) decide. Vectorized over samples × triangles, per part
(a handful), in chunks.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..geom.csr import owners
from ..mesh import Mesh
from ..schema import Param
from .common import corner_offsets

PUSH = 1e-4
"""Distance (m) the samples are moved off their slot face before the test."""

SHRINK = 0.1
"""Corner samples are pulled this fraction toward the slot's centroid (edges touch neighbours)."""

CHUNK = 2_000_000
"""Largest samples × triangles block evaluated at once."""

MODES = ("any", "all", "overlaps", "touches", "off")
"""Occlusion tests of a slot (see :func:`occluded`); CGA's inside is "all"."""

TARGETS = ("all", "intra", "inter")
"""What a slot is tested against: every solid, the building's own parts, the other buildings."""

TARGET_PARAM = Param("occlusion_target", "enum", "all", "Solids the occlusion test checks: all, the building's own "
                     "parts (intra) or the other buildings given to the build (inter)", choices=TARGETS)
LABEL_PARAM = Param("occlusion_label", "str", "", "Test only against solids with a face of this symbol ('' every "
                    "solid; CGA's labelled query)")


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
             reach: np.ndarray | float = 0.0, occluders: Sequence[Mesh] = (), target: str = "all",
             label: str = "") -> np.ndarray:
    """(S,) bool: which selected faces of ``mesh`` are occluded by another solid.

    The solids are the parts of ``volume`` (``target`` "intra" or "all": the building's own, each a closed
    surface) and the meshes ``occluders`` (``target`` "inter" or "all": other buildings, each one closed
    solid or several); ``label`` non-empty keeps only the solids with a face of that symbol (CGA's labelled
    query). A part is evaluated only for samples inside its bounding box and never against its own faces.

    The query shape is the slot's insert box: the face pushed up to ``reach`` (S,) or scalar along its
    outward normal. Modes: "any" (the default) — a sample just in front of the face or in the box lies in
    another solid (a wall against a neighbour or a solid in front within the reach); "all" (CGA ``inside``)
    — every sample is, the face lying inside another solid or on its surface; "overlaps" — the box or the
    face itself is partly inside another solid's interior (planar contact alone is not overlap);
    "touches" — it overlaps or has planar contact on either side of the face; "off": never.
    """
    faces = np.asarray(faces, np.int64)
    if mode not in MODES:
        raise ValueError(f"occlusion mode {mode!r}: expected one of {', '.join(MODES)}")
    if target not in TARGETS:
        raise ValueError(f"occlusion target {target!r}: expected one of {', '.join(TARGETS)}")
    solids = _solids(volume, occluders, target, label)
    if mode == "off" or len(faces) == 0 or not solids:
        return np.zeros(len(faces), bool)
    own = mesh.attrs["part"][faces] if "part" in mesh.attrs else np.full(len(faces), -2, np.int64)
    top = np.maximum(np.broadcast_to(np.asarray(reach, np.float64), (len(faces),)), PUSH)
    if mode == "all":
        # a slot is fully covered only if its centre is: the other samples are tested for those alone
        centre = mesh.centroids()[faces] + (0.5 * (PUSH + top))[:, None] * mesh.normals()[faces]
        out = _inside(solids, centre, own)
        if out.any():
            sub = np.flatnonzero(out)
            pts, owner = slot_samples(mesh, faces[sub], top[sub])
            inside = _inside(solids, pts, own[sub][owner])
            out[sub] = np.bincount(owner, weights=inside, minlength=len(sub)) >= np.bincount(owner,
                                                                                           minlength=len(sub))
        return out
    pts, owner = slot_samples(mesh, faces, top)
    inside = _inside(solids, pts, own[owner])
    if mode == "any":
        return np.bincount(owner, weights=inside, minlength=len(faces)) > 0
    # samples: three levels of (centroid + corners); the first level is the face's front side
    n_base = len(pts) // 3
    front = inside[:n_base]
    box = inside[n_base:] & (top[owner[n_base:]] > PUSH)
    behind_pts = pts[:n_base] - 2.0 * PUSH * mesh.normals()[faces][owner[:n_base]]  # just behind the face
    behind = _inside(solids, behind_pts, own[owner[:n_base]])
    face_hit = (front & behind) if mode == "overlaps" else (front | behind)
    hits = np.bincount(owner[:n_base], weights=face_hit, minlength=len(faces))
    hits += np.bincount(owner[n_base:], weights=box, minlength=len(faces))
    return hits > 0


def _solids(volume: Mesh, occluders: Sequence[Mesh], target: str, label: str) -> list[tuple[int, Mesh]]:
    """The solids a query tests: ``(part id, closed Mesh)``, the building's parts (ids >= 0) and the occluder
    meshes, split by their ``object`` attribute when they have one (a CityJSON file's buildings; ids below -2,
    never a slot's own part), those without a face of symbol ``label`` left out."""
    out: list[tuple[int, Mesh]] = []
    if target in ("all", "intra") and volume.n_faces:
        vpart = volume.attrs["part"] if "part" in volume.attrs else np.zeros(volume.n_faces, np.int64)
        out += [(int(q), volume.subset(vpart == q)) for q in np.unique(vpart)]  # a handful of parts
    if target in ("all", "inter"):
        for m in occluders:  # each building of an occluder mesh (attrs["object"]) a solid of its own
            if m is None or m.n_faces == 0:
                continue
            obj = m.attrs.get("object")
            pieces = [m] if obj is None else [m.subset(obj == o) for o in np.unique(obj)]
            out += [(-3 - len(out) - j, piece) for j, piece in enumerate(pieces)]
    if label:
        out = [(q, m) for q, m in out if m.select(label).any()]
    return out


def _inside(solids: list[tuple[int, Mesh]], pts: np.ndarray, own: np.ndarray) -> np.ndarray:
    """(P,) bool: points inside a part other than their own (``own`` (P,) part ids)."""
    wind = np.zeros(len(pts))
    for q, solid in solids:  # loop over parts
        lo, hi = solid.bounds()
        cand = np.flatnonzero((own != q) & (pts >= lo - PUSH).all(axis=1) & (pts <= hi + PUSH).all(axis=1))
        if len(cand):
            wind[cand] += winding_numbers(solid, pts[cand])
    return wind > 0.5
